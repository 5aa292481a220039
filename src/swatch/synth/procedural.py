"""Procedural SVBRDFs: the pre-training data that replaces the paper's artist dataset
(docs/design.md §5.1).

Each *family* is a small function that draws its parameters from a seeded
``numpy.random.Generator`` and builds four correlated fields on the pixel grid:

* a **height** field (arbitrary units), from which the normals are derived by finite
  differences, scaled so that the RMS surface tilt matches a tilt drawn for the family;
* the linear **diffuse** albedo, from plausible material palettes (drawn in sRGB HSV, then
  linearised) modulated by the same noise/cell fields that shape the height;
* **roughness** and **specular** that follow the albedo layers: metals get a dark diffuse and a
  coloured specular (F0 0.5–1), low-ish roughness; dielectrics a grey specular 0.02–0.08 and
  varied roughness; rust, dirt and mortar are rough with a low specular.

Shared post-processing adds optional crevice darkening (baked ambient occlusion, as in most
scanned albedo maps), an optional dirt/stain overlay usable on any family, and a random
90° rotation / mirror (exact and tileability-preserving). Feature sizes are fractions of the
tile (the longer side), so any size works, powers of two or not.

Normals follow the repository's OpenGL frame (x right, y up, z out; row index grows
*downwards*). For a height field h(row, col) the surface z = h has the (unnormalised) normal
(−∂h/∂x, −∂h/∂y, 1) with x = col and y = −row, i.e. ``n = (−∂h/∂col, +∂h/∂row, 1)``: a bump's
upper half (where h decreases towards the top) faces +y and is lit by a light from the top.
"""

from __future__ import annotations

import colorsys
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from swatch.color import srgb_to_linear_np
from swatch.errors import SwatchError
from swatch.maps import Svbrdf
from swatch.shapes import check_shape
from swatch.synth.noise import spectral_noise, worley

__all__ = ["FAMILIES", "generate", "generate_batch", "height_to_normal", "sample_family"]

# Largest per-axis slope kept in the normals: the network decodes n_xy with a ×3 factor
# (docs/design.md §2.3), so tilts beyond atan(3) ≈ 72° per axis cannot be represented anyway.
_MAX_SLOPE = 3.0


# ====================================================================== small helpers
def _smoothstep(
    e0: float | torch.Tensor, e1: float | torch.Tensor, x: torch.Tensor
) -> torch.Tensor:
    t = ((x - e0) / (e1 - e0)).clamp(0, 1)
    return t * t * (3 - 2 * t)


def _lerp(a: torch.Tensor, b: torch.Tensor, t: torch.Tensor | float) -> torch.Tensor:
    return a + (b - a) * t


def _col(c: np.ndarray | torch.Tensor) -> torch.Tensor:
    """A colour ``[3]`` as a broadcastable ``[3, 1, 1]`` tensor."""
    return torch.as_tensor(np.asarray(c, dtype=np.float32)).view(3, 1, 1)


def _mixc(a, b, t: torch.Tensor) -> torch.Tensor:
    """Per-pixel blend of two colours (``[3]`` or ``[3,H,W]``) by ``t [H,W]``: ``[3, H, W]``."""
    a = _col(a) if not isinstance(a, torch.Tensor) or a.ndim == 1 else a
    b = _col(b) if not isinstance(b, torch.Tensor) or b.ndim == 1 else b
    return a + (b - a) * t.unsqueeze(0)


def _box_blur(x: torch.Tensor, radius: int, tileable: bool) -> torch.Tensor:
    """Separable box blur of an ``[H, W]`` field (cumulative sums: cost independent of radius)."""
    if radius < 1:
        return x
    mode = "circular" if tileable else "replicate"
    h, w = x.shape
    r = min(radius, h - 1 if tileable else radius, w - 1 if tileable else radius)
    if r < 1:
        return x
    k = 2 * r + 1
    p = F.pad(x[None, None], (r + 1, r, r + 1, r), mode=mode)[0, 0]
    c = p.cumsum(1)
    p = (c[:, k:] - c[:, :-k]) / k
    c = p.cumsum(0)
    return (c[k:] - c[:-k]) / k


# Plausible metal F0 colours (linear), from measured complex IORs (e.g. Naty Hoffman's
# "Physics and Math of Shading" tables): silver, aluminium, iron, steel, chrome/nickel, copper,
# gold, brass, titanium, zinc.
_METALS = np.array(
    [
        (0.97, 0.96, 0.91),
        (0.91, 0.92, 0.92),
        (0.56, 0.57, 0.58),
        (0.62, 0.62, 0.63),
        (0.66, 0.61, 0.53),
        (0.95, 0.64, 0.54),
        (1.00, 0.77, 0.34),
        (0.91, 0.78, 0.42),
        (0.54, 0.50, 0.45),
        (0.66, 0.70, 0.72),
    ],
    dtype=np.float32,
)
_STEELY = (1, 2, 3, 4, 8, 9)  # the metals that rust or get painted


class _Ctx:
    """The random source, the grid, and the noise helpers every family uses."""

    def __init__(self, rng: np.random.Generator, height: int, width: int, tileable: bool):
        self.rng = rng
        self.h = height
        self.w = width
        self.tile = max(height, width)
        self.tileable = tileable
        self._xy: tuple[torch.Tensor, torch.Tensor] | None = None

    # -------------------------------------------------------------- scalars
    def u(self, lo: float, hi: float) -> float:
        return float(self.rng.uniform(lo, hi))

    def logu(self, lo: float, hi: float) -> float:
        return float(math.exp(self.rng.uniform(math.log(lo), math.log(hi))))

    def chance(self, p: float) -> bool:
        return bool(self.rng.random() < p)

    def choice(self, options):
        return options[int(self.rng.integers(len(options)))]

    # -------------------------------------------------------------- colours
    def hsv(
        self, hue: tuple[float, float], sat: tuple[float, float], val: tuple[float, float]
    ) -> np.ndarray:
        """A linear RGB colour drawn in sRGB HSV (hue in degrees, wrapping)."""
        h = (self.u(*hue) % 360.0) / 360.0
        rgb = colorsys.hsv_to_rgb(h, self.u(*sat), self.u(*val))
        return srgb_to_linear_np(np.array(rgb, dtype=np.float32)).astype(np.float32)

    def jitter_color(self, c: np.ndarray, value: float = 0.15, hue: float = 0.05) -> np.ndarray:
        """A nearby colour: multiplicative value and per-channel tint jitter (linear)."""
        scale = math.exp(self.rng.normal(0, value))
        tint = np.exp(self.rng.normal(0, hue, 3)).astype(np.float32)
        return np.clip(c * scale * tint, 0.003, 0.85).astype(np.float32)

    def metal(self, steely: bool = False) -> np.ndarray:
        idx = self.choice(_STEELY) if steely else int(self.rng.integers(len(_METALS)))
        c = _METALS[idx] * np.exp(self.rng.normal(0, 0.04, 3)).astype(np.float32)
        return np.clip(c * self.u(0.85, 1.05), 0.45, 1.0).astype(np.float32)

    # -------------------------------------------------------------- fields
    def noise(self, count: int = 1, **kw) -> torch.Tensor:
        """``count`` spectral noise fields ``[count, H, W]`` (see :func:`spectral_noise`)."""
        return spectral_noise(self.rng, self.h, self.w, count=count, tileable=self.tileable, **kw)

    def fbm(self, beta: float = 2.0, f_low: float = 1.0, **kw) -> torch.Tensor:
        return self.noise(1, beta=beta, f_low=f_low, **kw)[0]

    def cells(self, cells: float, **kw):
        return worley(self.rng, self.h, self.w, cells, tileable=self.tileable, **kw)

    def table(self, n: int) -> torch.Tensor:
        """``n`` uniform random values in [0, 1) for per-cell lookups."""
        return torch.from_numpy(self.rng.random(n, dtype=np.float32))

    def threshold(self, coverage: float) -> float:
        """The level a unit Gaussian field exceeds on about ``coverage`` of the pixels."""
        coverage = min(max(coverage, 1e-4), 1 - 1e-4)
        return float(torch.special.ndtri(torch.tensor(1.0 - coverage)))

    def xy(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Pixel-centre coordinates in tile units, ``(x [H,W] along columns, y along rows)``."""
        if self._xy is None:
            y = (torch.arange(self.h, dtype=torch.float32) + 0.5) / self.tile
            x = (torch.arange(self.w, dtype=torch.float32) + 0.5) / self.tile
            yy, xx = torch.meshgrid(y, x, indexing="ij")
            self._xy = (xx, yy)
        return self._xy

    def frame(
        self,
        period_u: float,
        period_v: float,
        multiple_u: int = 1,
        multiple_v: int = 1,
        rotate_p: float = 0.3,
    ) -> _Frame:
        """Pattern coordinates in cell units for bricks, tiles, planks, weaves.

        Tileable materials need a whole number of cells per side — a multiple of
        ``multiple_u``/``multiple_v`` (e.g. an even number of rows for a running bond, of
        threads for a plain weave) — and only axis-aligned orientations; otherwise the pattern
        gets a random phase and, with probability ``rotate_p``, a random rotation.
        """
        xx, yy = self.xy()
        if self.tileable:
            along_rows = self.chance(0.5)
            ext_u = (self.h if along_rows else self.w) / self.tile
            ext_v = (self.w if along_rows else self.h) / self.tile
            nu = max(1, round(ext_u / period_u / multiple_u)) * multiple_u
            nv = max(1, round(ext_v / period_v / multiple_v)) * multiple_v
            pu, pv = ext_u / nu, ext_v / nv
            if along_rows:
                return _Frame(yy / pu, xx / pv, math.pi / 2, pu, pv, nu, nv)
            return _Frame(xx / pu, yy / pv, 0.0, pu, pv, nu, nv)
        angle = self.u(0, 2 * math.pi) if self.chance(rotate_p) else self.choice((0.0, math.pi / 2))
        c, s = math.cos(angle), math.sin(angle)
        u = (xx * c + yy * s) / period_u + self.u(0, 10)
        v = (-xx * s + yy * c) / period_v + self.u(0, 10)
        return _Frame(u, v, angle, period_u, period_v, None, None)


@dataclass
class _Frame:
    """Pattern coordinates: ``u`` runs along ``angle`` (radians from +column towards +row),
    in cells of ``pu × pv`` tile units; ``nu, nv`` are the cell counts of a tileable pattern."""

    u: torch.Tensor
    v: torch.Tensor
    angle: float
    pu: float
    pv: float
    nu: int | None
    nv: int | None

    def wrap_u(self, idx: torch.Tensor) -> torch.Tensor:
        return idx if self.nu is None else torch.remainder(idx, self.nu)

    def wrap_v(self, idx: torch.Tensor) -> torch.Tensor:
        return idx if self.nv is None else torch.remainder(idx, self.nv)


@dataclass
class _Layers:
    """A family's output before post-processing, all on the ``[H, W]`` grid."""

    height: torch.Tensor  # [H, W], arbitrary units
    diffuse: torch.Tensor  # [3, H, W] linear
    roughness: torch.Tensor  # [H, W]
    specular: torch.Tensor  # [3, H, W] linear
    tilt: float  # target RMS tilt of the normals, degrees
    metal: bool = False  # contains bare metal (dirt must lower its specular)


def _dielectric_spec(
    c: _Ctx, like: torch.Tensor, lo: float = 0.03, hi: float = 0.06
) -> torch.Tensor:
    return torch.full_like(like, c.u(lo, hi)).unsqueeze(0).expand(3, -1, -1).clone()


# ====================================================================== wood grain
def _wood_grain(
    c: _Ctx, u: torch.Tensor, v: torch.Tensor, angle: float, ring_scale: float, phase=None
):
    """Growth rings seen on a flat-sawn board: ``(latewood t [H,W], fibre [H,W])``.

    Rings are level sets of the across-grain coordinate bent by a low-frequency, grain-aligned
    noise; fibres are strongly anisotropic noise along the grain.
    """
    stretch = c.u(3, 10)
    bend = c.noise(2, beta=3.0, f_low=0.5, f_high=8, anisotropy=stretch, angle=angle)
    fibre = c.noise(1, beta=c.u(0.8, 1.6), f_low=4, anisotropy=c.u(15, 60), angle=angle)[0]
    w = v * ring_scale + c.u(0.5, 3.0) * bend[0] + 0.3 * bend[1] * bend[0]
    if phase is not None:
        w = w + phase
    ring = w - torch.floor(w)
    sharp = c.u(2.0, 6.0)
    late = torch.exp(torch.log(ring.clamp_min(1e-6)) * sharp)  # slow earlywood, sharp latewood
    t = (late + 0.12 * fibre).clamp(0, 1)
    return t, fibre


def _wood_colors(c: _Ctx) -> tuple[np.ndarray, np.ndarray]:
    light = c.hsv((20, 42), (0.3, 0.7), (0.45, 0.9))
    dark = c.jitter_color(light * c.u(0.35, 0.7), 0.1, 0.06)
    return light, dark


# ====================================================================== families
def _stone(c: _Ctx) -> _Layers:
    n = c.noise(4, beta=c.u(1.6, 2.6), f_low=c.u(0.7, 3.0))
    base = n[0] + c.u(0.0, 0.9) * n[1] * n[0].sign()
    detail = c.fbm(beta=c.u(0.8, 1.6), f_low=c.u(8, 30))
    ca = c.hsv((15, 60), (0.03, 0.45), (0.3, 0.85))
    cb = c.jitter_color(ca, 0.2, 0.06)
    cc = c.jitter_color(ca, 0.35, 0.1)
    t = torch.sigmoid(base * c.u(0.8, 3.0))
    diffuse = _mixc(ca, cb, t)
    diffuse = _mixc(diffuse, cc, _smoothstep(0.5, 2.5, n[2] + 0.5 * detail) * c.u(0.3, 1.0))
    diffuse = diffuse * (1 + c.u(0.03, 0.15) * detail).unsqueeze(0)
    polished = c.chance(0.25)
    if c.chance(0.35):  # veins (marble, onyx)
        xx, yy = c.xy()
        if c.tileable:  # whole periods across the tile keep the veins seamless
            kx, ky = int(c.rng.integers(0, 6)), int(c.rng.integers(1, 6))
            phase = 2 * math.pi * (kx * xx * (c.tile / c.w) + ky * yy * (c.tile / c.h))
        else:
            a = c.u(0, math.pi)
            phase = c.u(3, 12) * 2 * math.pi * (xx * math.cos(a) + yy * math.sin(a))
        vein = 1 - (torch.sin(phase + c.u(2, 6) * base)).abs()
        vein = torch.exp(torch.log(vein.clamp_min(1e-6)) * c.u(8, 40))
        vc = c.hsv((0, 60), (0.0, 0.3), (0.1, 0.95))
        diffuse = _mixc(diffuse, vc, vein * c.u(0.5, 1.0))
    height = base + c.u(0.1, 0.6) * detail
    if polished:
        rough = c.u(0.03, 0.3) + 0.03 * detail
        tilt = c.logu(0.15, 2.5)
    else:
        rough = c.u(0.4, 0.88) + c.u(0.02, 0.08) * n[3]
        tilt = c.logu(4, 30)
    return _Layers(height, diffuse, rough, _dielectric_spec(c, height), tilt)


def _cobbles(c: _Ctx) -> _Layers:
    cells = c.logu(3, 14)
    warp = c.noise(2, beta=3.0, f_low=1, f_high=cells * 1.5) * c.u(0.05, 0.3)
    f1, f2, cell, ncell = c.cells(
        cells, jitter=c.u(0.5, 1.0), warp=warp, stretch=c.choice((1.0, 1.0, 1.4))
    )
    edge = f2 - f1
    gap = c.u(0.02, 0.15)
    stone = _smoothstep(gap, gap + c.u(0.05, 0.3), edge)
    dome = torch.sqrt(_smoothstep(0, 0.6, edge))
    detail = c.fbm(beta=c.u(1.0, 2.0), f_low=cells * 1.5)
    tab = c.table(ncell)
    ca = c.hsv((10, 60), (0.05, 0.45), (0.3, 0.8))
    cb = c.jitter_color(ca, 0.25, 0.08)
    per = tab[cell]
    diffuse = _mixc(ca, cb, per) * (1 + 0.12 * detail).unsqueeze(0)
    gapc = c.hsv((20, 50), (0.1, 0.4), (0.15, 0.5))
    diffuse = _mixc(gapc, diffuse, stone)
    height = stone * (0.4 + 0.6 * dome) + 0.08 * detail
    rough = _lerp(torch.full_like(edge, c.u(0.85, 1.0)), c.u(0.35, 0.8) + 0.12 * (per - 0.5), stone)
    return _Layers(height, diffuse, rough, _dielectric_spec(c, height), c.logu(8, 30))


def _grid_cells(fr: _Frame, offset: float, tab_n: int = 64):
    """Brick/tile bookkeeping: ``(cell id [H,W], fu, fv)`` with odd rows shifted by ``offset``."""
    row = torch.floor(fr.v)
    uu = fr.u + offset * torch.remainder(row, 2)
    col = torch.floor(uu)
    ids = torch.remainder(fr.wrap_v(row), tab_n) * tab_n + torch.remainder(fr.wrap_u(col), tab_n)
    return ids.long(), uu - col, fr.v - row


def _tiles(c: _Ctx) -> _Layers:
    size = c.logu(0.06, 0.5)
    aspect = c.choice((1.0, 1.0, 1.0, 2.0, 3.0))
    fr = c.frame(size * aspect, size, multiple_v=2)
    pu, pv = fr.pu, fr.pv
    offset = 0.5 if (aspect > 1 and c.chance(0.6)) or c.chance(0.1) else 0.0
    ids, fu, fv = _grid_cells(fr, offset)
    tab = c.table(64 * 64 * 4).view(4, -1)
    grout_w = c.u(0.02, 0.1)  # in v-cell units (fraction of the tile height)
    du = torch.minimum(fu, 1 - fu) * pu / pv  # distances to the edge in v-cell units
    dv = torch.minimum(fv, 1 - fv)
    chip = c.fbm(beta=1.2, f_low=4 / size)
    d = torch.minimum(du, dv) - c.u(0.0, 0.05) * (chip - 1.0).clamp_min(0)
    bevel = c.u(0.01, 0.06)
    face = _smoothstep(grout_w / 2, grout_w / 2 + bevel, d)
    glaze = (
        c.hsv((0, 360), (0.0, 0.5), (0.45, 0.92))
        if c.chance(0.6)
        else c.hsv((10, 40), (0.3, 0.7), (0.35, 0.7))
    )
    palette = [glaze, c.jitter_color(glaze, 0.1, 0.05)]
    if c.chance(0.3):
        palette.append(c.hsv((0, 360), (0.0, 0.6), (0.2, 0.9)))
    pick = torch.floor(tab[0][ids] * len(palette)).long().clamp_max(len(palette) - 1)
    pal = torch.stack([_col(p).view(3) for p in palette])  # [P, 3]
    tile_col = pal[pick].permute(2, 0, 1)
    surf = c.fbm(beta=c.u(1.5, 2.5), f_low=2)
    tile_col = tile_col * (1 + c.u(0.02, 0.12) * (tab[1][ids] - 0.5) + 0.04 * surf).unsqueeze(0)
    grout = c.hsv((20, 50), (0.0, 0.15), (0.25, 0.85))
    diffuse = _mixc(grout, tile_col, face)
    tilt_u = (tab[2][ids] - 0.5) * c.u(0, 0.04)
    tilt_v = (tab[3][ids] - 0.5) * c.u(0, 0.04)
    height = face * (1 + tilt_u * (fu - 0.5) + tilt_v * (fv - 0.5)) + c.u(0.002, 0.02) * surf
    glossy = c.chance(0.65)
    tile_r = c.u(0.03, 0.3) if glossy else c.u(0.45, 0.8)
    rough = _lerp(torch.full_like(d, c.u(0.8, 1.0)), tile_r + 0.03 * surf, face)
    spec = _lerp(torch.full_like(d, 0.035), c.u(0.04, 0.07), face).unsqueeze(0).expand(3, -1, -1)
    return _Layers(height, diffuse, rough, spec.clone(), c.logu(1, 8))


def _bricks(c: _Ctx) -> _Layers:
    length = c.logu(0.12, 0.45)
    bh = length / c.u(2.0, 3.5)
    fr = c.frame(length, bh, multiple_v=2, rotate_p=0.1)
    pu, pv = fr.pu, fr.pv
    ids, fu, fv = _grid_cells(fr, 0.5 if c.chance(0.85) else c.u(0.2, 0.4))
    tab = c.table(64 * 64 * 3).view(3, -1)
    mortar_w = c.u(0.06, 0.2)
    du = torch.minimum(fu, 1 - fu) * pu / pv
    dv = torch.minimum(fv, 1 - fv)
    rough_edge = c.fbm(beta=1.5, f_low=2 / bh)
    d = torch.minimum(du, dv) + c.u(0.01, 0.06) * rough_edge
    face = _smoothstep(mortar_w / 2, mortar_w / 2 + c.u(0.02, 0.12), d)
    n = c.noise(2, beta=c.u(1.0, 2.0), f_low=1 / bh)
    base = (
        c.hsv((0, 28), (0.35, 0.7), (0.3, 0.7))
        if c.chance(0.8)
        else c.hsv((25, 50), (0.2, 0.5), (0.45, 0.8))
    )
    alt = c.jitter_color(base, 0.3, 0.08)
    brick = _mixc(base, alt, tab[0][ids]) * (1 + c.u(0.1, 0.3) * n[0]).unsqueeze(0)
    if c.chance(0.5):  # burnt headers, soot
        brick = brick * (1 - c.u(0.2, 0.5) * (tab[1][ids] > 0.8).float()).unsqueeze(0)
    mortar = c.hsv((25, 50), (0.0, 0.2), (0.35, 0.8))
    mort = _mixc(mortar, c.jitter_color(mortar, 0.2), _smoothstep(-1, 1, n[1]))
    diffuse = _mixc(mort, brick, face)
    height = face * (1 + 0.05 * (tab[2][ids] - 0.5)) + c.u(0.03, 0.12) * n[0] + 0.03 * n[1]
    rough = _lerp(torch.full_like(d, c.u(0.85, 1.0)), c.u(0.5, 0.9) + 0.04 * n[0], face)
    return _Layers(height, diffuse, rough, _dielectric_spec(c, d, 0.03, 0.05), c.logu(5, 25))


def _planks(c: _Ctx) -> _Layers:
    width = c.logu(0.07, 0.3)
    length = width * c.u(3, 15)
    fr = c.frame(length, width, rotate_p=0.2)
    u, v, pu, pv = fr.u, fr.v, fr.pu, fr.pv
    row = torch.floor(v)
    tab = c.table(256)
    rid = torch.remainder(fr.wrap_v(row), 256).long()
    if c.tileable:
        # Keep whole planks per period: shift rows by a multiple of 1/k of a plank.
        k = int(c.rng.integers(2, 5))
        uu = u + torch.floor(tab[rid] * k) / k
    else:
        uu = u + tab[rid]
    col = torch.floor(uu)
    pid = (torch.remainder(fr.wrap_v(row), 64) * 64 + torch.remainder(fr.wrap_u(col), 64)).long()
    ptab = c.table(64 * 64 * 3).view(3, -1)
    fu, fv = uu - col, v - row
    light, dark = _wood_colors(c)
    t, fibre = _wood_grain(
        c, u * pu, v * pv, fr.angle, 1 / (width * c.u(0.15, 0.6)), phase=ptab[0][pid] * 10
    )
    diffuse = _mixc(light, dark, t) * (1 + c.u(0.1, 0.4) * (ptab[1][pid] - 0.5)).unsqueeze(0)
    gap = c.u(0.004, 0.03)
    du = torch.minimum(fu, 1 - fu) * pu / pv
    dv = torch.minimum(fv, 1 - fv)
    d = torch.minimum(du, dv)
    face = _smoothstep(gap, gap + c.u(0.01, 0.05), d)
    gap_dark = c.u(0.2, 0.6)
    diffuse = diffuse * (gap_dark + (1 - gap_dark) * face).unsqueeze(0)
    height = face * (1 + 0.02 * (ptab[2][pid] - 0.5)) - c.u(0.002, 0.02) * t + 0.004 * fibre
    varnish = c.chance(0.5)
    r0 = c.u(0.15, 0.45) if varnish else c.u(0.55, 0.85)
    rough = (r0 + 0.1 * t + 0.05 * (ptab[1][pid] - 0.5)).expand_as(d).clone()
    return _Layers(height, diffuse, rough, _dielectric_spec(c, d, 0.035, 0.06), c.logu(0.4, 6))


def _wood(c: _Ctx) -> _Layers:
    xx, yy = c.xy()
    angle = c.choice((0.0, math.pi / 2)) if c.tileable else c.u(0, math.pi)
    ca, sa = math.cos(angle), math.sin(angle)
    u = xx * ca + yy * sa
    v = -xx * sa + yy * ca
    rings = c.logu(3, 25)
    if c.tileable:
        rings = float(max(1, round(rings)))
    light, dark = _wood_colors(c)
    t, fibre = _wood_grain(c, u, v, angle, rings)
    if c.tileable and angle != 0.0:
        # v runs across columns then; whole rings per period are already guaranteed by rounding.
        pass
    diffuse = _mixc(light, dark, t) * (1 + 0.08 * fibre).unsqueeze(0)
    height = -t * c.u(0.3, 1.0) + 0.4 * fibre
    r0 = c.u(0.15, 0.75)
    rough = (r0 + c.u(0.0, 0.15) * t + 0.03 * fibre).clamp(0.05, 1)
    return _Layers(height, diffuse, rough, _dielectric_spec(c, t, 0.035, 0.06), c.logu(0.3, 4))


def _brushed_metal(c: _Ctx) -> _Layers:
    angle = c.choice((0.0, math.pi / 2)) if c.tileable or c.chance(0.6) else c.u(0, math.pi)
    aniso = c.logu(20, 120)
    # Fine streaks: energy starts at tens of cycles across the brushing direction.
    streak = c.noise(2, beta=c.u(0.5, 1.2), f_low=c.logu(10, 60), anisotropy=aniso, angle=angle)
    low = c.fbm(beta=3.0, f_low=0.8)
    f0 = c.metal()
    spec = _col(f0) * (1 + 0.03 * streak[0] + c.u(0.0, 0.05) * low).unsqueeze(0)
    diffuse = _col(f0 * c.u(0.0, 0.01)) * torch.ones_like(spec)
    r0 = c.u(0.03, 0.4)
    rough = r0 + c.u(0.01, 0.04) * streak[1] + c.u(0.0, 0.05) * low
    height = streak[0] + 0.3 * streak[1]
    return _Layers(height, diffuse, rough, spec, c.logu(0.2, 3), metal=True)


def _scratches(c: _Ctx, density: int) -> torch.Tensor:
    """Thin scratch lines ``[H, W]`` in [0, 1]: zero sets of streaky noise, gated into segments."""
    out = torch.zeros(c.h, c.w)
    px = 1.0 / c.tile
    for _ in range(density):
        a = c.u(0, math.pi)
        n = c.noise(2, beta=c.u(1.0, 2.0), f_low=c.u(2, 8), anisotropy=c.logu(20, 80), angle=a)
        # Line half-width in noise units ≈ |∇n| · pixels: keep lines 1–3 px wide at any size.
        g = float((n[0, :, 1:] - n[0, :, :-1]).abs().mean()) + 1e-6
        width = g * c.u(0.7, 2.0) * max(1.0, px * c.tile)
        line = 1 - _smoothstep(0, width, n[0].abs())
        thr = c.threshold(c.u(0.1, 0.5))
        gate = _smoothstep(thr, thr + 0.3, n[1])
        out = torch.maximum(out, line * gate * c.u(0.4, 1.0))
    return out


def _scratched_metal(c: _Ctx) -> _Layers:
    f0 = c.metal()
    low = c.noise(2, beta=2.5, f_low=1)
    s = _scratches(c, int(c.rng.integers(2, 6)))
    r0 = c.u(0.03, 0.35)
    rough = r0 + c.u(0.02, 0.08) * low[0] + c.choice((-1, 1, 1)) * c.u(0.08, 0.3) * s
    spec = _col(f0) * (1 + 0.04 * low[1] - c.u(0, 0.15) * s).unsqueeze(0)
    diffuse = _col(f0 * c.u(0.0, 0.01)) * torch.ones_like(spec)
    height = -s + c.u(0.0, 0.2) * low[0]
    return _Layers(height, diffuse, rough, spec, c.logu(0.2, 3), metal=True)


def _patch_mask(
    c: _Ctx, coverage: float, f_low: float, edge: float = 0.15
) -> tuple[torch.Tensor, torch.Tensor]:
    """A soft mask of irregular patches (rust, chipped paint, peeling): ``(mask, level)``.

    A smooth field sets the patches; a little fine noise roughens their borders without
    breaking them into speckle.
    """
    n = c.fbm(beta=c.u(2.2, 3.0), f_low=f_low)
    fine = c.fbm(beta=c.u(1.0, 1.6), f_low=f_low * 8)
    level = n + c.u(0.05, 0.25) * fine
    thr = c.threshold(coverage)
    return _smoothstep(thr, thr + edge, level), level


def _rust_layer(c: _Ctx, coverage: float):
    """Rust mask (soft, [H, W]), its albedo ``[3,H,W]`` and bumpy relief."""
    mask, _ = _patch_mask(c, coverage, c.u(1, 4), edge=c.u(0.1, 0.5))
    n = c.noise(2, beta=c.u(1.6, 2.4), f_low=c.u(2, 6))
    fine = c.fbm(beta=c.u(0.8, 1.4), f_low=20)
    r1 = c.hsv((12, 32), (0.5, 0.85), (0.3, 0.6))
    r2 = c.hsv((15, 35), (0.4, 0.8), (0.12, 0.35))
    albedo = _mixc(r1, r2, _smoothstep(-1.2, 1.2, n[0] + 0.4 * fine))
    albedo = albedo * (1 + 0.1 * fine).unsqueeze(0)
    # The relief follows the rust's colour (coarse and fine alike): dark rust lies in corrosion
    # pits, as crevices are darker in every family (_cavity_darkening). An independent relief
    # channel taught the prior to invent bumps from colour contrast; dark-raised rust
    # contradicted the cavity cue and was read inside out. n[1] stays drawn so the random stream
    # of every other layer is unchanged.
    relief = 0.5 * fine - n[0]
    return mask, albedo, relief


def _rusty_metal(c: _Ctx) -> _Layers:
    f0 = c.metal(steely=True)
    low = c.fbm(beta=2.5, f_low=1)
    mask, rust, relief = _rust_layer(c, c.u(0.2, 0.95))
    m_rough = c.u(0.25, 0.6) + 0.05 * low
    diffuse = _mixc(_col(f0 * c.u(0.0, 0.02)) * torch.ones(3, c.h, c.w), rust, mask)
    spec = _mixc(_col(f0) * torch.ones(3, c.h, c.w), np.full(3, c.u(0.02, 0.05), np.float32), mask)
    rough = _lerp(m_rough, c.u(0.65, 0.95) + 0.04 * relief, mask)
    # Corrosion eats the metal: rust sits in pits below the bare steel, as it sits in the chips
    # below the paint of _painted_metal. Raised patches gave the same look the opposite step,
    # and both priors read them as pits anyway (docs/decisions.md, "Rust on bare steel lies in
    # pits").
    height = mask * (0.25 * relief - 0.5) + 0.05 * low
    return _Layers(height, diffuse, rough, spec, c.logu(0.8, 12), metal=True)


def _painted_metal(c: _Ctx) -> _Layers:
    f0 = c.metal(steely=True)
    paint = c.hsv((0, 360), (0.0, 0.75), (0.15, 0.85))
    n = c.fbm(beta=2.0, f_low=3)
    chip, level = _patch_mask(c, c.u(0.04, 0.4), c.u(1, 4), edge=0.05)
    rust_under = c.chance(0.6)
    if rust_under:
        rmask, rust, relief = _rust_layer(c, c.u(0.3, 0.9))
        under = _mixc(_col(f0 * 0.01) * torch.ones(3, c.h, c.w), rust, rmask)
        under_spec = _mixc(_col(f0) * torch.ones(3, c.h, c.w), np.full(3, 0.03, np.float32), rmask)
        under_rough = _lerp(torch.full_like(level, c.u(0.3, 0.6)), 0.9 + 0.05 * relief, rmask)
    else:
        relief = n
        under = _col(f0 * 0.01) * torch.ones(3, c.h, c.w)
        under_spec = _col(f0) * torch.ones(3, c.h, c.w)
        under_rough = torch.full_like(level, c.u(0.25, 0.55))
    orange = c.fbm(beta=c.u(1.0, 2.0), f_low=c.u(10, 40))
    paint_c = _col(paint) * (1 + 0.03 * n).unsqueeze(0)
    diffuse = _mixc(paint_c, under, chip)
    spec = _mixc(np.full(3, c.u(0.04, 0.06), np.float32), under_spec, chip)
    rough = _lerp(c.u(0.2, 0.65) + 0.03 * orange, under_rough, chip)
    height = (1 - chip) * 1.0 + 0.03 * orange + chip * 0.1 * relief
    return _Layers(height, diffuse, rough, spec, c.logu(0.4, 6), metal=True)


def _lookup(table: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """``table[idx]`` through index_select (several times faster than advanced indexing)."""
    out = table.index_select(0, idx.reshape(-1))
    return out.view(*idx.shape, *table.shape[1:])


def _stone_color(c: _Ctx) -> np.ndarray:
    """Natural stone: mostly greys, beiges, browns; occasionally reddish or greenish."""
    if c.chance(0.1):  # serpentine, verdigris-stained or mossy stone: greenish but dull
        return c.hsv((70, 160), (0.05, 0.2), (0.15, 0.7))
    return c.hsv(c.choice(((20, 50), (20, 50), (0, 20))), (0.0, 0.35), (0.1, 0.92))


def _terrazzo(c: _Ctx) -> _Layers:
    grain = c.fbm(beta=1.0, f_low=20)
    if c.chance(0.6):  # terrazzo: angular stone chips in a polished matrix
        base = (
            c.hsv((20, 60), (0.0, 0.2), (0.4, 0.9))
            if c.chance(0.8)
            else c.hsv((0, 360), (0.1, 0.4), (0.3, 0.8))
        )
        cells = min(c.logu(8, 40), c.tile / 5)
        f1, f2, cell, ncell = c.cells(cells, jitter=1.0)
        tab = c.table(ncell * 2).view(2, -1)
        gap = c.u(0.05, 0.3)
        keep = (_lookup(tab[0], cell) < c.u(0.3, 0.8)).float()
        chip = _smoothstep(gap, gap + 0.03, f2 - f1) * keep  # shrunken Voronoi polygons = shards
        k = int(c.rng.integers(2, 6))
        cols = [
            _stone_color(c) if c.chance(0.85) else c.hsv((0, 360), (0.3, 0.7), (0.3, 0.8))
            for _ in range(k)
        ]
        pal = torch.stack([_col(p).view(3) for p in cols])
        chips = _lookup(pal, (_lookup(tab[1], cell) * k).long().clamp_max(k - 1)).permute(2, 0, 1)
        diffuse = _mixc(base, chips, chip) * (1 + 0.04 * grain).unsqueeze(0)
        height = 0.2 * chip + 0.1 * grain
        rough = c.u(0.03, 0.3) + 0.02 * grain
        spec = c.u(0.04, 0.07)
        tilt = c.logu(0.1, 2)
    else:  # speckled plastic / resin / granite-like composite
        base = c.hsv((0, 360), (0.0, 0.45), (0.25, 0.9))
        speck = c.fbm(beta=c.u(0.0, 0.8), f_low=c.u(30, 80))
        thr = c.threshold(c.u(0.02, 0.2))
        m = _smoothstep(thr, thr + 0.3, speck)
        sc = c.hsv((0, 360), (0.0, 0.5), (0.05, 0.95))
        diffuse = _mixc(base, sc, m)
        height = grain + 0.2 * speck
        rough = c.u(0.2, 0.6) + 0.03 * grain
        spec = c.u(0.04, 0.06)
        tilt = c.logu(0.2, 4)
    return _Layers(
        height, diffuse, rough.expand(c.h, c.w).clone(), torch.full((3, c.h, c.w), spec), tilt
    )


def _fabric(c: _Ctx) -> _Layers:
    period = max(c.logu(0.012, 0.05), 3.0 / c.tile)
    kind = c.choice(("plain", "twill", "twill", "basket"))
    k = {"plain": 2, "twill": int(c.rng.integers(3, 5)), "basket": 4}[kind]
    fr = c.frame(period, period, multiple_u=k, multiple_v=k, rotate_p=0.15)
    u, v, angle = fr.u, fr.v, fr.angle
    iu, iv = torch.floor(u), torch.floor(v)
    fu, fv = u - iu, v - iv
    if kind == "plain":
        warp_top = torch.remainder(iu + iv, 2) < 1
    elif kind == "twill":
        warp_top = torch.remainder(iu - iv, k) < k / 2
    else:
        warp_top = torch.remainder(torch.floor(iu / 2) + torch.floor(iv / 2), 2) < 1
    gap = c.u(0.05, 0.25)
    prof_warp = torch.sin(math.pi * _smoothstep(gap / 2, 1 - gap / 2, fu)).clamp_min(0).sqrt()
    prof_weft = torch.sin(math.pi * _smoothstep(gap / 2, 1 - gap / 2, fv)).clamp_min(0).sqrt()
    # The thread on top bulges along its length between crossings.
    arch_warp = torch.sin(math.pi * fv).clamp_min(0)
    arch_weft = torch.sin(math.pi * fu).clamp_min(0)
    h_warp = prof_warp * (0.5 + 0.5 * arch_warp)
    h_weft = prof_weft * (0.5 + 0.5 * arch_weft)
    top = warp_top.float()
    height = top * h_warp + (1 - top) * h_weft
    fibre_u = c.noise(1, beta=1.0, f_low=1 / period, anisotropy=8, angle=angle + math.pi / 2)[0]
    fibre_v = c.noise(1, beta=1.0, f_low=1 / period, anisotropy=8, angle=angle)[0]
    fibre = top * fibre_u + (1 - top) * fibre_v
    cw = c.hsv((0, 360), (0.0, 0.6), (0.12, 0.85))
    if c.chance(0.75):  # weft of the same yarn or a close shade (most cloth)
        cf = cw if c.chance(0.5) else c.jitter_color(cw, 0.2, 0.05)
    else:  # contrasting weft: denim, tweed, shot silk
        cf = c.hsv((0, 360), (0.0, 0.4), (0.2, 0.85))
    low = c.fbm(beta=2.5, f_low=1)
    thread = _mixc(cf, cw, top) * (1 + 0.1 * fibre + 0.05 * low).unsqueeze(0)
    shade = 0.55 + 0.45 * height  # fibres in the crevices are darker (occlusion)
    diffuse = thread * shade.unsqueeze(0)
    height = height + 0.1 * fibre
    rough = c.u(0.55, 0.95) - 0.05 * height + 0.03 * fibre
    return _Layers(height, diffuse, rough, _dielectric_spec(c, height, 0.02, 0.045), c.logu(5, 22))


def _cracked(c: _Ctx) -> _Layers:
    mud = c.chance(0.5)
    cells = c.logu(3, 10) if mud else c.logu(4, 16)
    warp = c.noise(2, beta=2.5, f_low=1, f_high=cells * 2) * c.u(0.1, 0.3)
    f1, f2, cell, ncell = c.cells(cells, jitter=1.0, warp=warp)
    edge = f2 - f1
    detail = c.fbm(beta=c.u(1.2, 2.2), f_low=cells)
    width = c.u(0.02, 0.08) if mud else c.u(0.005, 0.03)
    width = max(width, 1.5 * cells / c.tile)  # at least ~1.5 px wide at any size
    crack = 1 - _smoothstep(width * 0.5, width * 1.5, edge + 0.01 * detail)
    tab = c.table(ncell)
    if mud:
        col = c.hsv((18, 45), (0.2, 0.6), (0.25, 0.7))
    else:
        col = c.hsv((20, 60), (0.0, 0.15), (0.55, 0.92))
    alt = c.jitter_color(col, 0.15, 0.04)
    diffuse = _mixc(col, alt, _lookup(tab, cell)) * (1 + 0.06 * detail).unsqueeze(0)
    diffuse = diffuse * (1 - c.u(0.5, 0.9) * crack).unsqueeze(0)
    curl = _smoothstep(0, c.u(0.1, 0.5), edge) if mud else torch.ones_like(edge)
    height = curl * (1 - crack) + c.u(0.05, 0.3) * detail
    rough = (c.u(0.6, 0.95) + 0.03 * detail).expand_as(edge).clone()
    return _Layers(
        height,
        diffuse,
        rough,
        _dielectric_spec(c, edge, 0.02, 0.045),
        c.logu(5, 22) if mud else c.logu(1, 8),
    )


def _leather(c: _Ctx) -> _Layers:
    cells = c.logu(25, 70)
    cells = min(cells, c.tile / 4)  # at least ~4 px per pebble
    warp = c.noise(2, beta=2.5, f_low=cells / 2, f_high=cells * 2) * 0.2
    f1, f2, cell, ncell = c.cells(cells, jitter=1.0, warp=warp)
    pebble = _smoothstep(0.0, c.u(0.2, 0.5), f2 - f1).sqrt()
    crease_n = c.noise(2, beta=2.0, f_low=2, f_high=30)
    crease = 1 - _smoothstep(0, 0.15, crease_n[0].abs())
    base = (
        c.hsv((5, 40), (0.3, 0.75), (0.08, 0.6))
        if c.chance(0.75)
        else c.hsv((0, 360), (0.0, 0.6), (0.05, 0.7))
    )
    low = c.fbm(beta=2.5, f_low=1)
    diffuse = _col(base) * (1 + 0.1 * low + 0.15 * (pebble - 0.5) - 0.2 * crease).unsqueeze(0)
    height = pebble - 0.6 * crease * c.u(0.3, 1.0) + 0.1 * crease_n[1]
    rough = c.u(0.35, 0.7) - 0.08 * pebble + 0.1 * crease
    return _Layers(height, diffuse, rough, _dielectric_spec(c, pebble, 0.04, 0.07), c.logu(2, 10))


def _concrete(c: _Ctx) -> _Layers:
    asphalt = c.chance(0.3)
    n = c.noise(3, beta=c.u(1.8, 2.6), f_low=c.u(1, 3))
    fine = c.fbm(beta=c.u(0.5, 1.2), f_low=c.u(20, 60))
    pores_n = c.fbm(beta=0.5, f_low=40)
    thr = c.threshold(c.u(0.005, 0.05))
    pores = _smoothstep(thr, thr + 0.4, pores_n)
    cells = c.logu(15, 50)
    cells = min(cells, c.tile / 3)
    f1, f2, cell, ncell = c.cells(cells, jitter=1.0)
    tab = c.table(ncell)
    agg = _smoothstep(0.5, 0.3, f1) * (tab[cell] > c.u(0.3, 0.7)).float()
    if asphalt:
        base = c.hsv((0, 360), (0.0, 0.08), (0.1, 0.3))
        aggc = c.hsv((20, 50), (0.0, 0.2), (0.35, 0.75))
        agg_amt = c.u(0.4, 1.0)
    else:
        base = c.hsv((25, 60), (0.0, 0.12), (0.4, 0.8))
        aggc = c.jitter_color(base, 0.25, 0.05)
        agg_amt = c.u(0.0, 0.7)
    diffuse = _col(base) * (1 + c.u(0.05, 0.2) * n[0] + c.u(0.03, 0.12) * fine).unsqueeze(0)
    diffuse = _mixc(diffuse, aggc, agg * agg_amt)
    diffuse = diffuse * (1 - 0.6 * pores).unsqueeze(0)
    height = 0.3 * n[1] + 0.2 * fine + agg * agg_amt * 0.5 - 1.0 * pores
    rough = c.u(0.45, 0.92) + 0.03 * n[2] - 0.05 * agg
    return _Layers(height, diffuse, rough, _dielectric_spec(c, fine, 0.025, 0.05), c.logu(1.5, 12))


def _painted_wall(c: _Ctx) -> _Layers:
    n = c.noise(3, beta=c.u(1.5, 2.5), f_low=c.u(1.5, 5))
    fine = c.fbm(beta=c.u(0.8, 1.6), f_low=c.u(10, 40))
    plaster = c.hsv((20, 55), (0.0, 0.2), (0.5, 0.9))
    paint = c.hsv((0, 360), (0.0, 0.6), (0.3, 0.92))
    coverage = c.u(0.02, 0.5)
    peeled, level = _patch_mask(c, coverage, c.u(1.5, 6), edge=0.04)
    thr = c.threshold(coverage)
    rim = _smoothstep(thr - 0.12, thr, level) * (1 - peeled)  # curled paint edge
    under = _col(plaster) * (1 + 0.15 * n[1] + 0.1 * fine).unsqueeze(0)
    coat = _col(paint) * (1 + 0.05 * n[2] + 0.03 * fine).unsqueeze(0)
    diffuse = _mixc(coat, under, peeled)
    diffuse = diffuse * (1 - 0.15 * rim).unsqueeze(0)
    height = (1 - peeled) * 0.6 + 0.5 * rim + 0.15 * n[1] + c.u(0.05, 0.3) * fine
    rough = _lerp(c.u(0.3, 0.8) + 0.03 * fine, c.u(0.6, 0.95) + 0.03 * fine, peeled)
    return _Layers(height, diffuse, rough, _dielectric_spec(c, fine, 0.03, 0.05), c.logu(0.5, 8))


def _gravel(c: _Ctx) -> _Layers:
    cells = min(c.logu(6, 35), c.tile / 5)
    warp = c.noise(2, beta=2.5, f_low=cells / 2, f_high=cells * 2) * c.u(0.05, 0.2)
    f1, f2, cell, ncell = c.cells(cells, jitter=1.0, warp=warp)
    tab = c.table(ncell * 3).view(3, -1)
    per = [_lookup(tab[i], cell) for i in range(3)]
    size = c.u(0.35, 0.6) + c.u(0.1, 0.3) * per[0]
    # Rounded pebbles: a dome over each cell's core, clipped where neighbours touch.
    core = (1 - f1 / size).clamp(0, 1)
    stone = _smoothstep(0.0, 0.15, core) * _smoothstep(0.0, 0.06, f2 - f1)
    soil = c.hsv((18, 45), (0.15, 0.55), (0.12, 0.45))
    ca = _stone_color(c)
    cb = c.jitter_color(ca, 0.45, 0.12)
    detail = c.fbm(beta=1.2, f_low=cells)
    stones = _mixc(ca, cb, per[1]) * (1 + 0.08 * detail).unsqueeze(0)
    soilc = _col(soil) * (1 + 0.15 * c.fbm(beta=1.5, f_low=4)).unsqueeze(0)
    diffuse = _mixc(soilc, stones, stone)
    height = stone * (0.5 + 0.5 * per[2]) * core.sqrt() + 0.08 * detail
    rough = _lerp(torch.full_like(f1, c.u(0.7, 1.0)), c.u(0.4, 0.85) + 0.1 * (per[1] - 0.5), stone)
    return _Layers(height, diffuse, rough, _dielectric_spec(c, f1, 0.03, 0.05), c.logu(10, 35))


def _bark(c: _Ctx) -> _Layers:
    """Bark: plates elongated along the trunk separated by deep furrows, fibrous detail."""
    vertical = c.tileable or c.chance(0.8)
    angle = math.pi / 2 if vertical else c.u(0, math.pi)
    cells = c.logu(3, 12)
    stretch = c.u(2.0, 5.0)
    warp = c.noise(2, beta=2.5, f_low=1, f_high=cells * 2, anisotropy=3, angle=angle) * c.u(
        0.1, 0.3
    )
    # worley() stretches along x (columns): transpose the grid for trunk-aligned plates.
    if vertical:
        f1, f2, cell, ncell = worley(
            c.rng,
            c.w,
            c.h,
            cells,
            tileable=c.tileable,
            stretch=stretch,
            warp=warp.transpose(1, 2).flip(0).contiguous(),
        )
        f1, f2, cell = f1.T, f2.T, cell.T
    else:
        f1, f2, cell, ncell = c.cells(cells, stretch=stretch, warp=warp)
    plate = _smoothstep(0.0, c.u(0.1, 0.4), f2 - f1)
    fibre = c.noise(2, beta=c.u(1.0, 1.8), f_low=c.u(8, 30), anisotropy=c.u(4, 12), angle=angle)
    ridge = 1 - fibre[0].abs()
    fine = c.fbm(beta=1.0, f_low=30)
    ca = c.hsv((15, 45), (0.08, 0.4), (0.3, 0.65))
    cb = c.jitter_color(ca * c.u(0.25, 0.5), 0.15)
    tab = c.table(ncell)
    face = _mixc(ca, c.jitter_color(ca, 0.2, 0.05), _lookup(tab, cell))
    diffuse = _mixc(_col(cb) * torch.ones_like(face), face, plate * (0.8 + 0.2 * ridge))
    diffuse = diffuse * (1 + 0.08 * fine + 0.05 * fibre[1]).unsqueeze(0)
    if c.chance(0.3):  # lichen
        lm = _smoothstep(1.0, 1.6, c.fbm(beta=2.0, f_low=3) + 0.3 * fine) * plate
        diffuse = _mixc(diffuse, c.hsv((60, 110), (0.2, 0.5), (0.35, 0.7)), lm)
    height = plate + 0.25 * ridge * plate + 0.1 * fine
    rough = (c.u(0.55, 0.95) + 0.02 * fine).expand_as(fine).clone()
    return _Layers(height, diffuse, rough, _dielectric_spec(c, fine, 0.02, 0.045), c.logu(6, 28))


_FAMILY_FUNCS: dict[str, Callable[[_Ctx], _Layers]] = {
    "stone": _stone,
    "cobbles": _cobbles,
    "tiles": _tiles,
    "bricks": _bricks,
    "planks": _planks,
    "wood": _wood,
    "brushed_metal": _brushed_metal,
    "scratched_metal": _scratched_metal,
    "rusty_metal": _rusty_metal,
    "painted_metal": _painted_metal,
    "terrazzo": _terrazzo,
    "fabric": _fabric,
    "cracked": _cracked,
    "leather": _leather,
    "concrete": _concrete,
    "painted_wall": _painted_wall,
    "gravel": _gravel,
    "bark": _bark,
}

FAMILIES: tuple[str, ...] = tuple(_FAMILY_FUNCS)
"""Names of the material families, in a fixed order."""

# Sampling weights: roughly the mix of a material library (stone/ground/wood/metal heavy).
_WEIGHTS = np.array(
    [
        1.4,  # stone
        1.0,  # cobbles
        1.0,  # tiles
        1.0,  # bricks
        1.0,  # planks
        0.8,  # wood
        0.7,  # brushed_metal
        0.7,  # scratched_metal
        0.9,  # rusty_metal
        0.8,  # painted_metal
        0.7,  # terrazzo
        0.9,  # fabric
        0.8,  # cracked
        0.6,  # leather
        1.2,  # concrete
        0.8,  # painted_wall
        1.0,  # gravel
        0.6,  # bark
    ]
)
_WEIGHTS = _WEIGHTS / _WEIGHTS.sum()


# ====================================================================== post-processing
def _dirt(c: _Ctx, layers: _Layers) -> None:
    """Overlay of dirt, dust or water stains (in place): darker/greyer albedo, rougher, duller."""
    n = c.noise(2, beta=c.u(1.8, 2.8), f_low=c.u(0.7, 3))
    grain = c.fbm(beta=1.0, f_low=30)
    thr = c.threshold(c.u(0.1, 0.7))
    mask = _smoothstep(thr - 0.3, thr + c.u(0.3, 1.5), n[0] + 0.25 * grain) * c.u(0.2, 0.7)
    if c.chance(0.5):  # dirt gathers in crevices
        cav = layers.height - _box_blur(layers.height, max(1, c.tile // 40), c.tileable)
        cav = (-cav / (cav.std() + 1e-6)).clamp(0, 2) / 2
        mask = (mask + cav * c.u(0.2, 0.6)).clamp(0, 1)
    dirt = c.hsv((15, 50), (0.1, 0.5), (0.1, 0.45))
    dirt_c = _col(dirt) * (1 + 0.25 * grain).unsqueeze(0)
    layers.diffuse = _mixc(layers.diffuse, dirt_c, mask)
    layers.roughness = _lerp(layers.roughness, c.u(0.8, 1.0), mask)
    layers.specular = _mixc(layers.specular, np.full(3, 0.03, np.float32), mask)
    layers.height = (
        layers.height + c.u(0.0, 0.3) * mask * (n[1] * 0.3 + grain * 0.2) * layers.height.std()
    )


def _cavity_darkening(c: _Ctx, layers: _Layers) -> None:
    """Baked ambient occlusion: scanned albedo maps are darker in crevices (in place)."""
    h = layers.height
    cav = h - _box_blur(h, max(1, int(c.tile * c.u(0.01, 0.05))), c.tileable)
    cav = cav / (cav.std() + 1e-6)
    ao = 1 - c.u(0.03, 0.2) * (-cav).clamp(0, 2.5)
    layers.diffuse = layers.diffuse * ao.unsqueeze(0)


def height_to_normal(
    height: torch.Tensor, strength: float | torch.Tensor = 1.0, tileable: bool = False
) -> torch.Tensor:
    """Unit OpenGL normals of a height field by central differences.

    With x = column and y = −row (row index grows downwards), the surface z = s·h has normal
    ∝ (−s·∂h/∂col, +s·∂h/∂row, 1).

    Args:
        height: ``[B, 1, H, W]`` height in pixel units (one unit of height = one pixel).
        strength: bump multiplier s.
        tileable: wrap around at the borders (else replicate).

    Returns:
        ``[B, 3, H, W]`` unit normals.

    Example:
        >>> ramp = torch.arange(4.0).view(1, 1, 4, 1).expand(1, 1, 4, 4)  # rises downwards
        >>> n = height_to_normal(ramp)
        >>> bool((n[:, 1] > 0).all())  # faces up (+y), towards the lower, upper part
        True
    """
    check_shape(height, "B,1,H,W", name="height")
    mode = "circular" if tileable else "replicate"
    p = F.pad(height, (1, 1, 1, 1), mode=mode)
    d_col = (p[:, :, 1:-1, 2:] - p[:, :, 1:-1, :-2]) / 2
    d_row = (p[:, :, 2:, 1:-1] - p[:, :, :-2, 1:-1]) / 2
    sx = (-strength * d_col).clamp(-_MAX_SLOPE, _MAX_SLOPE)
    sy = (strength * d_row).clamp(-_MAX_SLOPE, _MAX_SLOPE)
    # Explicit rsqrt: F.normalize / norm(dim=1) are ~50x slower on CPU for [B,3,H,W] here.
    inv = torch.rsqrt(sx * sx + sy * sy + 1)
    return torch.cat([sx * inv, sy * inv, inv], dim=1)


def _finish(c: _Ctx, layers: _Layers) -> Svbrdf:
    # Overall albedo level: palettes are drawn in sRGB value ranges that reach high; real
    # scanned albedos sit lower on average (see docs: generated vs shared/data statistics).
    layers.diffuse = layers.diffuse * float(np.clip(math.exp(c.rng.normal(-0.25, 0.3)), 0.35, 1.15))
    if c.chance(0.6):
        _cavity_darkening(c, layers)
    if c.chance(0.35):
        _dirt(c, layers)
    # Exact, tileability-preserving orientation changes (square-pixel grid symmetries).
    k = int(c.rng.integers(4)) if c.h == c.w else 2 * int(c.rng.integers(2))
    flip = c.chance(0.5)

    def orient(t: torch.Tensor) -> torch.Tensor:
        t = torch.rot90(t, k, dims=(-2, -1)) if k else t
        return t.flip(-1) if flip else t

    height = orient(layers.height)[None, None]
    # Scale the bump so that the RMS tilt matches the family's target (size independent).
    mode = "circular" if c.tileable else "replicate"
    p = F.pad(height, (1, 1, 1, 1), mode=mode)
    gx = (p[:, :, 1:-1, 2:] - p[:, :, 1:-1, :-2]) / 2
    gy = (p[:, :, 2:, 1:-1] - p[:, :, :-2, 1:-1]) / 2
    rms = float(torch.sqrt((gx * gx + gy * gy).mean()))
    strength = math.tan(math.radians(layers.tilt)) / max(rms, 1e-8)
    normal = height_to_normal(height, strength, c.tileable)
    diffuse = orient(layers.diffuse).clamp(0.0, 0.9).unsqueeze(0)
    rough = orient(layers.roughness).clamp(0.02, 1.0)[None, None]
    spec = orient(layers.specular).clamp(0.0, 1.0).unsqueeze(0)
    return Svbrdf(normal.contiguous(), diffuse.contiguous(), rough.contiguous(), spec.contiguous())


# ====================================================================== public API
def sample_family(seed: int) -> str:
    """The family :func:`generate` uses for ``seed`` when none is given (weighted draw)."""
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFFFFFFFFFF, 0xFA])
    return FAMILIES[int(rng.choice(len(FAMILIES), p=_WEIGHTS))]


def generate(
    seed: int,
    size: int | tuple[int, int] = 256,
    family: str | None = None,
    tileable: bool = False,
    device: torch.device | str = "cpu",
) -> Svbrdf:
    """One procedural material, deterministic for ``(seed, size, family, tileable)``.

    Args:
        seed: any non-negative integer.
        size: side in pixels, or ``(height, width)``; any size ≥ 8.
        family: one of :data:`FAMILIES`; ``None`` draws one with :func:`sample_family`.
        tileable: make every map periodic (opposite edges continue each other).
        device: where the returned maps live (they are computed on the CPU).

    Returns:
        A validated batch-1 :class:`~swatch.maps.Svbrdf`.

    Example:
        >>> m = generate(0, 64, family="bricks")
        >>> m.normal.shape
        torch.Size([1, 3, 64, 64])
    """
    h, w = (size, size) if isinstance(size, int) else (int(size[0]), int(size[1]))
    if h < 8 or w < 8:
        raise SwatchError(f"procedural materials need at least 8x8 pixels, got {w}x{h}")
    if family is None:
        family = sample_family(seed)
    if family not in _FAMILY_FUNCS:
        raise SwatchError(f"unknown material family {family!r} — use one of: {', '.join(FAMILIES)}")
    rng = np.random.default_rng(int(seed) & 0xFFFFFFFFFFFFFFFF)
    ctx = _Ctx(rng, h, w, bool(tileable))
    with torch.no_grad():
        layers = _FAMILY_FUNCS[family](ctx)
        svbrdf = _finish(ctx, layers)
    return svbrdf.validate(f"procedural {family} seed {seed}").to(device)


def generate_batch(
    seeds: list[int],
    size: int | tuple[int, int] = 256,
    family: str | None = None,
    tileable: bool = False,
    device: torch.device | str = "cpu",
) -> Svbrdf:
    """:func:`generate` for each seed, concatenated along the batch dimension."""
    if len(seeds) == 0:
        raise SwatchError("generate_batch needs at least one seed")
    return Svbrdf.cat([generate(s, size, family, tileable, device) for s in seeds])
