"""Patch-based image analogy: the non-neural transfer method (``--method patch``).

After Hertzmann et al., "Image Analogies" (SIGGRAPH 2001) and Melendez et al., "Relightable
Buildings from Images" (2012): the exemplars are pairs (appearance, maps). Their appearance is
rendered under a few lights; every photo neighbourhood is matched to the exemplar neighbourhood
that looks most alike, and the maps of the matched neighbourhoods are pasted and averaged.

1. **Lights.** The photo's light is unknown. ``lights="fit"`` fits one point light (position
   and exposure) to the photo's low-frequency shading (:func:`fit_light`: flat materials with
   each exemplar's mean maps), and renders every exemplar as if it lay at a grid of places on
   the photo's plane (the local light and view directions of that place);
   ``lights="guess"`` renders every exemplar as a whole plane under a frontal light and a ring
   of input-scene point lights.
2. **Features.** ``patch_size²`` neighbourhoods of the log image, Gaussian-weighted, with their
   mean luminance removed (what is left — texture and chroma — does not change with exposure
   or with smooth shading), reduced by PCA; plus the removed level relative to the exposure,
   and in ``fit`` mode the place on the plane, both down-weighted.
3. **Matching.** Approximate nearest neighbours in a FAISS inverted-file index (or a SciPy
   k-d tree, see ``kdtree_eps``), then PatchMatch-style propagation: a pixel also tries its
   neighbours' matches, shifted by the same offset, and prefers them by a coherence factor —
   neighbouring pixels copy from neighbouring exemplar pixels, so texture comes across whole.
4. **Voting.** Every output pixel averages the maps that all the matched neighbourhoods that
   cover it propose (Gaussian weights), then normals are renormalised.

Everything is seeded: the same inputs and :class:`PatchConfig` give the same maps.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np
import torch
import torch.nn.functional as F

from swatch.maps import Svbrdf, luminance, normalize
from swatch.render.geometry import PlaneWindow, plane_grid
from swatch.render.lights import PointLight
from swatch.render.scenes import (
    INPUT_LIGHT_DISTANCE,
    INPUT_LIGHT_INTENSITY,
    SKY_DOME_FACTOR,
    render_point_light,
)

# Offset of the log image: keeps 8-bit shadows (≈ 1/255 after sRGB decoding) from dominating.
LOG_OFFSET = 1.0 / 128
LIGHT_MODES = ("fit", "guess")
# Most exemplar neighbourhoods rendered in all (their features take ≈ 80 bytes each).
MAX_LIBRARY_ENTRIES = 4_000_000
INDEXES = ("auto", "faiss", "kdtree")


@dataclass
class PatchConfig:
    """Settings of :func:`patch_transfer` (defaults chosen on materials outside the quality bar)."""

    patch_size: int = 7
    """Side of the compared neighbourhoods in pixels (odd, ≥ 3)."""
    pca_dims: int = 16
    """Texture dimensions kept by PCA (≤ 3·patch_size²)."""
    level_weight: float = 1.0
    """Weight of the neighbourhood's mean log luminance relative to the exposure (0: ignore)."""
    lights: str = "fit"
    """``fit`` (one point light fitted to the photo) or ``guess`` (a fixed set of lights)."""
    windows: int = 3
    """``fit``: the exemplars are rendered at ``windows × windows`` places on the photo's plane."""
    position_weight: float = 0.5
    """``fit``: weight of the place on the plane (plane units, the photo spans [−1, 1])."""
    guess_lights: int = 4
    """``guess``: input-scene point lights on a ring, besides the frontal one."""
    guess_polar_deg: float = 30.0
    """``guess``: polar angle of the ring of lights, in degrees."""
    coherence: float = 0.5
    """Propagated (coherent) matches win unless their distance is (1 + this) × worse."""
    query_stride: int = 2
    """The index is searched for every ``query_stride``-th pixel in each direction; propagation
    fills the others (1: search every pixel)."""
    propagation_steps: int = 4
    """PatchMatch propagation passes (jump lengths 2^(n−1) … 1 pixels)."""
    vote_size: int = 7
    """Side of the voting window (odd, ≤ patch_size): overlapping matches averaged per pixel."""
    library_size: int = 150_000
    """Most exemplar neighbourhoods in the nearest-neighbour index (seeded subsample)."""
    index: str = "auto"
    """``faiss`` (inverted file), ``kdtree`` (SciPy) or ``auto`` (faiss when installed)."""
    probes: int = 4
    """``faiss``: inverted lists visited per query (more: slower and closer to exact)."""
    kdtree_eps: float = 2.0
    """``kdtree``: a match may be (1 + this) × farther than the nearest (0: exact, very slow)."""
    seed: int = 0
    """Seed of the library subsample, PCA sample and index training."""

    def check(self) -> None:
        """Raise :class:`ValueError` naming the first bad field."""
        self._check_features()
        self._check_lights()
        self._check_search()

    def _check_features(self) -> None:
        """The patches, their PCA and the weights of the distance."""
        if self.patch_size < 3 or self.patch_size % 2 == 0:
            raise ValueError(f"patch_size must be odd and ≥ 3, got {self.patch_size}")
        if not 1 <= self.pca_dims <= 3 * self.patch_size**2:
            raise ValueError(
                f"pca_dims must be in [1, 3·patch_size²] = [1, {3 * self.patch_size**2}], "
                f"got {self.pca_dims}"
            )
        for name in ("level_weight", "position_weight", "coherence"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be a finite number ≥ 0, got {v}")

    def _check_lights(self) -> None:
        """How the photo's light is found."""
        if self.lights not in LIGHT_MODES:
            raise ValueError(f"lights must be one of {LIGHT_MODES}, got {self.lights!r}")
        if self.windows < 1:
            raise ValueError(f"windows must be ≥ 1, got {self.windows}")
        if self.guess_lights < 0:
            raise ValueError(f"guess_lights must be ≥ 0, got {self.guess_lights}")
        if not 0 <= self.guess_polar_deg < 90:
            raise ValueError(f"guess_polar_deg must be in [0, 90), got {self.guess_polar_deg}")

    def _check_search(self) -> None:
        """The nearest-neighbour search and the vote."""
        if self.query_stride < 1:
            raise ValueError(f"query_stride must be ≥ 1, got {self.query_stride}")
        if self.propagation_steps < 0:
            raise ValueError(f"propagation_steps must be ≥ 0, got {self.propagation_steps}")
        if self.vote_size < 1 or self.vote_size % 2 == 0 or self.vote_size > self.patch_size:
            raise ValueError(
                f"vote_size must be odd and in [1, patch_size={self.patch_size}], "
                f"got {self.vote_size}"
            )
        if self.library_size < 1:
            raise ValueError(f"library_size must be ≥ 1, got {self.library_size}")
        if self.index not in INDEXES:
            raise ValueError(f"index must be one of {INDEXES}, got {self.index!r}")
        if self.probes < 1:
            raise ValueError(f"probes must be ≥ 1, got {self.probes}")
        if not (math.isfinite(self.kdtree_eps) and self.kdtree_eps >= 0):
            raise ValueError(f"kdtree_eps must be a finite number ≥ 0, got {self.kdtree_eps}")

    def to_dict(self) -> dict:
        return asdict(self)


# ---------------------------------------------------------------------------- lights
def _light(position: torch.Tensor, intensity: float) -> PointLight:
    return PointLight(
        position.view(1, -1, 3).float(), torch.full((1, position.numel() // 3, 1), intensity)
    )


def _polar_positions(
    polar_deg: torch.Tensor, azimuth_deg: torch.Tensor, distance: float
) -> torch.Tensor:
    t, p = torch.deg2rad(polar_deg), torch.deg2rad(azimuth_deg)
    return distance * torch.stack([t.sin() * p.cos(), t.sin() * p.sin(), t.cos()], -1)


def guessed_lights(count: int, polar_deg: float) -> torch.Tensor:
    """Positions ``[1 + count, 3]``: the input scene's light straight above the plane and
    ``count`` more at ``polar_deg`` on a ring (all at the input scene's distance)."""
    polar = torch.tensor([0.0] + [polar_deg] * count)
    azimuth = torch.tensor([0.0] + [360.0 * i / max(count, 1) for i in range(count)])
    return _polar_positions(polar, azimuth, INPUT_LIGHT_DISTANCE)


def _log_luminance(linear: torch.Tensor) -> torch.Tensor:
    return torch.log(luminance(linear.clamp(0, 1)) + LOG_OFFSET)


@torch.no_grad()
def fit_light(
    photo: torch.Tensor, exemplars: list[Svbrdf], size: int = 32, exposure_prior: float = 1.0
) -> tuple[list[float], float]:
    """The input-scene point light that best explains the photo's low-frequency shading.

    Every exemplar's mean maps make a flat material, rendered over the photo's plane at
    ``size`` pixels under candidate positions (polar angle 0–70°, three distances). Each
    coarse photo pixel is explained by the flat material that fits it best (a photo may show
    several materials), up to one exposure shared by the photo, pulled towards 1 by
    ``exposure_prior`` (the pipeline has already matched the exposure to the exemplars'). The
    best position is refined on a finer grid around it.

    Returns:
        ``(position [x, y, z], log exposure)``: the photo ≈ render × exp(log exposure).
    """
    h, w = photo.shape[-2:]
    f = size / max(h, w)
    hs, ws = max(2, round(h * f)), max(2, round(w * f))
    target = _log_luminance(F.interpolate(photo, size=(hs, ws), mode="area"))[0, 0]
    valid = (target > math.log(0.002 + LOG_OFFSET)) & (target < math.log(0.98 + LOG_OFFSET))
    if int(valid.sum()) < 4:
        valid = torch.ones_like(valid)
    target = target[valid]
    flats = []
    for e in exemplars:
        flat = Svbrdf.constant(1, hs, ws)
        flat.diffuse[:] = e.diffuse.mean((2, 3), keepdim=True)
        flat.roughness[:] = e.roughness.mean((2, 3), keepdim=True)
        flat.specular[:] = e.specular.mean((2, 3), keepdim=True)
        flats.append(flat)

    def score(positions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        light = _light(positions, INPUT_LIGHT_INTENSITY)
        # [E, K, n]: log luminance of each flat material under each light at the valid pixels
        r = torch.stack(
            [
                torch.log(
                    luminance(render_point_light(m, light, diffuse_boost=SKY_DOME_FACTOR)[0])
                    + LOG_OFFSET
                )[:, 0][:, valid]
                for m in flats
            ]
        )
        d = target - r
        offset = torch.zeros(d.shape[1])
        for _ in range(3):  # alternate: best material per pixel, then the shared exposure
            best = (d - offset[None, :, None]).abs().argmin(0, keepdim=True)
            chosen = d.gather(0, best)[0]  # [K, n]
            offset = chosen.mean(1) / (1 + exposure_prior)
        err = ((d - offset[None, :, None]) ** 2).min(0).values.mean(1)
        return err + exposure_prior * offset**2, offset

    best = None
    for distance in (0.6 * INPUT_LIGHT_DISTANCE, INPUT_LIGHT_DISTANCE, 2.0 * INPUT_LIGHT_DISTANCE):
        pol, azi = torch.meshgrid(
            torch.arange(0.0, 71.0, 5.0), torch.arange(0.0, 360.0, 15.0), indexing="ij"
        )
        pos = _polar_positions(pol.flatten(), azi.flatten(), distance)
        err, off = score(pos)
        i = int(err.argmin())
        if best is None or err[i] < best[0]:
            best = (float(err[i]), pos[i], float(off[i]))
    # Refine: a local grid of ±0.3 plane units and ±20 % height around the winner.
    _, p0, _ = best
    dx = torch.linspace(-0.3, 0.3, 13)
    dz = torch.linspace(0.8, 1.2, 5)
    gx, gy, gz = torch.meshgrid(dx, dx, dz, indexing="ij")
    pos = torch.stack([p0[0] + gx.flatten(), p0[1] + gy.flatten(), p0[2] * gz.flatten()], -1)
    err, off = score(pos)
    i = int(err.argmin())
    if err[i] < best[0]:
        best = (float(err[i]), pos[i], float(off[i]))
    return [float(v) for v in best[1]], best[2]


# ---------------------------------------------------------------------------- features
def _log_image(linear: torch.Tensor) -> torch.Tensor:
    return torch.log(linear.clamp(0, 1) + LOG_OFFSET)


def _gaussian(size: int) -> torch.Tensor:
    """Normalised ``size × size`` Gaussian weights (σ = size / 4)."""
    r = torch.arange(size, dtype=torch.float32) - (size - 1) / 2
    g = torch.exp(-(r**2) / (2 * (size / 4) ** 2))
    g2 = g[:, None] * g[None, :]
    return g2 / g2.sum()


@dataclass
class _Features:
    """What turns a log image into matching features: PCA basis as convolution filters."""

    filters: torch.Tensor  # [D, 3, k, k]: PCA directions × sqrt(Gaussian weights)
    filter_sums: torch.Tensor  # [D]: what a constant offset adds to each projection
    centre: torch.Tensor  # [D]: projection of the mean patch (subtracted)
    weights: torch.Tensor  # [k, k] Gaussian weights of the local mean


def _fit_pca(logs: list[torch.Tensor], cfg: PatchConfig, generator: torch.Generator) -> _Features:
    """PCA of the mean-removed, Gaussian-weighted neighbourhoods of the library's log images."""
    k = cfg.patch_size
    g = _gaussian(k)
    sqrt_g = g.sqrt().view(1, 1, k * k).expand(1, 3, k * k).reshape(-1)  # [3k²] (c major)
    samples = []
    per = max(1, 20_000 // len(logs))
    for x in logs:
        cols = F.unfold(x, k)[0]  # [3k², N]
        idx = torch.randint(0, cols.shape[1], (per,), generator=generator)
        p = cols[:, idx].T.reshape(per, 3, k * k)
        m = (p.mean(1) * g.view(1, -1)).sum(1, keepdim=True)  # Gaussian-weighted mean luminance
        samples.append(((p - m[:, :, None]).reshape(per, -1)) * sqrt_g)
    v = torch.cat(samples).double()
    mu = v.mean(0)
    cov = (v - mu).T @ (v - mu) / max(1, v.shape[0] - 1)
    evals, evecs = torch.linalg.eigh(cov)
    basis = evecs[:, torch.argsort(evals, descending=True)[: cfg.pca_dims]].T.float()  # [D, 3k²]
    # Make the sign of each direction deterministic across LAPACK builds.
    sign = torch.sign(basis[torch.arange(basis.shape[0]), basis.abs().argmax(1)])
    basis = basis * sign[:, None]
    filters = (basis * sqrt_g).view(-1, 3, k, k)
    return _Features(filters, filters.sum((1, 2, 3)), basis @ mu.float(), g)


def _features(
    log: torch.Tensor, feat: _Features, level_ref: float, cfg: PatchConfig, pad: bool
) -> torch.Tensor:
    """``[D + 1, H', W']`` features of a ``[1, 3, H, W]`` log image (reflect-padded if ``pad``)."""
    r = cfg.patch_size // 2
    if pad:
        log = F.pad(log, (r, r, r, r), mode="reflect")
    proj = F.conv2d(log, feat.filters)[0]  # [D, H', W']
    m = F.conv2d(log.mean(1, keepdim=True), feat.weights.view(1, 1, *feat.weights.shape))[0, 0]
    proj = proj - m[None] * feat.filter_sums[:, None, None] - feat.centre[:, None, None]
    level = (m - level_ref) * cfg.level_weight
    return torch.cat([proj, level[None]], 0)


# ---------------------------------------------------------------------------- library
@dataclass
class _Library:
    """Exemplar neighbourhoods under every rendered view, flattened block by block.

    A block is one (exemplar, view) render; entry ``base[b] + y·W[b] + x`` is the neighbourhood
    centred at ``(y + r, x + r)`` of block ``b``'s render (``r`` = patch radius), so every
    entry's whole patch lies inside its exemplar.
    """

    features: torch.Tensor  # [N, D'] float32
    base: torch.Tensor  # [B] first entry of each block
    heights: torch.Tensor  # [B] valid centre rows per block
    widths: torch.Tensor  # [B] valid centre columns per block
    exemplar_of: torch.Tensor  # [B] exemplar index of each block
    maps: list[torch.Tensor]  # per exemplar [10, H, W]: normal, diffuse, roughness, specular


def _views(
    photo_hw: tuple[int, int],
    exemplar: Svbrdf,
    cfg: PatchConfig,
    fitted: list[float] | None,
    n_exemplars: int = 1,
) -> list[tuple[PointLight, PlaneWindow | None]]:
    """The (light, window) renders of one exemplar.

    With a fitted light, a ``windows × windows`` grid of places on the photo's plane — fewer
    for large exemplars, so that the library stays within :data:`MAX_LIBRARY_ENTRIES`.
    """
    if fitted is None:
        pos = guessed_lights(cfg.guess_lights, cfg.guess_polar_deg)
        return [(_light(p, INPUT_LIGHT_INTENSITY), None) for p in pos]
    h, w = photo_hw
    longest = max(h, w, 2)
    pitch = 2 / (longest - 1)
    light = _light(torch.tensor(fitted), INPUT_LIGHT_INTENSITY)
    n = cfg.windows
    budget = MAX_LIBRARY_ENTRIES // max(1, n_exemplars)
    while n > 1 and n * n * exemplar.height * exemplar.width > budget:
        n -= 1

    def centres(n_photo: int, n_ex: int) -> list[float]:
        slack = max(n_photo - n_ex, 0) * pitch / 2
        if n == 1 or slack == 0:
            return [0.0]
        return torch.linspace(-slack, slack, n).tolist()

    return [
        (light, PlaneWindow(cx, cy, longest))
        for cy in centres(h, exemplar.height)
        for cx in centres(w, exemplar.width)
    ]


def _plane_xy(
    h: int, w: int, window: PlaneWindow | None, photo_hw: tuple[int, int]
) -> torch.Tensor:
    """``[2, h, w]`` plane coordinates of pixel centres (photo pixels when ``window`` is None)."""
    if window is None:
        return plane_grid(photo_hw[0], photo_hw[1])[0, :2]
    return plane_grid(h, w, window=window)[0, :2]


@torch.no_grad()
def _build_library(
    photo_hw: tuple[int, int],
    exemplars: list[Svbrdf],
    cfg: PatchConfig,
    fitted: tuple[list[float], float] | None,
    generator: torch.Generator,
) -> tuple[_Library, _Features, float]:
    r = cfg.patch_size // 2
    renders, blocks = [], []
    for i, e in enumerate(exemplars):
        if min(e.height, e.width) < cfg.patch_size:
            raise ValueError(
                f"exemplars[{i}] is {e.width}x{e.height} px, smaller than "
                f"patch_size={cfg.patch_size}"
            )
        views = _views(photo_hw, e, cfg, None if fitted is None else fitted[0], len(exemplars))
        for light, window in views:
            img = render_point_light(e, light, diffuse_boost=SKY_DOME_FACTOR, window=window)[:, 0]
            if fitted is not None:
                img = img * math.exp(fitted[1])
            renders.append(_log_image(img))
            blocks.append((i, window))
    feat = _fit_pca(renders, cfg, generator)
    # The level reference: the fitted exposure puts renders and photo on one scale already;
    # with guessed lights, the median log luminance of all renders stands for the exposure.
    if fitted is not None:
        level_ref = 0.0
    else:
        level_ref = float(torch.cat([x.mean(1).flatten() for x in renders]).median())
    feats, base, hs, ws, ex_of = [], [], [], [], []
    n = 0
    for x, (i, window) in zip(renders, blocks, strict=True):
        f = _features(x, feat, level_ref, cfg, pad=False)  # [D+1, H-2r, W-2r]
        if fitted is not None:
            xy = _plane_xy(x.shape[2], x.shape[3], window, photo_hw)[
                :, r : x.shape[2] - r, r : x.shape[3] - r
            ]
            f = torch.cat([f, xy * cfg.position_weight], 0)
        feats.append(f.flatten(1).T)
        base.append(n)
        hs.append(f.shape[1])
        ws.append(f.shape[2])
        ex_of.append(i)
        n += f.shape[1] * f.shape[2]
    maps = [torch.cat([e.normal, e.diffuse, e.roughness, e.specular], 1)[0] for e in exemplars]
    lib = _Library(
        torch.cat(feats).contiguous(),
        torch.tensor(base),
        torch.tensor(hs),
        torch.tensor(ws),
        torch.tensor(ex_of),
        maps,
    )
    return lib, feat, level_ref


# ---------------------------------------------------------------------------- search
def _faiss_available() -> bool:
    try:
        import faiss  # noqa: F401
    except ImportError:
        return False
    return True


class _Index:
    """Nearest-neighbour search over a subsample of the library's entries."""

    def __init__(self, lib: _Library, cfg: PatchConfig, generator: torch.Generator):
        n = lib.features.shape[0]
        if n > cfg.library_size:
            self.ids = torch.randperm(n, generator=generator)[: cfg.library_size].sort().values
        else:
            self.ids = torch.arange(n)
        data = lib.features[self.ids].numpy()
        kind = cfg.index
        if kind == "auto":
            kind = "faiss" if _faiss_available() else "kdtree"
        self.kind = kind
        if kind == "kdtree":
            from scipy.spatial import cKDTree

            self.tree = cKDTree(data)
            self.eps = cfg.kdtree_eps
        else:
            import faiss

            d = data.shape[1]
            # √N lists: with a few probes a query scans ≈ as many entries as there are lists.
            nlist = int(max(1, min(math.sqrt(len(data)), len(data) // 39)))
            quantizer = faiss.IndexFlatL2(d)
            index = faiss.IndexIVFFlat(quantizer, d, nlist)
            index.cp.seed = int(torch.randint(0, 2**31 - 1, (), generator=generator))
            # k-means on 32 points per list: training costs a second, not a minute.
            index.cp.max_points_per_centroid = 32
            index.cp.niter = 10
            index.train(np.ascontiguousarray(data))
            index.add(np.ascontiguousarray(data))
            index.nprobe = min(cfg.probes, nlist)
            self.index = index

    def query(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(squared distances [N], library entries [N])`` of the nearest indexed entries."""
        x = np.ascontiguousarray(q.numpy())
        if self.kind == "kdtree":
            d, i = self.tree.query(x, k=1, eps=self.eps, workers=-1)
            d = torch.from_numpy(np.asarray(d, dtype=np.float32)) ** 2
            i = torch.from_numpy(np.asarray(i, dtype=np.int64))
        else:
            d, i = self.index.search(x, 1)
            d, i = torch.from_numpy(d[:, 0]), torch.from_numpy(i[:, 0])
            missing = i < 0  # an empty probe: fall back to any entry, at an infinite distance
            if missing.any():
                d[missing], i[missing] = float("inf"), 0
        return d, self.ids[i]


@dataclass
class _Field:
    """Nearest-neighbour field: per photo pixel the matched (block, row, column) of the library,
    its squared feature distance and its score (the distance, divided by ``1 + coherence`` for
    a match taken over from a neighbour)."""

    b: torch.Tensor  # [h, w] int64
    y: torch.Tensor
    x: torch.Tensor
    dist: torch.Tensor  # [h, w] float32
    score: torch.Tensor


def _entry(lib: _Library, b: torch.Tensor, y: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    return lib.base[b] + y * lib.widths[b] + x


def _split(lib: _Library, entry: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Entries → (block, row, column)."""
    b = torch.searchsorted(lib.base, entry, right=True) - 1
    local = entry - lib.base[b]
    w = lib.widths[b]
    return b, local // w, local % w


def _distance(q: torch.Tensor, lib: _Library, entry: torch.Tensor) -> torch.Tensor:
    return ((lib.features.index_select(0, entry.flatten()) - q) ** 2).sum(1).view(entry.shape)


def _padded(t: torch.Tensor, pad: int) -> torch.Tensor:
    """``[h, w]`` → ``[h + 2·pad, w + 2·pad]`` with zeros around, so that shifted views are
    slices (no copies)."""
    return F.pad(t[None], (pad, pad, pad, pad))[0] if pad else t


def _view(padded: torch.Tensor, pad: int, dy: int, dx: int, h: int, w: int) -> torch.Tensor:
    """``out[i, j] = t[i + dy, j + dx]`` of the tensor ``padded`` came from (zero outside)."""
    return padded[pad + dy : pad + dy + h, pad + dx : pad + dx + w]


def _candidate(
    lib: _Library, padded: tuple[torch.Tensor, ...], pad: int, dy: int, dx: int, h: int, w: int
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Each pixel's candidate from the neighbour at ``(+dy, +dx)``: that neighbour's match moved
    back by the same offset; ``(b, y, x, ok)`` where ``ok`` is False where there is no such
    neighbour (photo border) or the move left the block."""
    pb, py, px, pin = padded
    b = _view(pb, pad, dy, dx, h, w)
    y = _view(py, pad, dy, dx, h, w) - dy
    x = _view(px, pad, dy, dx, h, w) - dx
    ok = _view(pin, pad, dy, dx, h, w) & (y >= 0) & (x >= 0)
    ok &= (y < lib.heights[b]) & (x < lib.widths[b])
    return b, y.clamp(min=0), x.clamp(min=0), ok


def _propagate(
    q: torch.Tensor,
    lib: _Library,
    nnf: _Field,
    cfg: PatchConfig,
    on_pass: Callable[[], None] | None = None,
) -> None:
    """PatchMatch propagation in place: each pixel tries its neighbours' matches shifted back by
    the neighbour's offset (jump flooding: 2^(n−1), …, 2, 1 pixels), and keeps the best score."""
    bonus = 1.0 / (1.0 + cfg.coherence)
    h, w = nnf.b.shape
    for step in range(cfg.propagation_steps):
        jump = 2 ** (cfg.propagation_steps - 1 - step)
        inside = torch.ones(h, w, dtype=torch.bool)
        for dy, dx in ((0, jump), (0, -jump), (jump, 0), (-jump, 0)):
            padded = tuple(_padded(t, jump) for t in (nnf.b, nnf.y, nnf.x, inside))
            b, y, x, ok = _candidate(lib, padded, jump, dy, dx, h, w)
            y = torch.where(ok, y, 0)
            x = torch.where(ok, x, 0)
            d = _distance(q, lib, _entry(lib, b, y, x))
            better = ok & (d * bonus < nnf.score)
            nnf.b = torch.where(better, b, nnf.b)
            nnf.y = torch.where(better, y, nnf.y)
            nnf.x = torch.where(better, x, nnf.x)
            nnf.dist = torch.where(better, d, nnf.dist)
            nnf.score = torch.where(better, d * bonus, nnf.score)
        if on_pass is not None:
            on_pass()


def _initial_field(
    q: torch.Tensor,
    lib: _Library,
    index: _Index,
    h: int,
    w: int,
    stride: int,
    chunk: int,
    on_chunk: Callable[[], None] | None = None,
) -> _Field:
    """Search the index for every ``stride``-th pixel in each direction; every other pixel starts
    from its grid pixel's match moved by the same offset (a coherent guess propagation refines)."""
    qv = q.view(h, w, -1)
    gh, gw = -(-h // stride), -(-w // stride)
    grid_q = qv[::stride, ::stride].reshape(gh * gw, -1).contiguous()
    dist = torch.empty(gh * gw)
    entry = torch.empty(gh * gw, dtype=torch.int64)
    for c in range(0, gh * gw, chunk):
        sl = slice(c, min(c + chunk, gh * gw))
        dist[sl], entry[sl] = index.query(grid_q[sl])
        if on_chunk is not None:
            on_chunk()
    gb, gy, gx = (t.view(gh, gw) for t in _split(lib, entry))
    iy, ix = torch.arange(h) // stride, torch.arange(w) // stride
    oy = (torch.arange(h) % stride)[:, None].expand(h, w)
    ox = (torch.arange(w) % stride)[None, :].expand(h, w)

    def up(t: torch.Tensor) -> torch.Tensor:
        return t.index_select(0, iy).index_select(1, ix)

    b = up(gb)
    y = torch.minimum(up(gy) + oy, lib.heights[b] - 1)
    x = torch.minimum(up(gx) + ox, lib.widths[b] - 1)
    d = _distance(q, lib, _entry(lib, b, y, x))
    on_grid = (oy == 0) & (ox == 0)
    score = torch.where(on_grid, d, d / (1.0 + 1e-6))
    return _Field(b, y, x, d, score)


# ---------------------------------------------------------------------------- voting
def _vote(lib: _Library, nnf: _Field, cfg: PatchConfig) -> torch.Tensor:
    """``[10, h, w]``: per pixel, the Gaussian-weighted mean of the maps that the matches of the
    ``vote_size²`` neighbourhoods covering it propose."""
    h, w = nnf.b.shape
    r = cfg.patch_size // 2
    v = cfg.vote_size // 2
    # Every exemplar's maps in one [P, 10] table; a pixel's match points at its centre's row.
    sizes = [m.shape[1] * m.shape[2] for m in lib.maps]
    mbase = torch.tensor([0, *sizes[:-1]]).cumsum(0)
    table = torch.cat([m.flatten(1).T for m in lib.maps]).contiguous()
    ex = lib.exemplar_of[nnf.b]
    row = torch.tensor([m.shape[2] for m in lib.maps])[ex]
    centre = mbase[ex] + (nnf.y + r) * row + (nnf.x + r)
    pc, prow = _padded(centre, v), _padded(row, v)
    pin = _padded(torch.ones(h, w), v)
    g = _gaussian(cfg.vote_size) if cfg.vote_size > 1 else torch.ones(1, 1)
    out = torch.zeros(h * w, table.shape[1])
    total = torch.zeros(h, w)
    for oy in range(-v, v + 1):
        for ox in range(-v, v + 1):
            # Pixel p is covered by the neighbourhood centred at p − o, whose match proposes the
            # maps at its own centre + o (inside the exemplar: |o| ≤ patch radius).
            idx = _view(pc, v, -oy, -ox, h, w) + oy * _view(prow, v, -oy, -ox, h, w) + ox
            wgt = float(g[oy + v, ox + v]) * _view(pin, v, -oy, -ox, h, w)
            vals = table.index_select(0, idx.reshape(-1).clamp(0, table.shape[0] - 1))
            out.addcmul_(vals, wgt.reshape(-1, 1))
            total += wgt
    out = out / total.reshape(-1, 1).clamp_min(1e-12)
    return out.T.reshape(-1, h, w)


# ---------------------------------------------------------------------------- API
def _check_inputs(photo, exemplars: list[Svbrdf]) -> None:
    if not isinstance(photo, torch.Tensor) or photo.ndim != 4 or photo.shape[:2] != (1, 3):
        shape = list(photo.shape) if isinstance(photo, torch.Tensor) else type(photo).__name__
        raise ValueError(f"photo must be a [1, 3, H, W] tensor, got {shape}")
    if not exemplars:
        raise ValueError("exemplars must hold at least one material")
    for i, e in enumerate(exemplars):
        if e.batch != 1:
            raise ValueError(f"exemplars[{i}] has batch {e.batch}; pass batch-1 materials")


def _query_features(
    photo: torch.Tensor,
    feat: _Features,
    level_ref: float,
    fitted: tuple[list[float], float] | None,
    cfg: PatchConfig,
) -> torch.Tensor:
    """``[H·W, D']`` features of every photo pixel, as the library's (same basis and scale)."""
    h, w = photo.shape[-2:]
    log = _log_image(photo)
    if fitted is not None:
        log = log - fitted[1]
    q = _features(log, feat, level_ref, cfg, pad=True)
    if fitted is not None:
        q = torch.cat([q, _plane_xy(h, w, None, (h, w)) * cfg.position_weight], 0)
    return q.flatten(1).T.contiguous()


@torch.no_grad()
def match_features(
    photo: torch.Tensor, exemplars: list[Svbrdf], config: PatchConfig | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """The vectors :func:`patch_transfer` matches: ``(library [N, D'], photo [H·W, D'])``.

    For measuring nearest-neighbour libraries on real data (``benchmarks/bench_patch.py``).
    """
    cfg = config or PatchConfig()
    cfg.check()
    _check_inputs(photo, exemplars)
    photo = photo.float().cpu()
    exemplars = [e.to("cpu", torch.float32) for e in exemplars]
    g = torch.Generator().manual_seed(cfg.seed)
    fitted = fit_light(photo, exemplars) if cfg.lights == "fit" else None
    lib, feat, level_ref = _build_library(tuple(photo.shape[-2:]), exemplars, cfg, fitted, g)
    return lib.features, _query_features(photo, feat, level_ref, fitted, cfg)


@torch.no_grad()
def patch_transfer(
    photo: torch.Tensor,
    exemplars: list[Svbrdf],
    config: PatchConfig | None = None,
    on_progress: Callable[[int, int], None] | None = None,
    info: dict | None = None,
) -> Svbrdf:
    """Transfer the exemplars' maps onto the photo by patch-based image analogy.

    Args:
        photo: linear ``[1, 3, H, W]`` photo in [0, 1].
        exemplars: batch-1 materials, each at least ``patch_size`` pixels on a side, at the
            photo's pixel scale.
        config: :class:`PatchConfig` (defaults when ``None``).
        on_progress: called with ``(done, total)`` work units as matching proceeds.
        info: if given, filled with what was found (fitted light, index kind, library size,
            seconds per stage) and ``source_exemplar``, the ``[1, 1, H, W]`` index of the
            exemplar each pixel's match came from (a tensor, not JSON).

    Returns:
        The photo-sized :class:`~swatch.maps.Svbrdf`.

    Raises:
        ValueError: on a bad ``photo`` shape, no or too small ``exemplars``, or a bad
            ``config`` field (named).

    Example:
        >>> from swatch.synth.procedural import generate
        >>> from swatch.render.scenes import render_input
        >>> m = generate(0, size=48)
        >>> out = patch_transfer(render_input(m, None, augment=False), [m])
        >>> (out.height, out.width)
        (48, 48)
    """
    cfg = config or PatchConfig()
    cfg.check()
    _check_inputs(photo, exemplars)
    photo = photo.float().cpu()
    exemplars = [e.to("cpu", torch.float32) for e in exemplars]
    h, w = photo.shape[-2:]
    g = torch.Generator().manual_seed(cfg.seed)
    chunk = 1 << 16
    queries = math.ceil(h / cfg.query_stride) * math.ceil(w / cfg.query_stride)
    n_chunks = math.ceil(queries / chunk)
    total = 2 + n_chunks + cfg.propagation_steps + 1
    done = 0
    timings: dict[str, float] = {}
    clock = [time.perf_counter()]

    def lap(name: str) -> None:
        now = time.perf_counter()
        timings[name] = timings.get(name, 0.0) + now - clock[0]
        clock[0] = now

    def tick() -> None:
        nonlocal done
        done += 1
        if on_progress is not None:
            on_progress(done, total)

    fitted = fit_light(photo, exemplars) if cfg.lights == "fit" else None
    lap("fit_light_s")
    lib, feat, level_ref = _build_library((h, w), exemplars, cfg, fitted, g)
    lap("library_s")
    tick()
    index = _Index(lib, cfg, g)
    lap("index_s")
    tick()
    q = _query_features(photo, feat, level_ref, fitted, cfg)
    lap("features_s")
    nnf = _initial_field(q, lib, index, h, w, cfg.query_stride, chunk, on_chunk=tick)
    lap("search_s")
    _propagate(q, lib, nnf, cfg, on_pass=tick)
    lap("propagate_s")
    maps = _vote(lib, nnf, cfg)
    lap("vote_s")
    tick()
    if info is not None:
        info.update(
            {
                "index": index.kind,
                "library_entries": int(lib.features.shape[0]),
                "indexed_entries": int(index.ids.numel()),
                "mean_match_distance": float(nnf.dist[torch.isfinite(nnf.dist)].mean()),
                "stage_s": timings,
                "source_exemplar": lib.exemplar_of[nnf.b].view(1, 1, h, w),
            }
        )
        if fitted is not None:
            info["fitted_light"] = {"position": fitted[0], "log_exposure": fitted[1]}
    t = maps.unsqueeze(0)
    return Svbrdf(
        normalize(t[:, 0:3]), t[:, 3:6].clamp(0, 1), t[:, 6:7].clamp(0, 1), t[:, 7:10].clamp(0, 1)
    )
