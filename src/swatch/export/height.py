"""Maps derived from the normals: height (Poisson integration), ambient occlusion from height,
and a seamless (tileable) version of a whole material.

Units: heights are in **pixels** (a slope of 1 rises one pixel per pixel), so they do not depend
on how large the texture is shown; :func:`normalize_height` maps them to [0, 1] for storage and
returns the range to put in a displacement node.

Periodicity: the FFT integrates on a torus. A tileable material is integrated as it is; any other
is mirrored to twice its size first (even extension of the height, odd of the slopes across each
edge), which is the Neumann-boundary (DCT) Poisson solution and has no wrap-around artefacts.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from swatch.errors import SwatchError
from swatch.maps import Svbrdf
from swatch.shapes import check_shape

# Slopes are clamped where normals lie almost in the plane: n_z ≥ 0.05 is a slope of ≤ 20 px/px.
_MIN_NZ = 0.05
# A wrap-around edge counts as seamless when its jump is at most this multiple of the typical
# neighbour difference inside the map.
SEAM_RATIO_TILEABLE = 1.5


def _check(name: str, t: torch.Tensor, channels: int) -> None:
    check_shape(t, f"B,{channels},H,W", name=name)


def slopes_from_normals(normal: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Height derivatives per pixel: ``(dh/dcol, dh/drow)``, each ``[B, 1, H, W]``.

    With OpenGL normals n ∝ (−∂h/∂x, −∂h/∂y, 1) and rows growing downwards (−y):
    dh/dcol = −n_x/n_z and dh/drow = +n_y/n_z.
    """
    _check("normal", normal, 3)
    nz = normal[:, 2:3].clamp_min(_MIN_NZ)
    return -normal[:, 0:1] / nz, normal[:, 1:2] / nz


def normals_from_height(height: torch.Tensor, periodic: bool = True) -> torch.Tensor:
    """Unit OpenGL normals of a height field in pixel units (central differences).

    Args:
        height: ``[B, 1, H, W]``.
        periodic: wrap around the edges (else replicate them).

    Returns:
        ``[B, 3, H, W]``.
    """
    _check("height", height, 1)
    mode = "circular" if periodic else "replicate"
    p = F.pad(height, (1, 1, 1, 1), mode=mode)
    dcol = (p[:, :, 1:-1, 2:] - p[:, :, 1:-1, :-2]) / 2
    drow = (p[:, :, 2:, 1:-1] - p[:, :, :-2, 1:-1]) / 2
    return F.normalize(torch.cat([-dcol, drow, torch.ones_like(dcol)], dim=1), dim=1)


def _poisson_periodic(gx: torch.Tensor, gy: torch.Tensor) -> torch.Tensor:
    """Least-squares height of periodic slopes (gx along columns, gy along rows), zero mean.

    Slopes are sampled at pixel centres; averaging them to the half-pixel points between
    neighbours and taking forward differences gives the spectral solver
    Ĥ = (−i·sin ωx·Ĝx − i·sin ωy·Ĝy) / (4 sin²(ωx/2) + 4 sin²(ωy/2)).
    """
    h, w = gx.shape[-2:]
    wx = 2 * math.pi * torch.fft.fftfreq(w, dtype=torch.float64)
    wy = 2 * math.pi * torch.fft.fftfreq(h, dtype=torch.float64)
    sx, sy = torch.sin(wx).view(1, w), torch.sin(wy).view(h, 1)
    denom = 4 * torch.sin(wx / 2).view(1, w) ** 2 + 4 * torch.sin(wy / 2).view(h, 1) ** 2
    denom[0, 0] = 1.0  # the mean height is free; set it to 0 below
    gxf = torch.fft.fft2(gx.double())
    gyf = torch.fft.fft2(gy.double())
    hf = (-1j * sx * gxf - 1j * sy * gyf) / denom
    hf[..., 0, 0] = 0
    return torch.fft.ifft2(hf).real.to(gx.dtype)


def height_from_normals(normal: torch.Tensor, periodic: bool | None = None) -> torch.Tensor:
    """Integrate a normal map into a height field (Poisson / Frankot–Chellappa, in pixels).

    Args:
        normal: ``[B, 3, H, W]`` unit OpenGL normals.
        periodic: treat the map as tileable (wrap-around); ``None`` decides from the map itself
            with :func:`is_periodic_height`.

    Returns:
        ``[B, 1, H, W]`` zero-mean height in pixel units.

    Example:
        >>> n = torch.zeros(1, 3, 8, 8); n[:, 2] = 1
        >>> float(height_from_normals(n).abs().max())
        0.0
    """
    _check("normal", normal, 3)
    gx, gy = slopes_from_normals(normal)
    if periodic is None:
        periodic = is_periodic_height(normal)
    if periodic:
        return _poisson_periodic(gx, gy)
    h, w = gx.shape[-2:]
    # Mirror across the right and bottom edges: h is even, its derivative across the mirror odd.
    gx2 = torch.cat([gx, -gx.flip(-1)], dim=-1)
    gy2 = torch.cat([gy, gy.flip(-1)], dim=-1)
    gx2 = torch.cat([gx2, gx2.flip(-2)], dim=-2)
    gy2 = torch.cat([gy2, -gy2.flip(-2)], dim=-2)
    full = _poisson_periodic(gx2, gy2)[..., :h, :w]
    return full - full.mean(dim=(-2, -1), keepdim=True)


def is_periodic_height(normal: torch.Tensor) -> bool:
    """Whether a normal map can be the gradient of a *periodic* height field.

    Its edges must match (:func:`is_tileable`) and its mean slope must vanish: the slopes of a
    periodic height average to zero, so a constant tilt (a plane photographed at an angle, a
    ramp) means the map has to be integrated with mirrored boundaries instead.
    """
    if not is_tileable(normal):
        return False
    gx, gy = slopes_from_normals(normal)
    for g in (gx, gy):
        mean, spread = float(g.mean()), float(g.std())
        if abs(mean) > 0.1 * spread + 1e-3:
            return False
    return True


def normalize_height(height: torch.Tensor) -> tuple[torch.Tensor, float, float]:
    """Map a height field to [0, 1] for storage.

    Returns:
        ``(h01, minimum, range)`` with ``height = minimum + h01 · range`` (pixel units; a flat
        map has range 0 and ``h01`` = 0.5).
    """
    lo, hi = float(height.min()), float(height.max())
    span = hi - lo
    if span < 1e-9:
        return torch.full_like(height, 0.5), lo, 0.0
    return (height - lo) / span, lo, span


def ambient_occlusion(
    height: torch.Tensor,
    radius: float = 32.0,
    directions: int = 8,
    steps: int = 8,
    periodic: bool = True,
) -> torch.Tensor:
    """Horizon-based ambient occlusion of a height field (pixels), in [0, 1] (1 = unoccluded).

    For each of ``directions`` azimuths the highest horizon elevation β within ``radius`` pixels
    is found; the cosine-weighted sky visible above it is cos²β = 1/(1 + tan²β), averaged over
    the azimuths (an unoccluded flat point gets exactly 1).

    Args:
        height: ``[B, 1, H, W]`` heights in pixel units (e.g. from :func:`height_from_normals`).
        radius: search distance in pixels.
        directions: azimuths sampled.
        steps: samples per azimuth, spaced geometrically from 1 px to ``radius``.
        periodic: wrap around the edges (tileable maps) or clamp to them.
    """
    _check("height", height, 1)
    if radius < 1 or directions < 1 or steps < 1:
        raise SwatchError("ambient occlusion needs radius ≥ 1 and at least one direction and step")
    dists = torch.logspace(0, math.log10(radius), steps, dtype=torch.float64).tolist()
    pad = int(math.ceil(radius)) + 1
    padded = F.pad(height, (pad, pad, pad, pad), mode="circular" if periodic else "replicate")
    h, w = height.shape[-2:]
    visible = torch.zeros_like(height)
    for k in range(directions):
        phi = 2 * math.pi * k / directions
        tan_max = torch.zeros_like(height)
        for d in dists:
            dx, dy = round(d * math.cos(phi)), round(d * math.sin(phi))
            if dx == 0 and dy == 0:
                continue
            shifted = padded[..., pad + dy : pad + dy + h, pad + dx : pad + dx + w]
            tan_max = torch.maximum(tan_max, (shifted - height) / math.hypot(dx, dy))
        visible += 1 / (1 + tan_max * tan_max)
    return (visible / directions).clamp(0, 1)


# --------------------------------------------------------------------- seams and tiling
def seam_ratio(image: torch.Tensor) -> float:
    """Jump across the wrap-around edges relative to the typical neighbour difference inside.

    About 1 for a tileable map; much larger where the opposite edges do not match.
    """
    inner = (image[..., :, 1:] - image[..., :, :-1]).abs().mean() + (
        image[..., 1:, :] - image[..., :-1, :]
    ).abs().mean()
    wrap = (image[..., :, 0] - image[..., :, -1]).abs().mean() + (
        image[..., 0, :] - image[..., -1, :]
    ).abs().mean()
    return float(wrap / inner.clamp_min(1e-8))


def is_tileable(image: torch.Tensor, ratio: float = SEAM_RATIO_TILEABLE) -> bool:
    """Whether a map's opposite edges continue each other (see :func:`seam_ratio`)."""
    return seam_ratio(image) <= ratio


def material_is_tileable(svbrdf: Svbrdf, ratio: float = SEAM_RATIO_TILEABLE) -> bool:
    """Whether every map of a material continues across its opposite edges."""
    return all(is_tileable(t, ratio) for _, t in svbrdf.items())


def _edge_weight(n: int, band: float, dtype: torch.dtype) -> torch.Tensor:
    """1 in the middle, falling smoothly to 0 at both ends over ``band`` of the length."""
    u = (torch.arange(n, dtype=torch.float64) + 0.5) / n
    t = (torch.minimum(u, 1 - u) / band).clamp(0, 1)
    return (t * t * (3 - 2 * t)).to(dtype)


def _blend(a: torch.Tensor, b: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    """Variance-preserving blend: a plain lerp of two uncorrelated textures washes out contrast
    in the transition (Heitz & Neyret 2018); dividing by √(w²+(1−w)²) about the mean restores it."""
    mean = a.mean(dim=(-2, -1), keepdim=True)
    mixed = w * a + (1 - w) * b
    return mean + (mixed - mean) / torch.sqrt(w * w + (1 - w) * (1 - w))


def _tile_axis(svbrdf: Svbrdf, axis: int, band: float) -> Svbrdf:
    n = svbrdf.normal.shape[axis]
    w = _edge_weight(n, band, svbrdf.dtype)
    w = w.view(1, 1, n, 1) if axis == -2 else w.view(1, 1, 1, n)
    rolled = svbrdf.map(lambda t: torch.roll(t, n // 2, dims=axis))

    def slopes(nrm: torch.Tensor) -> torch.Tensor:
        return nrm[:, :2] / nrm[:, 2:3].clamp_min(_MIN_NZ)

    sxy = _blend(slopes(svbrdf.normal), slopes(rolled.normal), w)
    normal = F.normalize(torch.cat([sxy, torch.ones_like(sxy[:, :1])], dim=1), dim=1)
    return Svbrdf(
        normal,
        _blend(svbrdf.diffuse, rolled.diffuse, w).clamp(0, 1),
        _blend(svbrdf.roughness, rolled.roughness, w).clamp(0, 1),
        _blend(svbrdf.specular, rolled.specular, w).clamp(0, 1),
    )


def make_map_tileable(image: torch.Tensor, band: float = 0.15) -> torch.Tensor:
    """One scalar or colour map ``[B, C, H, W]`` made seamless as :func:`make_tileable` does
    the albedos and roughness (same bands, same weights), so extra maps stay aligned with them."""
    if not 0 < band < 0.5:
        raise SwatchError(f"tileable band must lie in (0, 0.5), got {band}")
    for axis in (-1, -2):
        n = image.shape[axis]
        w = _edge_weight(n, band, image.dtype)
        w = w.view(1, 1, n, 1) if axis == -2 else w.view(1, 1, 1, n)
        image = _blend(image, torch.roll(image, n // 2, dims=axis), w).clamp(0, 1)
    return image


def make_tileable(svbrdf: Svbrdf, band: float = 0.15) -> Svbrdf:
    """Make a material seamless as a repeating texture ("offset and blend").

    Each axis in turn: the material shifted by half its size (whose own seam then lies in the
    middle) replaces a band of width ``band`` at the edges, blended in with a smooth,
    variance-preserving weight; normals are blended as slopes. The middle ``1 − 2·band`` of the
    map is kept as it is. The result wraps around continuously in both directions.

    Args:
        svbrdf: maps ``[B, C, H, W]``.
        band: fraction of the width (and of the height) re-synthesised at each edge, in (0, 0.5).
    """
    if not 0 < band < 0.5:
        raise SwatchError(f"tileable band must lie in (0, 0.5), got {band}")
    if min(svbrdf.height, svbrdf.width) < 8:
        raise SwatchError(
            f"a {svbrdf.width}x{svbrdf.height} material is too small to make tileable"
        )
    return _tile_axis(_tile_axis(svbrdf, -1, band), -2, band)
