"""Fast, seeded noise primitives for procedural materials (docs/design.md §5.1).

Everything here is vectorised torch on ``[H, W]`` fields (no per-pixel Python loops) and takes
its randomness from a ``numpy.random.Generator`` so that a seed fixes the output exactly.
Feature sizes are expressed in **cycles per tile**, the tile being the longer image side, so a
material keeps its look when generated at 256 or 1024 px (only finer detail is added).

* :func:`spectral_noise` — Fourier synthesis of band-limited power-law (fBm-like) noise. One
  inverse real FFT per field; periodic by construction (tileable for free), isotropic or
  stretched along any angle (wood grain, brushed streaks) without resampling.
* :func:`worley` — cellular (Worley/Voronoi) distances F1, F2 and the nearest cell's index,
  from a jittered point per grid cell and a 3×3 neighbourhood search; periodic on request.
* :func:`perlin` — classic gradient (Perlin) noise on a coarse lattice, used for the
  low-frequency mixing masks of fine-tuning (docs/design.md §6.3, without the original
  extrapolation quirk).
"""

from __future__ import annotations

import functools
import math

import numpy as np
import torch

__all__ = [
    "good_fft_size",
    "normalize_field",
    "perlin",
    "spectral_noise",
    "worley",
]


def good_fft_size(n: int) -> int:
    """Smallest integer ≥ ``n`` whose prime factors are 2, 3 and 5 (fast FFT lengths)."""
    if n < 1:
        raise ValueError(f"FFT size must be positive, got {n}")
    m = n
    while True:
        k = m
        for p in (2, 3, 5):
            while k % p == 0:
                k //= p
        if k == 1:
            return m
        m += 1


def normalize_field(x: torch.Tensor, eps: float = 1e-8) -> torch.Tensor:
    """Zero mean, unit standard deviation over the last two dimensions."""
    mean = x.mean(dim=(-2, -1), keepdim=True)
    std = x.std(dim=(-2, -1), keepdim=True)
    return (x - mean) / (std + eps)


@functools.lru_cache(maxsize=32)
def _frequency_grid(
    h: int, w: int, tile: int
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Frequencies (cycles per ``tile`` pixels) of an rfft2 of an ``h × w`` field: ``fy, fx``,
    ``|f|`` and ``log |f|``. Results are shared between calls: never modify them in place."""
    fy = torch.fft.fftfreq(h, dtype=torch.float32) * tile
    fx = torch.fft.rfftfreq(w, dtype=torch.float32) * tile
    fy2, fx2 = fy[:, None].expand(h, fx.shape[0]), fx[None, :].expand(h, fx.shape[0])
    f = torch.sqrt(fx2 * fx2 + fy2 * fy2).clamp_min(1e-3)
    return fy2, fx2, f, f.log()


def _uniform(rng: np.random.Generator, shape: tuple[int, ...]) -> torch.Tensor:
    """Uniform (0, 1) float32 from 16-bit integers: ~10x cheaper than float normals here."""
    u = torch.from_numpy(rng.integers(0, 65536, shape, dtype=np.uint16).astype(np.float32))
    return (u + 0.5) * (1.0 / 65536.0)


def _band_rows(fy: torch.Tensor, f_cut: float) -> torch.Tensor:
    return torch.nonzero(fy[:, 0].abs() <= f_cut).flatten()


def spectral_noise(
    rng: np.random.Generator,
    height: int,
    width: int,
    *,
    count: int = 1,
    beta: float = 2.0,
    f_low: float = 1.0,
    f_high: float | None = None,
    anisotropy: float = 1.0,
    angle: float = 0.0,
    tileable: bool = True,
) -> torch.Tensor:
    """Band-limited power-law noise by Fourier synthesis, ``[count, H, W]``, zero mean, unit std.

    The power spectrum is ∝ f^(−β) between a soft low cut ``f_low`` and a Gaussian high cut
    ``f_high`` (both in cycles per tile = the longer image side). β = 2 looks like natural
    textures (fBm with H ≈ 0.5); β → 0 is white-ish, β = 3–4 smooth blobs. Complex Gaussian
    coefficients are drawn (Box–Muller from 16-bit uniforms) only where the high cut leaves
    energy, then one inverse real FFT makes each field.

    Anisotropy stretches the features along ``angle`` (radians from the +column axis towards
    +row): the frequency along that direction is weighted by ``anisotropy`` (> 1 gives streaks).

    Args:
        rng: source of randomness.
        height, width: output size in pixels.
        count: number of independent fields drawn at once.
        beta: spectral exponent.
        f_low: low cut (cycles per tile); features larger than ~1/f_low tiles are removed.
        f_high: high cut (cycles per tile); ``None`` keeps everything up to Nyquist.
        anisotropy: streak elongation factor ≥ 1.
        angle: streak direction in radians.
        tileable: periodic output. Otherwise the field is synthesised on a larger canvas and
            cropped, so opposite edges do not match.

    Returns:
        ``[count, height, width]`` float32.

    Example:
        >>> n = spectral_noise(np.random.default_rng(0), 32, 48, count=2)
        >>> tuple(n.shape)
        (2, 32, 48)
    """
    if height < 1 or width < 1:
        raise ValueError(f"noise size must be positive, got {height}x{width}")
    tile = max(height, width)
    if tileable:
        hp, wp = height, width
    else:
        hp, wp = good_fft_size(height + height // 8 + 2), good_fft_size(width + width // 8 + 2)
    fy, fx, f, logf = _frequency_grid(hp, wp, tile)
    if anisotropy != 1.0:
        c, s = math.cos(angle), math.sin(angle)
        fu = fx * c + fy * s
        fv = -fx * s + fy * c
        f = torch.sqrt((fu * anisotropy) ** 2 + fv**2).clamp_min(1e-3)
        logf = f.log()
        if f_high is None:
            # A stretched band-limited field: without this cut the grid would keep along-streak
            # modes up to the pixel Nyquist and the streaks would lose their length.
            f_high = tile / 2
    # Only rows/columns within 3.5 f_high carry energy (exp(−12) of the peak beyond).
    rows = cols = None
    if f_high is not None and anisotropy == 1.0 and 3.5 * f_high < tile / 2:
        cut = 3.5 * f_high
        rows = _band_rows(fy, cut)
        cols = int(torch.count_nonzero(fx[0] <= cut))
        f = f[rows, :cols]
        logf = logf[rows, :cols]
    t = f / max(f_low, 1e-3)
    t2 = t * t
    amp = torch.exp(logf * (-beta / 2)) * (1 - torch.exp(-(t2 * t2)))
    if f_high is not None:
        amp = amp * torch.exp(-((f / f_high) ** 2))
    if rows is None or rows[0] == 0:
        amp[0, 0] = 0.0
    shape = (count, *amp.shape)
    radius = torch.sqrt(-2 * torch.log(_uniform(rng, shape))) * amp
    phase = _uniform(rng, shape) * (2 * math.pi)
    coef = torch.complex(radius * torch.cos(phase), radius * torch.sin(phase))
    if rows is not None:
        spec = torch.zeros((count, hp, wp // 2 + 1), dtype=torch.complex64)
        spec[:, rows, :cols] = coef
    else:
        spec = coef
    field = torch.fft.irfft2(spec, s=(hp, wp))
    if not tileable:
        field = field[:, :height, :width]
    return normalize_field(field)


def worley(
    rng: np.random.Generator,
    height: int,
    width: int,
    cells: float,
    *,
    jitter: float = 0.9,
    tileable: bool = True,
    warp: torch.Tensor | None = None,
    stretch: float = 1.0,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, int]:
    """Cellular noise: distances to the nearest and second-nearest feature points.

    One feature point per grid cell, jittered by ``jitter`` (0 = regular grid, 1 = fully random),
    searched in the 3×3 neighbourhood — exact for jitter ≤ 1 without warp.

    Args:
        rng: source of randomness.
        height, width: output size in pixels.
        cells: number of cells across the tile (longer side).
        jitter: feature point jitter in [0, 1].
        tileable: periodic output (cell counts are rounded to integers per axis).
        warp: optional ``[2, H, W]`` domain offset (x, y) in cell units for organic shapes.
        stretch: > 1 elongates cells along x.

    Returns:
        ``(f1 [H,W], f2 [H,W], cell [H,W] long, n_cells)``: distances in cell units, the flat
        index of the nearest cell (for per-cell random values from a table of ``n_cells``).

    Example:
        >>> f1, f2, cell, n = worley(np.random.default_rng(0), 16, 16, 4)
        >>> bool((f2 >= f1).all()), n
        (True, 16)
    """
    tile = max(height, width)
    nx_f = width / tile * cells / stretch
    ny_f = height / tile * cells
    if tileable:
        nx, ny = max(1, round(nx_f)), max(1, round(ny_f))
        sx, sy = nx / width, ny / height
        tx, ty = nx, ny
    else:
        # A table wider than the image: the plane is periodic with a period the image never
        # shows, which keeps the neighbour search branch-free.
        nx, ny = math.ceil(nx_f), math.ceil(ny_f)
        sx, sy = nx_f / width, ny_f / height
        tx, ty = nx + 6, ny + 6
    xx, yy = _grid(height, width, sx, sy)
    if warp is not None:
        xx = xx + warp[0]
        yy = yy + warp[1]
    # Wrap the coordinates into the table once; the 3x3 search then reads a table padded by
    # one cell on each side (with wrapped copies), so no per-neighbour modulo is needed.
    xx = xx - torch.floor(xx * (1.0 / tx)) * tx  # torch.remainder is slow on CPU
    yy = yy - torch.floor(yy * (1.0 / ty)) * ty
    ix = torch.floor(xx).clamp_max(tx - 1)
    iy = torch.floor(yy).clamp_max(ty - 1)
    fx = xx - ix
    fy = yy - iy
    pts = rng.random((2, ty, tx), dtype=np.float32)
    pts = 0.5 + jitter * (pts - 0.5)
    ids = np.arange(ty * tx, dtype=np.int64).reshape(ty, tx)
    pad_x = torch.from_numpy(np.pad(pts[0], 1, mode="wrap")).reshape(-1)
    pad_y = torch.from_numpy(np.pad(pts[1], 1, mode="wrap")).reshape(-1)
    pad_id = torch.from_numpy(np.pad(ids, 1, mode="wrap")).reshape(-1)
    stride = tx + 2
    base = (iy.long() + 1) * stride + (ix.long() + 1)
    # Squared distances are quantised to 2^-14 and the neighbour's code (0..8) is stored in
    # the 4 low bits of an exactly representable float, so plain min/max track both the
    # distances and which neighbour is nearest (no torch.where, several times faster on CPU).
    big = float(2**24)
    f1 = torch.full_like(xx, big)
    f2 = torch.full_like(xx, big)
    s2 = stretch * stretch
    flat = base.reshape(-1)
    offsets = []
    neg_fx, neg_fy = -fx, -fy
    tmp = torch.empty_like(fx)
    for code, (oy, ox) in enumerate((a, b) for a in (-1, 0, 1) for b in (-1, 0, 1)):
        off = oy * stride + ox
        offsets.append(off)
        idx = flat + off
        # In-place arithmetic: fewer temporaries, fewer page faults on a busy machine.
        ddx = pad_x.index_select(0, idx).view_as(fx).add_(neg_fx).add_(float(ox))
        ddy = pad_y.index_select(0, idx).view_as(fy).add_(neg_fy).add_(float(oy))
        d2 = ddx.mul_(ddx).mul_(s2).addcmul_(ddy, ddy).clamp_max_(60.0)
        coded = d2.mul_(16384.0).floor_().mul_(16.0).add_(float(code))
        torch.maximum(f1, coded, out=tmp)
        torch.minimum(f2, tmp, out=f2)
        torch.minimum(f1, coded, out=f1)
    code1 = f1 - torch.floor(f1 * (1 / 16)) * 16
    lut = torch.tensor(offsets, dtype=torch.long)
    best = flat + lut.index_select(0, code1.view(-1).long())
    nearest = pad_id.index_select(0, best).view(base.shape)
    f1 = torch.floor(f1 * (1 / 16)) * (1 / 16384.0)
    f2 = torch.floor(f2 * (1 / 16)) * (1 / 16384.0)
    return f1.sqrt(), f2.sqrt(), nearest, tx * ty


def _grid(height: int, width: int, sx: float, sy: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Pixel-centre coordinates scaled by ``(sx, sy)``: ``(x [H,W], y [H,W])``."""
    x = (torch.arange(width, dtype=torch.float32) + 0.5) * sx
    y = (torch.arange(height, dtype=torch.float32) + 0.5) * sy
    yy, xx = torch.meshgrid(y, x, indexing="ij")
    return xx, yy


def _fade(t: torch.Tensor) -> torch.Tensor:
    return t * t * t * (t * (t * 6 - 15) + 10)


def perlin(
    rng: np.random.Generator,
    height: int,
    width: int,
    cells: tuple[int, int],
    *,
    tileable: bool = True,
) -> torch.Tensor:
    """Classic 2D gradient (Perlin) noise on a ``cells = (rows, cols)`` lattice, ``[H, W]``.

    Random unit gradients on the lattice nodes, quintic fade 6t⁵−15t⁴+10t³, the lattice spanning
    the image exactly (unlike the original code, which multiplied the coordinates by 3 and
    extrapolated one cell; docs/design.md §6.3). Values lie in about [−1, 1] (scaled by √2).

    Example:
        >>> n = perlin(np.random.default_rng(0), 20, 30, (2, 3))
        >>> tuple(n.shape), bool(n.abs().max() <= 1.5)
        ((20, 30), True)
    """
    cy, cx = int(cells[0]), int(cells[1])
    if cy < 1 or cx < 1:
        raise ValueError(f"perlin needs at least one cell per axis, got {cells}")
    ny, nx = (cy, cx) if tileable else (cy + 1, cx + 1)
    theta = torch.from_numpy(rng.uniform(0, 2 * math.pi, (ny, nx)).astype(np.float32))
    gx, gy = torch.cos(theta), torch.sin(theta)
    y = (torch.arange(height, dtype=torch.float32) + 0.5) / height * cy
    x = (torch.arange(width, dtype=torch.float32) + 0.5) / width * cx
    yy, xx = torch.meshgrid(y, x, indexing="ij")
    iy0 = torch.floor(yy).long()
    ix0 = torch.floor(xx).long()
    ty = yy - iy0
    tx = xx - ix0

    def corner(oy: int, ox: int) -> torch.Tensor:
        jy = torch.remainder(iy0 + oy, ny)
        jx = torch.remainder(ix0 + ox, nx)
        return gx[jy, jx] * (tx - ox) + gy[jy, jx] * (ty - oy)

    uy, ux = _fade(ty), _fade(tx)
    top = corner(0, 0) * (1 - ux) + corner(0, 1) * ux
    bottom = corner(1, 0) * (1 - ux) + corner(1, 1) * ux
    return (top * (1 - uy) + bottom * uy) * math.sqrt(2)
