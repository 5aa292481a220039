"""The SVBRDF container and the conversions between map conventions.

One source of truth for conventions (docs/design.md §2):

* tensors are ``[B, C, H, W]``, float32, **linear**, values in [0, 1] unless noted;
* ``normal`` holds unit vectors in the OpenGL frame (x right, y up, z out of the surface);
* ``diffuse`` and ``specular`` are albedos ρd, ρs with the energy split f_d = ρd(1−ρs)/π;
* ``roughness`` is perceptual roughness r, GGX α = r².

The network works in two packed layouts (docs/design.md §2.3):

* the **9-channel output** of tanh units ``[n_x, n_y | d(3) | r | s(3)]`` in [−1, 1], decoded
  with n = normalize(3·o_x, 3·o_y, 1) and v ↦ (v+1)/2 for the others;
* the **12-channel** layout ``[n(3), d(3), r(3), s(3)]`` in [−1, 1] used by the map loss.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, fields

import torch
import torch.nn.functional as F

from swatch.errors import SwatchError
from swatch.shapes import check_shape

MAP_NAMES = ("normal", "diffuse", "roughness", "specular")
MAP_CHANNELS = {"normal": 3, "diffuse": 3, "roughness": 1, "specular": 3}
# Dielectric reflectance at normal incidence used by the metal-rough model (glTF, UE4, Unity).
DIELECTRIC_F0 = 0.04
# Tolerance on unit length of normals read from 8-bit files after renormalisation.
_UNIT_TOL = 1e-3


def normalize(v: torch.Tensor, dim: int = 1, eps: float = 1e-12) -> torch.Tensor:
    """Unit vectors along ``dim``. Same result as ``F.normalize`` but ≈ 40× faster on CPU for
    ``[B, 3, H, W]`` maps (torch's vector norm over a strided dim is slow here)."""
    return v * torch.rsqrt((v * v).sum(dim, keepdim=True).clamp_min(eps * eps))


def _check_bchw(name: str, t: torch.Tensor, channels: int) -> None:
    check_shape(t, f"B,{channels},H,W", name=name, tensor=True)


@dataclass
class Svbrdf:
    """Spatially-varying Cook-Torrance material maps, batched.

    Attributes:
        normal: ``[B, 3, H, W]`` unit normals, OpenGL frame.
        diffuse: ``[B, 3, H, W]`` linear diffuse albedo ρd in [0, 1].
        roughness: ``[B, 1, H, W]`` perceptual roughness r in [0, 1] (GGX α = r²).
        specular: ``[B, 3, H, W]`` linear specular albedo ρs (F0) in [0, 1].

    Example:
        >>> m = Svbrdf.constant(1, 8, 8, diffuse=0.5)
        >>> m.diffuse.shape
        torch.Size([1, 3, 8, 8])
    """

    normal: torch.Tensor
    diffuse: torch.Tensor
    roughness: torch.Tensor
    specular: torch.Tensor

    # ------------------------------------------------------------------ construction
    @classmethod
    def constant(
        cls,
        batch: int,
        height: int,
        width: int,
        diffuse: float | tuple[float, float, float] = 0.5,
        specular: float | tuple[float, float, float] = DIELECTRIC_F0,
        roughness: float = 0.5,
        dtype: torch.dtype = torch.float32,
        device: torch.device | str | None = None,
    ) -> Svbrdf:
        """A flat material with the same value everywhere."""

        def rgb(v: float | tuple[float, float, float]) -> torch.Tensor:
            c = torch.tensor(v if isinstance(v, tuple) else (v, v, v), dtype=dtype, device=device)
            return c.view(1, 3, 1, 1).expand(batch, 3, height, width).clone()

        normal = torch.zeros(batch, 3, height, width, dtype=dtype, device=device)
        normal[:, 2] = 1.0
        rough = torch.full((batch, 1, height, width), float(roughness), dtype=dtype, device=device)
        return cls(normal, rgb(diffuse), rough, rgb(specular))

    # ------------------------------------------------------------------ properties
    @property
    def batch(self) -> int:
        return self.normal.shape[0]

    @property
    def height(self) -> int:
        return self.normal.shape[2]

    @property
    def width(self) -> int:
        return self.normal.shape[3]

    @property
    def device(self) -> torch.device:
        return self.normal.device

    @property
    def dtype(self) -> torch.dtype:
        return self.normal.dtype

    def items(self) -> Iterator[tuple[str, torch.Tensor]]:
        for f in fields(self):
            yield f.name, getattr(self, f.name)

    # ------------------------------------------------------------------ validation
    def validate(self, source: str | None = None, unit_tol: float = _UNIT_TOL) -> Svbrdf:
        """Raise :class:`SwatchError` on bad shapes, NaN/inf, out-of-range values or non-unit normals.

        Args:
            source: a file or folder name to put in the message.
            unit_tol: allowed deviation of ``|n|`` from 1.

        Returns:
            ``self``, so calls can be chained.
        """
        where = f"{source}: " if source else ""
        for name in MAP_NAMES:
            try:
                _check_bchw(name, getattr(self, name), MAP_CHANNELS[name])
            except SwatchError as e:
                raise SwatchError(f"{where}{e}") from None
        ref = self.normal.shape
        for name, t in self.items():
            if (t.shape[0], t.shape[2], t.shape[3]) != (ref[0], ref[2], ref[3]):
                raise SwatchError(
                    f"{where}map sizes differ: normal is {ref[3]}x{ref[2]} (batch {ref[0]}) but "
                    f"{name} is {t.shape[3]}x{t.shape[2]} (batch {t.shape[0]}) — resample the maps "
                    "to one size"
                )
            if not torch.isfinite(t).all():
                raise SwatchError(
                    f"{where}{name} contains NaN or infinite values — fix or re-export the map"
                )
        for name in ("diffuse", "roughness", "specular"):
            t = getattr(self, name)
            lo, hi = float(t.min()), float(t.max())
            if lo < -1e-6 or hi > 1 + 1e-6:
                raise SwatchError(
                    f"{where}{name} values must lie in [0, 1], found [{lo:.4g}, {hi:.4g}] — "
                    "store albedos and roughness as normalised values"
                )
        length = (self.normal * self.normal).sum(1).sqrt()  # norm(dim=1) is ~50x slower on CPU
        worst = float((length - 1).abs().max())
        if worst > unit_tol:
            raise SwatchError(
                f"{where}normals are not unit length (max | |n|-1 | = {worst:.3g}) — renormalise them"
            )
        if float(self.normal[:, 2].min()) < -unit_tol:
            raise SwatchError(
                f"{where}normals point into the surface (n_z < 0) — check the normal map encoding"
            )
        return self

    # ------------------------------------------------------------------ tensor helpers
    def map(self, fn) -> Svbrdf:
        """Apply ``fn`` to every map (e.g. a crop or a device move)."""
        return Svbrdf(**{name: fn(t) for name, t in self.items()})

    def to(self, *args, **kwargs) -> Svbrdf:
        return self.map(lambda t: t.to(*args, **kwargs))

    def crop(self, top: int, left: int, height: int, width: int) -> Svbrdf:
        return self.map(lambda t: t[:, :, top : top + height, left : left + width])

    def detach(self) -> Svbrdf:
        return self.map(lambda t: t.detach())

    def clone(self) -> Svbrdf:
        return self.map(lambda t: t.clone())

    def index(self, i: int | slice) -> Svbrdf:
        """Batch element(s) ``i``, keeping the batch dimension."""
        sl = i if isinstance(i, slice) else slice(i, i + 1)
        return self.map(lambda t: t[sl])

    @staticmethod
    def cat(items: list[Svbrdf]) -> Svbrdf:
        return Svbrdf(**{n: torch.cat([getattr(m, n) for m in items], 0) for n in MAP_NAMES})

    def resize(self, height: int, width: int) -> Svbrdf:
        """Resample all maps (area for downscale, bilinear otherwise) and renormalise normals."""
        if (height, width) == (self.height, self.width):
            return self
        down = height < self.height and width < self.width
        mode = "area" if down else "bilinear"
        kw = {} if down else {"align_corners": False}

        def rs(t: torch.Tensor) -> torch.Tensor:
            return F.interpolate(t, size=(height, width), mode=mode, **kw)

        out = self.map(rs)
        out.normal = normalize(out.normal)
        out.diffuse = out.diffuse.clamp(0, 1)
        out.specular = out.specular.clamp(0, 1)
        out.roughness = out.roughness.clamp(0, 1)
        return out

    # ------------------------------------------------------------------ packed layouts
    def to_packed12(self) -> torch.Tensor:
        """The 12-channel ``[n, d, r, r, r, s]`` layout in [−1, 1] used by the map loss."""
        return torch.cat(
            [
                self.normal,
                self.diffuse * 2 - 1,
                (self.roughness * 2 - 1).expand(-1, 3, -1, -1),
                self.specular * 2 - 1,
            ],
            dim=1,
        )

    @classmethod
    def from_packed12(cls, x: torch.Tensor) -> Svbrdf:
        """Inverse of :meth:`to_packed12` (roughness is the mean of its three copies)."""
        _check_bchw("packed SVBRDF", x, 12)
        return cls(
            normalize(x[:, 0:3]),
            ((x[:, 3:6] + 1) / 2).clamp(0, 1),
            ((x[:, 6:9].mean(1, keepdim=True) + 1) / 2).clamp(0, 1),
            ((x[:, 9:12] + 1) / 2).clamp(0, 1),
        )

    @classmethod
    def from_network(cls, out: torch.Tensor) -> Svbrdf:
        """Decode the network's 9 tanh channels ``[n_x, n_y, d(3), r, s(3)]``."""
        _check_bchw("network output", out, 9)
        # ×3 allows tilts up to atan(3) ≈ 72° per axis (docs/design.md §2.3).
        nxy = out[:, 0:2] * 3.0
        normal = normalize(torch.cat([nxy, torch.ones_like(out[:, :1])], dim=1))
        return cls(normal, (out[:, 2:5] + 1) / 2, (out[:, 5:6] + 1) / 2, (out[:, 6:9] + 1) / 2)

    def to_network(self, eps: float = 1e-6) -> torch.Tensor:
        """Inverse of :meth:`from_network` (atanh-free: returns the pre-tanh-free [−1,1] values).

        Normals tilted beyond 3·n_xy/n_z > 1 saturate at ±1.
        """
        nz = self.normal[:, 2:3].clamp_min(eps)
        nxy = (self.normal[:, 0:2] / nz / 3.0).clamp(-1, 1)
        return torch.cat(
            [nxy, self.diffuse * 2 - 1, self.roughness * 2 - 1, self.specular * 2 - 1], dim=1
        )


# ---------------------------------------------------------------------- conversions
def normal_gl_to_dx(normal: torch.Tensor) -> torch.Tensor:
    """Flip the green (y) axis: OpenGL (+Y up) ↔ DirectX (−Y). The map is its own inverse."""
    _check_bchw("normal", normal, 3)
    return normal * torch.tensor([1.0, -1.0, 1.0], dtype=normal.dtype, device=normal.device).view(
        1, 3, 1, 1
    )


normal_dx_to_gl = normal_gl_to_dx


def _unit_or_flat(n: torch.Tensor) -> torch.Tensor:
    """Unit vectors along dim 1; zero-length ones become (0, 0, 1).

    Written out because ``Tensor.norm(dim=1)`` (and so ``F.normalize``) is tens of times
    slower than this on CPU for ``[B, 3, H, W]`` maps.
    """
    length = (n * n).sum(1, keepdim=True).sqrt()
    flat = torch.zeros_like(n)
    flat[:, 2] = 1
    return torch.where(length > 1e-6, n / length.clamp_min(1e-6), flat)


def decode_normal(encoded: torch.Tensor) -> torch.Tensor:
    """Map a stored normal image (n+1)/2 in [0, 1] to unit vectors.

    Zero-length vectors (e.g. black pixels) become (0, 0, 1).
    """
    _check_bchw("normal map", encoded, 3)
    return _unit_or_flat(encoded * 2 - 1)


def normal_from_encoded(encoded: torch.Tensor, directx: bool = False) -> tuple[torch.Tensor, float]:
    """Stored (n+1)/2 ``[B,3,H,W]`` → unit OpenGL normals, and the fraction that pointed inwards.

    The decoding of :func:`decode_normal`, green flipped first for a DirectX map. Normals with
    n_z < 0 (compression noise, bad exports) are folded onto the surface plane before
    renormalising, because the renderer and :meth:`Svbrdf.validate` need n_z ≥ 0.
    """
    _check_bchw("normal map", encoded, 3)
    n = encoded * 2 - 1
    if directx:
        n = n * torch.tensor([1.0, -1.0, 1.0], dtype=n.dtype).view(1, 3, 1, 1)
    frac = float((n[:, 2] < 0).float().mean())
    if frac > 0:
        n = torch.cat([n[:, :2], n[:, 2:3].clamp_min(0)], 1)
    return _unit_or_flat(n), frac


def encode_normal(normal: torch.Tensor) -> torch.Tensor:
    """Unit normals to the stored (n+1)/2 image."""
    _check_bchw("normal", normal, 3)
    return ((normal + 1) / 2).clamp(0, 1)


def metal_rough_to_diffuse_specular(
    basecolor: torch.Tensor, metallic: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """glTF metal-rough to the paper's diffuse/specular albedos (all linear).

    diffuse = base·(1−m), specular = lerp(0.04, base, m).

    Args:
        basecolor: ``[B, 3, H, W]`` linear base colour.
        metallic: ``[B, 1, H, W]`` metalness in [0, 1].
    """
    _check_bchw("basecolor", basecolor, 3)
    _check_bchw("metallic", metallic, 1)
    diffuse = basecolor * (1 - metallic)
    specular = DIELECTRIC_F0 * (1 - metallic) + basecolor * metallic
    return diffuse, specular


def diffuse_specular_to_metal_rough(
    diffuse: torch.Tensor, specular: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Inverse of :func:`metal_rough_to_diffuse_specular`, exact where the maps are consistent.

    Let x = 1−m. Averaged over channels the forward model gives d̄ = b̄·x and
    s̄ = 0.04·x + b̄·(1−x); eliminating b̄ gives 0.04x² − (d̄+s̄)x + d̄ = 0. Of its two roots the
    *least metallic* one in [0, 1] is taken (a dark dielectric and a dark metal can render alike;
    we prefer the dielectric), and s̄ ≤ 0.04 means a pure dielectric. The base colour is then the
    per-channel least-squares solution of d = b·x, s − 0.04x = b·(1−x), which is exact for
    consistent input and stays stable at both ends (x → 0 metal, x → 1 dielectric).

    Returns:
        ``(basecolor [B,3,H,W], metallic [B,1,H,W])``, both in [0, 1].
    """
    _check_bchw("diffuse", diffuse, 3)
    _check_bchw("specular", specular, 3)
    a = DIELECTRIC_F0
    d = diffuse.mean(1, keepdim=True)
    s = specular.mean(1, keepdim=True)
    bsum = d + s
    disc = (bsum * bsum - 4 * a * d).clamp_min(0).sqrt()
    x_small = (bsum - disc) / (2 * a)
    x_large = (bsum + disc) / (2 * a)
    x = torch.where(x_large <= 1 + 1e-6, x_large, x_small).clamp(0, 1)
    x = torch.where(s <= a + 1e-6, torch.ones_like(x), x)
    base = (x * diffuse + (1 - x) * (specular - a * x)) / (x * x + (1 - x) * (1 - x))
    return base.clamp(0, 1), (1 - x).clamp(0, 1)


def mix_normals(n_a: torch.Tensor, n_b: torch.Tensor, alpha: torch.Tensor | float) -> torch.Tensor:
    """Blend two normal maps in slope space: n/max(n_z, 0.01), lerp, renormalise (docs/design.md
    §5.2)."""
    sa = n_a / n_a[:, 2:3].clamp_min(0.01)
    sb = n_b / n_b[:, 2:3].clamp_min(0.01)
    return normalize(sa * alpha + sb * (1 - alpha))


def mix(a: Svbrdf, b: Svbrdf, alpha: torch.Tensor | float) -> Svbrdf:
    """Blend two materials: ``alpha`` (scalar or ``[B,1,H,W]``) of ``a`` and the rest of ``b``."""
    return Svbrdf(
        mix_normals(a.normal, b.normal, alpha),
        a.diffuse * alpha + b.diffuse * (1 - alpha),
        a.roughness * alpha + b.roughness * (1 - alpha),
        a.specular * alpha + b.specular * (1 - alpha),
    )


def luminance(rgb: torch.Tensor) -> torch.Tensor:
    """Rec.709 luminance of a linear ``[B,3,H,W]`` image, ``[B,1,H,W]``."""
    w = torch.tensor([0.2126, 0.7152, 0.0722], dtype=rgb.dtype, device=rgb.device).view(1, 3, 1, 1)
    return (rgb * w).sum(1, keepdim=True)


def normal_slope_degrees(normal: torch.Tensor) -> torch.Tensor:
    """Tilt of each normal from the surface normal, in degrees (for statistics)."""
    return torch.rad2deg(torch.acos(normal[:, 2].clamp(-1, 1)))


def resample(t: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """Area-average when shrinking both sides, bilinear otherwise (``[B, C, H, W]``)."""
    if t.shape[-2:] == (height, width):
        return t
    if height <= t.shape[-2] and width <= t.shape[-1]:
        return F.interpolate(t, size=(height, width), mode="area")
    return F.interpolate(t, size=(height, width), mode="bilinear", align_corners=False)


def long_side_size(height: int, width: int, size: int) -> tuple[int, int]:
    """``(h, w)`` with the long side ``size`` and the aspect ratio kept (at least 1 px)."""
    if size < 1:
        raise SwatchError(f"size must be a positive number of pixels, got {size}")
    scale = size / max(height, width)
    return max(1, round(height * scale)), max(1, round(width * scale))
