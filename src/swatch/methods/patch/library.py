"""The exemplar side of the patch method: matching features (a PCA of log neighbourhoods), the
library of every exemplar neighbourhood under the photo's light, and its nearest-neighbour index.

A library *block* is one render of one exemplar at one scale and one place on the photo's plane;
its *map image* is that exemplar's maps at that scale. Entry ``base[b] + y·bw[b] + x`` is the
neighbourhood centred at ``(y + r, x + r)`` of block ``b`` (``r`` = patch radius), so every
entry's whole patch lies inside its exemplar.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from swatch.maps import Svbrdf
from swatch.methods.patch.config import PatchConfig
from swatch.methods.patch.light import (
    LOG_OFFSET,
    FittedLight,
    ambient_radiance,
    guessed_lights,
    point_light,
)
from swatch.render.geometry import PlaneWindow, plane_grid
from swatch.render.lights import PointLight
from swatch.render.scenes import INPUT_LIGHT_INTENSITY, SKY_DOME_FACTOR, render_point_light

# Most exemplar neighbourhoods rendered in all (their features take ≈ 80 bytes each).
MAX_LIBRARY_ENTRIES = 4_000_000


def log_image(linear: torch.Tensor) -> torch.Tensor:
    """``log(clamp(linear, 0, 1) + LOG_OFFSET)``: what neighbourhoods are compared in."""
    return torch.log(linear.clamp(0, 1) + LOG_OFFSET)


def gaussian(size: int) -> torch.Tensor:
    """Normalised ``size × size`` Gaussian weights (σ = size / 4)."""
    r = torch.arange(size, dtype=torch.float32) - (size - 1) / 2
    g = torch.exp(-(r**2) / (2 * (size / 4) ** 2))
    g2 = g[:, None] * g[None, :]
    return g2 / g2.sum()


@dataclass
class Features:
    """What turns a log image into matching features, as one convolution.

    Texture and chroma are the PCA projection of the neighbourhood with its Gaussian-weighted
    mean luminance (the level) removed; the level itself comes last, relative to a reference.
    Removing the level is linear in the image, so it is folded into the filters: one
    convolution with a bias computes everything.

    Attributes:
        filters: ``[D + 1, 3, k, k]``: the PCA directions × √(Gaussian weights), minus what a
            constant log offset adds through them times the level filter; then the level filter
            (Gaussian-weighted mean luminance) × its weight.
        bias: ``[D + 1]``: minus the projection of the mean patch, and minus the weighted level
            reference.
    """

    filters: torch.Tensor
    bias: torch.Tensor

    @property
    def dims(self) -> int:
        return self.filters.shape[0]

    def __call__(self, log: torch.Tensor) -> torch.Tensor:
        """``[H − k + 1, W − k + 1, D + 1]`` features of an (already padded) ``[1, 3, H, W]`` log
        image: texture and chroma with the local mean luminance removed, then the level."""
        # Channels-last in and out: the result is already pixel-major, and oneDNN's direct
        # convolution is fastest on this layout (docs/benchmarks.md).
        cl = torch.channels_last
        out = F.conv2d(
            log.contiguous(memory_format=cl),
            self.filters.contiguous(memory_format=cl),
            self.bias,
        )
        return out[0].permute(1, 2, 0)  # [H', W', D + 1], contiguous


def fit_features(
    logs: list[torch.Tensor], cfg: PatchConfig, level_ref: float, generator: torch.Generator
) -> Features:
    """PCA of the mean-removed, Gaussian-weighted neighbourhoods of the library's log images."""
    k = cfg.patch_size
    g = gaussian(k)
    sqrt_g = g.sqrt().view(1, 1, k * k).expand(1, 3, k * k).reshape(-1)  # [3k²] (c major)
    samples = []
    per = max(1, 20_000 // len(logs))
    d = torch.arange(k)
    for x in logs:
        # Random neighbourhoods gathered directly (an unfold of the whole render would hold
        # 3k² floats per pixel).
        hh, ww = x.shape[2] - k + 1, x.shape[3] - k + 1
        idx = torch.randint(0, hh * ww, (per,), generator=generator)
        ys = (idx // ww)[:, None, None] + d[None, :, None]
        xs = (idx % ww)[:, None, None] + d[None, None, :]
        p = x[0][:, ys, xs].permute(1, 0, 2, 3).reshape(per, 3, k * k)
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
    pca = (basis * sqrt_g).view(-1, 3, k, k)
    level = (g / 3).view(1, 1, k, k).expand(1, 3, k, k)
    # A constant log offset c adds c · Σ(direction) to each projection and c to the level:
    # subtracting Σ(direction) × the level filter makes the projections blind to it.
    pca = pca - pca.sum((1, 2, 3)).view(-1, 1, 1, 1) * level
    filters = torch.cat([pca, level * cfg.level_weight]).contiguous()
    bias = -torch.cat([basis @ mu.float(), torch.tensor([level_ref * cfg.level_weight])])
    return Features(filters, bias)


@dataclass
class Library:
    """Every exemplar neighbourhood's features, and the maps their matches copy.

    Attributes:
        features: ``[N, D']`` float32 (D' = features' dims, plus 2 for the place on the plane).
        base, bh, bw: ``[B]`` first entry, valid centre rows and columns of each block.
        bmap: ``[B]`` map image of each block.
        bex: ``[B]`` exemplar of each block.
        table: ``[P, 10]`` float32 maps of every map image, row by row (normal, diffuse,
            roughness, specular).
        moff, mw: ``[M]`` first table row and width of each map image.
        map_scale: ``[M]`` exemplar scale of each map image.
        features_of: the feature transform (photo pixels go through the same).
    """

    features: np.ndarray
    base: np.ndarray
    bh: np.ndarray
    bw: np.ndarray
    bmap: np.ndarray
    bex: np.ndarray
    table: np.ndarray
    moff: np.ndarray
    mw: np.ndarray
    map_scale: np.ndarray
    features_of: Features

    def split(self, entry: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Entries → ``(block, row, column)`` int32 arrays (block −1 for entry −1)."""
        b = np.searchsorted(self.base, entry, side="right") - 1
        local = entry - self.base[b]
        w = self.bw[b]
        b = np.where(entry < 0, -1, b)
        return b.astype(np.int32), (local // w).astype(np.int32), (local % w).astype(np.int32)

    def entries_of(self, exemplar: int) -> np.ndarray:
        """All entries of one exemplar's blocks."""
        blocks = np.flatnonzero(self.bex == exemplar)
        return np.concatenate(
            [np.arange(self.base[b], self.base[b] + self.bh[b] * self.bw[b]) for b in blocks]
        )


def _views(
    photo_hw: tuple[int, int],
    exemplar: Svbrdf,
    cfg: PatchConfig,
    fitted: list[float] | None,
    n_exemplars: int = 1,
    windows: int | None = None,
) -> list[tuple[PointLight, PlaneWindow | None]]:
    """The (light, window) renders of one exemplar.

    With a fitted light, a ``windows × windows`` grid of places on the photo's plane — fewer
    for large exemplars, so that the library stays within :data:`MAX_LIBRARY_ENTRIES`.
    """
    if fitted is None:
        pos = guessed_lights(cfg.guess_lights, cfg.guess_polar_deg)
        return [(point_light(p, INPUT_LIGHT_INTENSITY), None) for p in pos]
    h, w = photo_hw
    longest = max(h, w, 2)
    pitch = 2 / (longest - 1)
    light = point_light(torch.tensor(fitted), INPUT_LIGHT_INTENSITY)
    n = cfg.windows if windows is None else windows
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


def scaled(exemplar: Svbrdf, scale: float) -> Svbrdf:
    """The exemplar at the photo's pixel scale, given ``scale`` photo pixels per exemplar pixel
    (0.5 for a 2× close-up): resampled to ``scale ×`` its size."""
    if scale == 1:
        return exemplar
    h = max(1, round(exemplar.height * scale))
    w = max(1, round(exemplar.width * scale))
    return exemplar.resize(h, w)


def render_block(svbrdf: Svbrdf, fitted: FittedLight, window: PlaneWindow) -> torch.Tensor:
    """``[1, 3, H, W]`` linear render of ``svbrdf`` through ``window`` under the fitted light,
    as the library's blocks are rendered."""
    light = point_light(torch.tensor(fitted.position), INPUT_LIGHT_INTENSITY)
    return _render(svbrdf, light, window, fitted)


def _render(
    svbrdf: Svbrdf, light: PointLight, window: PlaneWindow | None, fitted: FittedLight | None
) -> torch.Tensor:
    """``[1, 3, H, W]`` linear render of one library block under the photo's light."""
    img = render_point_light(svbrdf, light, diffuse_boost=SKY_DOME_FACTOR, window=window)[:, 0]
    if fitted is None:
        return img
    if fitted.ambient:
        img = img + ambient_radiance(svbrdf, fitted.ambient)
    # The photo's exposure on the renders, so that they clip where the photo does; the gradient
    # and white balance are divided out of the photo instead (they vary across it).
    return img * math.exp(fitted.log_exposure)


@torch.no_grad()
def build_library(
    photo_hw: tuple[int, int],
    exemplars: list[Svbrdf],
    scales: list[list[float]],
    cfg: PatchConfig,
    fitted: FittedLight | None,
    generator: torch.Generator,
    windows: int | None = None,
) -> Library:
    """The library of ``exemplars[i]`` at each of ``scales[i]`` under the photo's light.

    Raises:
        ValueError: an exemplar smaller than the patch at every scale asked for.
    """
    r = cfg.patch_size // 2
    renders, blocks, maps, map_scales = [], [], [], []
    n_images = sum(len(s) for s in scales)
    for i, (e, ex_scales) in enumerate(zip(exemplars, scales, strict=True)):
        if min(e.height, e.width) < cfg.patch_size:
            raise ValueError(
                f"exemplars[{i}] is {e.width}x{e.height} px, smaller than "
                f"patch_size={cfg.patch_size}"
            )
        usable = [s for s in ex_scales if min(e.height, e.width) * s >= cfg.patch_size - 0.5]
        if not usable:
            raise ValueError(
                f"exemplars[{i}] is {e.width}x{e.height} px, smaller than patch_size="
                f"{cfg.patch_size} at exemplar scale {min(ex_scales, key=lambda v: abs(v - 1))}"
            )
        for s in ex_scales:
            es = scaled(e, s)
            if min(es.height, es.width) < cfg.patch_size:
                continue
            position = None if fitted is None else fitted.position
            for light, window in _views(photo_hw, es, cfg, position, n_images, windows):
                renders.append(log_image(_render(es, light, window, fitted)))
                blocks.append((i, len(maps), window))
            maps.append(torch.cat([es.normal, es.diffuse, es.roughness, es.specular], 1)[0])
            map_scales.append(s)
    if not renders:
        raise ValueError(f"every exemplar is smaller than patch_size={cfg.patch_size}")
    # The level reference: the fitted exposure puts renders and photo on one scale already;
    # with guessed lights, the median log luminance of all renders stands for the exposure.
    if fitted is not None:
        level_ref = 0.0
    else:
        level_ref = float(torch.cat([x.mean(1).flatten() for x in renders]).median())
    feat = fit_features(renders, cfg, level_ref, generator)
    feats, base, bh, bw, bmap, bex = [], [], [], [], [], []
    n = 0
    for x, (i, m, window) in zip(renders, blocks, strict=True):
        f = feat(x)  # [H − 2r, W − 2r, D + 1]
        if fitted is not None:
            hh, ww = x.shape[2], x.shape[3]
            xy = plane_grid(hh, ww, window=window)[0, :2, r : hh - r, r : ww - r]
            f = torch.cat([f, xy.permute(1, 2, 0) * cfg.position_weight], -1)
        feats.append(f.reshape(-1, f.shape[-1]))
        base.append(n)
        bh.append(f.shape[0])
        bw.append(f.shape[1])
        bmap.append(m)
        bex.append(i)
        n += f.shape[0] * f.shape[1]
    sizes = [mp.shape[1] * mp.shape[2] for mp in maps]
    table = torch.cat([mp.flatten(1).T for mp in maps]).contiguous().numpy()
    i32 = np.int32
    return Library(
        features=torch.cat(feats).contiguous().numpy(),
        base=np.asarray(base, np.int64),
        bh=np.asarray(bh, i32),
        bw=np.asarray(bw, i32),
        bmap=np.asarray(bmap, i32),
        bex=np.asarray(bex, i32),
        table=table,
        moff=np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64),
        mw=np.asarray([mp.shape[2] for mp in maps], np.int64),
        map_scale=np.asarray(map_scales, np.float64),
        features_of=feat,
    )


# ---------------------------------------------------------------------------- search
def faiss_available() -> bool:
    try:
        import faiss  # noqa: F401
    except ImportError:
        return False
    return True


class Index:
    """Nearest-neighbour search over a seeded subsample of some of the library's entries."""

    def __init__(
        self,
        lib: Library,
        cfg: PatchConfig,
        generator: torch.Generator,
        entries: np.ndarray | None = None,
    ):
        pool = np.arange(lib.features.shape[0]) if entries is None else entries
        n = len(pool)
        if n > cfg.library_size:
            pick = torch.randperm(n, generator=generator)[: cfg.library_size].sort().values
            pool = pool[pick.numpy()]
        self.ids = pool
        data = np.ascontiguousarray(lib.features[pool])
        kind = cfg.index
        if kind == "auto":
            kind = "faiss" if faiss_available() else "kdtree"
        self.kind = kind
        if kind == "kdtree":
            from scipy.spatial import cKDTree

            self.tree = cKDTree(data)
            self.eps = cfg.kdtree_eps
        else:
            import faiss

            from swatch.methods.patch import kernels

            d = data.shape[1]
            # About √N lists: with a few probes a query scans ≈ as many entries as there are
            # lists (faiss wants ≥ 39 training points per list).
            nlist = int(max(1, min(cfg.lists * math.sqrt(len(data)), len(data) // 39)))
            quantizer = faiss.IndexFlatL2(d)
            index = faiss.IndexIVFFlat(quantizer, d, nlist)
            index.cp.seed = int(torch.randint(0, 2**31 - 1, (), generator=generator))
            # k-means on 32 points per list: training costs a second, not a minute.
            index.cp.max_points_per_centroid = 32
            index.cp.niter = 10
            index.train(data)
            # FAISS's k-means makes the lists; the scan is ours (kernels.search_lists).
            centroids = quantizer.reconstruct_n(0, nlist)
            self.centroids_t = np.ascontiguousarray(centroids.T)
            lists = kernels.nearest_lists(data, self.centroids_t, 1)[:, 0]
            order = np.argsort(lists, kind="stable")
            self.offsets = np.concatenate([[0], np.cumsum(np.bincount(lists, minlength=nlist))])
            self.data_t = np.ascontiguousarray(data[order].T)
            self.list_ids = self.ids[order].astype(np.int64)
            self.probes = min(cfg.probes, nlist)

    def query(self, q: np.ndarray, k: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """``(squared distances, library entries)``, ``[N, k]``, of the ``k`` nearest indexed
        entries (entry −1 where fewer were found)."""
        x = np.ascontiguousarray(q, dtype=np.float32)
        if len(x) == 0:
            return np.zeros((0, k), np.float32), np.zeros((0, k), np.int64)
        if self.kind != "kdtree":
            from swatch.methods.patch import kernels

            return kernels.search_lists(
                x, self.centroids_t, self.offsets, self.data_t, self.list_ids, self.probes, k
            )
        d, i = self.tree.query(x, k=k, eps=self.eps, workers=-1)
        d = np.asarray(d, dtype=np.float32).reshape(len(x), k) ** 2
        i = np.asarray(i, dtype=np.int64).reshape(len(x), k)
        missing = i >= len(self.ids)
        d[missing], i[missing] = np.inf, 0
        e = self.ids[i]
        e[missing] = -1
        return d, e
