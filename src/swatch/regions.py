"""Regions: which exemplar goes where (masks in) and which one swatch chose (masks out).

**Masks in.** A user says where each exemplar belongs in one of two ways:

* a *regions image* (``regions``): one flat colour per exemplar, in the order the exemplars
  are given, from :data:`PALETTE` (the colours ``assignment.png`` uses), and black
  (:data:`FREE`) for "let swatch decide"; soft (anti-aliased or blurred) edges between two
  colours are read as a blend of the two. A one-channel image is read as an index image
  instead: 0 free, k exemplar k.
* one grayscale *mask* per exemplar (``masks``), white where that exemplar belongs; masks
  may be soft and may overlap (overlapping weights are normalised to sum to one).

Both become :class:`Regions`: per-exemplar weights ``[1, K, H, W]`` in [0, 1] with sum ≤ 1
(the rest is free). Masks of another size than the photo are resampled with a warning; a
wrong count, an empty mask or an unknown colour is a :class:`~swatch.errors.SwatchError`
naming the file, raised before any fine-tuning.

**Masks used** (:func:`match_region_statistics`). The transfer runs as without regions; then,
inside each region, every channel of the constrained maps (roughness and specular by
default) is moved to that region's exemplar's statistics: y = μ_e + g·(x − μ_r), where μ_r,
σ_r are the region's weighted mean and spread in the prediction, μ_e, σ_e the exemplar's, and
g = min(σ_e / σ_r, ``max_gain``) (the net's within-region detail is kept, never amplified
into noise). The corrected maps are blended in with the region's weights feathered by a
Gaussian, so unmasked pixels stay exactly as they were. It costs a few array passes, no
second fine-tune.

**Masks out** (:func:`assign`). Every pixel is given the exemplar whose maps its own
neighbourhood of the result most resembles (Gaussian-weighted local means of diffuse,
roughness and specular against each exemplar's, in units of the exemplars' spread), and a
confidence (the chosen exemplar's softmax share). ``assignment.png`` paints the choice with
:data:`PALETTE`, so it can be edited and read back as a regions image.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from swatch.errors import ParameterError, SwatchError
from swatch.maps import Svbrdf

log = logging.getLogger(__name__)

# Colour of exemplar k (k = 1 … 12) in regions images and assignment.png; a 12-colour set
# chosen to stay apart for common colour blindness and under JPEG compression.
PALETTE: tuple[tuple[int, int, int], ...] = (
    (230, 25, 75),  # 1 red
    (60, 180, 75),  # 2 green
    (0, 130, 200),  # 3 blue
    (255, 225, 25),  # 4 yellow
    (245, 130, 48),  # 5 orange
    (145, 30, 180),  # 6 purple
    (70, 240, 240),  # 7 cyan
    (240, 50, 230),  # 8 magenta
    (210, 245, 60),  # 9 lime
    (250, 190, 212),  # 10 pink
    (0, 128, 128),  # 11 teal
    (170, 110, 40),  # 12 brown
)
FREE = (0, 0, 0)  # black: let swatch decide
NAMES = (
    "red",
    "green",
    "blue",
    "yellow",
    "orange",
    "purple",
    "cyan",
    "magenta",
    "lime",
    "pink",
    "teal",
    "brown",
)
# A pixel within this distance (8-bit RGB levels) of a palette colour is that colour; JPEG
# noise stays well inside it and the closest two palette colours are ≈ 80 levels apart.
COLOUR_TOLERANCE = 30.0
# Pixels whose colour is neither a palette colour nor a blend of two may make up this share of
# the image (stray JPEG ringing) before the image is refused; they count as free.
UNKNOWN_SHARE = 0.001
MAPS = ("diffuse", "roughness", "specular")
# The assignment is decided on a copy of at most this many pixels on the long side and
# scaled back: a decision over neighbourhoods of 1 % of the long side needs no more, and a
# 16k photo costs the same as a 1k one.
ASSIGN_SIDE = 1024


@dataclass(frozen=True)
class RegionConfig:
    """How regions constrain the result (:func:`match_region_statistics`)."""

    maps: tuple[str, ...] = ("roughness", "specular")  # maps moved to the exemplar's statistics
    feather: float = 0.005  # Gaussian σ of the blend edge, as a share of the photo's long side
    max_gain: float = 1.0  # most the prediction's spread is scaled up by inside a region

    def __post_init__(self) -> None:
        maps = tuple(self.maps)
        bad = [m for m in maps if m not in MAPS]
        if bad or not maps:
            raise ParameterError(
                "maps",
                f"must name some of {', '.join(MAPS)}, got {list(self.maps)}",
                fix="use maps=('roughness', 'specular')",
            )
        object.__setattr__(self, "maps", maps)
        if not (math.isfinite(self.feather) and 0 <= self.feather <= 0.25):
            raise ParameterError(
                "feather", f"must lie in [0, 0.25], got {self.feather}", fix="use feather=0.005"
            )
        if not (math.isfinite(self.max_gain) and self.max_gain > 0):
            raise ParameterError(
                "max_gain", f"must be a positive number, got {self.max_gain}", fix="use max_gain=1"
            )

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class Regions:
    """Per-exemplar weights of the user's regions.

    Attributes:
        weights: ``[1, K, H, W]`` in [0, 1], summing to at most 1 per pixel (the rest is free).
        sources: the files they came from (for messages and ``material.json``).
    """

    weights: torch.Tensor
    sources: list[str]

    def __post_init__(self) -> None:
        w = self.weights
        if w.ndim != 4 or w.shape[0] != 1 or w.shape[1] < 1:
            raise ValueError(f"region weights must be [1, K, H, W], got {list(w.shape)}")

    @property
    def count(self) -> int:
        return int(self.weights.shape[1])

    @property
    def free(self) -> torch.Tensor:
        """``[1, 1, H, W]``: the share of each pixel left to swatch."""
        return (1 - self.weights.sum(1, keepdim=True)).clamp(0, 1)

    def area(self) -> list[float]:
        """Each exemplar's share of the image."""
        return [float(v) for v in self.weights.mean((0, 2, 3))]

    def to_dict(self) -> dict:
        return {"sources": self.sources, "area": self.area(), "free": float(self.free.mean())}


# ---------------------------------------------------------------------------- masks in
def _levels(path: str | Path) -> np.ndarray:
    from swatch.images import read_image

    arr = read_image(path)  # float32 H×W×C in [0, 1] (C ∈ {1, 3})
    return np.clip(arr, 0, 1) * 255.0


def _index_levels(path: str | Path) -> np.ndarray:
    """The integers an index image stores, whatever its bit depth: 1 in a 16-bit PNG is
    exemplar 1, not 1/65535 of white (which :func:`_levels` would round to 0, all free)."""
    from swatch.images import read_image_with_info

    arr, info = read_image_with_info(path)
    if info.is_float:  # float files hold the indices as they are
        return arr
    return np.clip(arr, 0, 1) * float(2**info.bits - 1)


def _resampled(weights: torch.Tensor, size: tuple[int, int], source: str) -> torch.Tensor:
    """Weights at the photo's ``size`` (area filter when shrinking, bilinear otherwise)."""
    h, w = weights.shape[-2:]
    if (h, w) == tuple(size):
        return weights
    log.warning(
        "%s: mask is %dx%d px, the photo %dx%d px; resampled to the photo",
        source,
        w,
        h,
        *size[::-1],
    )
    shrink = size[0] < h and size[1] < w
    mode = "area" if shrink else "bilinear"
    kwargs = {} if shrink else {"align_corners": False}
    return F.interpolate(weights, size=size, mode=mode, **kwargs).clamp(0, 1)


def _colour_weights(levels: np.ndarray, n_exemplars: int, path: str) -> torch.Tensor:
    """``[1, K, H, W]`` from an RGB regions image (palette colours, blends of two, black)."""
    h, w, _ = levels.shape
    pix = torch.from_numpy(levels.reshape(-1, 3).astype(np.float32))
    entries = torch.tensor((FREE, *PALETTE), dtype=torch.float32)  # [E, 3]; 0 is free
    d = torch.cdist(pix, entries)  # [N, E]
    best_d, best = d.min(1)
    out = torch.zeros(pix.shape[0], entries.shape[0])
    exact = best_d <= COLOUR_TOLERANCE
    out[exact, best[exact]] = 1.0
    edge = (~exact).nonzero()[:, 0]
    unknown = torch.zeros(0, dtype=torch.long)
    # Colours that appear flat somewhere; soft edges are blends of two of them (and never of a
    # colour that is nowhere in the image, which could fit a blend by accident).
    present = torch.bincount(best[exact], minlength=entries.shape[0]) > 0
    present[0] = True
    if edge.numel() and int(present.sum()) >= 2:
        # A soft edge: the pixel lies on the segment between two palette colours.
        a_idx, b_idx = torch.triu_indices(entries.shape[0], entries.shape[0], 1)
        keep = present[a_idx] & present[b_idx]
        a_idx, b_idx = a_idx[keep], b_idx[keep]
        a, b = entries[a_idx], entries[b_idx]  # [P, 3]
        ab = b - a
        for chunk in edge.split(1 << 15):
            p = pix[chunk][:, None]  # [n, 1, 3]
            t = (((p - a) * ab).sum(-1) / (ab * ab).sum(-1)).clamp(0, 1)  # [n, P]
            resid = (p - (a + t[..., None] * ab)).norm(dim=-1)
            r, k = resid.min(1)
            ok = r <= COLOUR_TOLERANCE
            tk = t[torch.arange(len(chunk)), k]
            rows = chunk[ok]
            out[rows, a_idx[k[ok]]] += 1 - tk[ok]
            out[rows, b_idx[k[ok]]] += tk[ok]
            unknown = torch.cat([unknown, chunk[~ok]])
    elif edge.numel():
        unknown = edge
    if unknown.numel() > UNKNOWN_SHARE * pix.shape[0]:
        colours, counts = torch.unique(pix[unknown].round().long(), dim=0, return_counts=True)
        c = colours[counts.argmax()].tolist()
        raise SwatchError(
            f"holds colour ({c[0]}, {c[1]}, {c[2]}) on {unknown.numel()} px, which is no "
            "regions colour",
            path=path,
            fix="paint each exemplar's region in its colour of the palette (1 red, 2 green, "
            "3 blue, … as in assignment.png) and free areas black, or give one --mask per "
            "exemplar",
        )
    used = out[:, 1:].amax(0) >= 0.5
    beyond = [k + 1 for k in range(n_exemplars, len(PALETTE)) if used[k]]
    if beyond:
        k = beyond[0]
        raise SwatchError(
            f"holds the colour of exemplar {k} ({NAMES[k - 1]} {PALETTE[k - 1]}), but only "
            f"{n_exemplars} exemplar(s) were given",
            path=path,
            fix="give the exemplars in the order of the colours, or repaint that region",
        )
    return out[:, 1 : n_exemplars + 1].T.reshape(1, n_exemplars, h, w)


def _index_weights(levels: np.ndarray, n_exemplars: int, path: str) -> torch.Tensor:
    """``[1, K, H, W]`` from a one-channel index image (0 free, k exemplar k)."""
    idx = np.rint(levels[..., 0]).astype(np.int64)
    bad = np.unique(idx[(idx < 0) | (idx > n_exemplars)])
    if bad.size:
        raise SwatchError(
            f"holds value {int(bad[0])}, which is no exemplar index (0 free, 1–{n_exemplars})",
            path=path,
            fix="use an index image (0 free, k = exemplar k), a colour image in the regions "
            "palette, or one --mask per exemplar for grayscale masks",
        )
    t = torch.from_numpy(idx)
    return F.one_hot(t, n_exemplars + 1)[..., 1:].permute(2, 0, 1)[None].float()


def _check_not_empty(weights: torch.Tensor, sources: Sequence[str], colour: bool) -> None:
    """An exemplar with no pixel at all is a mistake in a mask; in a regions image only when no
    free pixel is left for it either (painting only some exemplars' regions is allowed)."""
    present = weights.amax((0, 2, 3)) > 0.5
    free = float((1 - weights.sum(1)).amax()) > 0.5
    if colour and not bool(present.any()):
        raise SwatchError(
            "assigns no pixel to any exemplar (it is all black)",
            path=sources[0],
            fix="paint exemplar k's region in palette colour k (1 red, 2 green, 3 blue, …)",
        )
    for k, ok in enumerate(present.tolist()):
        if ok or (colour and free):
            continue
        what = f"the colour of exemplar {k + 1} ({NAMES[k]} {PALETTE[k]})" if colour else "it"
        raise SwatchError(
            f"gives exemplar {k + 1} no pixel: no pixel of {what} is at least half set",
            path=sources[k if not colour else 0],
            fix="paint that exemplar's region, or leave that exemplar out",
        )


def regions_from_image(
    path: str | Path, n_exemplars: int, size: tuple[int, int] | None = None
) -> Regions:
    """Read a regions image (colour palette or one-channel index image).

    Args:
        path: the image.
        n_exemplars: how many exemplars the transfer has (colours beyond are refused).
        size: ``(H, W)`` of the photo; the weights are resampled to it with a warning.

    Raises:
        SwatchError: naming ``path``: an unknown colour or index, a colour beyond the
            exemplars, or an exemplar that would appear nowhere.
    """
    _check_count(n_exemplars)
    levels = _levels(path)
    colour = levels.shape[2] == 3 and not _is_gray(levels)
    if colour:
        weights = _colour_weights(levels, n_exemplars, str(path))
    else:
        weights = _index_weights(_index_levels(path), n_exemplars, str(path))
    _check_not_empty(weights, [str(path)], colour=True)
    if size is not None:
        weights = _resampled(weights, size, str(path))
    return Regions(weights, [str(path)])


def _is_gray(levels: np.ndarray) -> bool:
    return bool(np.abs(levels - levels[..., :1]).max() < 0.5)


def regions_from_masks(
    paths: Sequence[str | Path], n_exemplars: int, size: tuple[int, int] | None = None
) -> Regions:
    """Read one grayscale mask per exemplar (white: that exemplar; soft values blend).

    Raises:
        ParameterError: ``masks`` has another count than there are exemplars.
        SwatchError: naming the file: a mask that sets no pixel.
    """
    _check_count(n_exemplars)
    if len(paths) != n_exemplars:
        raise ParameterError(
            "masks",
            f"has {len(paths)} mask(s) for {n_exemplars} exemplar(s)",
            fix="give one mask per exemplar, in the order of the exemplars",
        )
    planes = []
    for p in paths:
        levels = _levels(p)
        plane = torch.from_numpy(levels.mean(2) / 255.0).float()[None, None]
        if planes and plane.shape != planes[0].shape:
            plane = F.interpolate(plane, size=planes[0].shape[-2:], mode="bilinear").clamp(0, 1)
            log.warning("%s: mask size differs from the first mask's; resampled", p)
        planes.append(plane)
    weights = torch.cat(planes, 1)
    _check_not_empty(weights, [str(p) for p in paths], colour=False)
    total = weights.sum(1, keepdim=True)
    weights = torch.where(total > 1, weights / total.clamp_min(1e-12), weights)
    if size is not None:
        weights = _resampled(weights, size, str(paths[0]))
    return Regions(weights, [str(p) for p in paths])


def _check_count(n_exemplars: int) -> None:
    if not 1 <= n_exemplars <= len(PALETTE):
        raise ParameterError(
            "regions",
            f"work with 1 to {len(PALETTE)} exemplars, got {n_exemplars}",
            fix=f"give at most {len(PALETTE)} exemplars",
        )


def load_regions(
    regions=None, masks: Sequence | None = None, *, n_exemplars: int, size: tuple[int, int]
) -> Regions | None:
    """The user's regions from a regions image or tensor (``regions``) or masks (``masks``).

    ``regions`` may be a path, a :class:`Regions`, or a ``[1, K, H, W]`` weight tensor.

    Raises:
        ParameterError: both given, or a tensor of the wrong shape.
        SwatchError: see :func:`regions_from_image` and :func:`regions_from_masks`.
    """
    if regions is not None and masks:
        raise ParameterError(
            "regions", "and masks were both given", fix="give a regions image or masks, not both"
        )
    if regions is None and not masks:
        return None
    if masks:
        return regions_from_masks(list(masks), n_exemplars, size)
    if isinstance(regions, Regions | torch.Tensor):
        r = regions if isinstance(regions, Regions) else Regions(regions.float(), ["tensor"])
        if r.count != n_exemplars:
            raise ParameterError(
                "regions", f"has {r.count} weight plane(s) for {n_exemplars} exemplar(s)"
            )
        return Regions(_resampled(r.weights.clamp(0, 1), size, r.sources[0]), r.sources)
    return regions_from_image(regions, n_exemplars, size)


# ---------------------------------------------------------------------------- masks used
def feather(weights: torch.Tensor, sigma: float) -> torch.Tensor:
    """Blur ``[1, K, H, W]`` weights (and the free share with them, so sums stay ≤ 1) with a
    separable Gaussian of ``sigma`` pixels; ``sigma`` < 0.5 returns them as they are."""
    if sigma < 0.5:
        return weights
    r = max(1, math.ceil(3 * sigma))
    x = torch.arange(-r, r + 1, dtype=torch.float32)
    g = torch.exp(-0.5 * (x / sigma) ** 2)
    g = g / g.sum()
    k = weights.shape[1]
    pad_mode = "reflect" if min(weights.shape[-2:]) > r else "replicate"
    y = F.pad(weights, (r, r, 0, 0), mode=pad_mode)
    y = F.conv2d(y, g.view(1, 1, 1, -1).expand(k, 1, 1, -1), groups=k)
    y = F.pad(y, (0, 0, r, r), mode=pad_mode)
    y = F.conv2d(y, g.view(1, 1, -1, 1).expand(k, 1, -1, 1), groups=k)
    return y.clamp(0, 1)


def _weighted_moments(x: torch.Tensor, w: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-channel weighted mean and standard deviation of ``x [1, C, H, W]`` under ``w``."""
    total = w.sum().clamp_min(1e-12)
    mean = (x * w).sum((0, 2, 3)) / total
    var = ((x - mean.view(1, -1, 1, 1)) ** 2 * w).sum((0, 2, 3)) / total
    return mean, var.clamp_min(0).sqrt()


def match_region_statistics(
    svbrdf: Svbrdf,
    exemplars: Sequence[Svbrdf],
    regions: Regions | torch.Tensor,
    config: RegionConfig | None = None,
) -> tuple[Svbrdf, dict]:
    """Move each region's maps to its exemplar's statistics (see the module docstring).

    Args:
        svbrdf: the transfer's result, batch 1, ``H × W``.
        exemplars: the K exemplars, in the order of the region planes.
        regions: :class:`Regions` or ``[1, K, H, W]`` weights at ``H × W``.
        config: :class:`RegionConfig`.

    Returns:
        ``(svbrdf, info)``: the constrained result (a new object) and, per exemplar and map,
        the region's mean before and after and the exemplar's mean.

    Raises:
        ValueError: the weights do not match the result's size or the exemplars' count.
    """
    cfg = config or RegionConfig()
    w = regions.weights if isinstance(regions, Regions) else regions
    if w.shape[-2:] != (svbrdf.height, svbrdf.width) or w.shape[1] != len(exemplars):
        raise ValueError(
            f"region weights {list(w.shape)} do not fit a {svbrdf.width}x{svbrdf.height} "
            f"result with {len(exemplars)} exemplars"
        )
    w = w.to(svbrdf.diffuse.device, svbrdf.diffuse.dtype)
    blend = feather(w, cfg.feather * max(svbrdf.height, svbrdf.width))
    out = svbrdf.clone()
    info: dict = {}
    for name in cfg.maps:
        x = getattr(svbrdf, name)
        acc = x * (1 - blend.sum(1, keepdim=True)).clamp(0, 1)
        for k, e in enumerate(exemplars):
            wk = w[:, k : k + 1]
            if float(wk.sum()) < 1:
                acc = acc + blend[:, k : k + 1] * x
                continue
            mu_r, sd_r = _weighted_moments(x, wk)
            ex_map = getattr(e, name).to(x.device, x.dtype)
            mu_e, sd_e = _weighted_moments(ex_map, torch.ones_like(ex_map[:, :1]))
            gain = torch.where(
                sd_r > 1e-6, (sd_e / sd_r.clamp_min(1e-6)).clamp(max=cfg.max_gain), 0.0
            )
            y = mu_e.view(1, -1, 1, 1) + gain.view(1, -1, 1, 1) * (x - mu_r.view(1, -1, 1, 1))
            acc = acc + blend[:, k : k + 1] * y.clamp(0, 1)
            info.setdefault(f"exemplar_{k + 1}", {})[name] = {
                "region_mean_before": mu_r.mean().item(),
                "exemplar_mean": mu_e.mean().item(),
                "gain": gain.mean().item(),
            }
        setattr(out, name, acc.clamp(0, 1))
    return out, info


# ---------------------------------------------------------------------------- masks out
def _features(svbrdf: Svbrdf) -> torch.Tensor:
    """``[1, 5, H, W]``: log diffuse luminance and chroma, roughness, log specular level."""
    d = svbrdf.diffuse.clamp_min(0)
    lum = d.mean(1, keepdim=True)
    chroma = (d / lum.clamp_min(1e-3))[:, :2] - 1
    spec = svbrdf.specular.mean(1, keepdim=True).clamp_min(0)
    return torch.cat(
        [torch.log(lum + 0.02), 0.5 * chroma, svbrdf.roughness, torch.log(spec + 0.02)], 1
    )


def _local_mean(x: torch.Tensor, sigma: float) -> torch.Tensor:
    if sigma < 0.5:
        return x
    # feather() blurs in the same way; weights in [0, 1] are not required for it.
    lo, hi = x.amin(), x.amax()
    span = (hi - lo).clamp_min(1e-12)
    return feather((x - lo) / span, sigma) * span + lo


@torch.no_grad()
def map_shares(svbrdf: Svbrdf, exemplars: Sequence[Svbrdf], window: float = 0.01) -> torch.Tensor:
    """``[1, K, h, w]``: how much each pixel of a result resembles each exemplar, on a copy of
    at most :data:`ASSIGN_SIDE` px (see :func:`assign`)."""
    h, w = svbrdf.height, svbrdf.width
    small_hw = _assign_size(h, w)
    scale = small_hw[0] / h
    result = svbrdf.detach().to("cpu", torch.float32)
    if small_hw != (h, w):
        result = result.resize(*small_hw)
    sigma = window * max(small_hw)
    f = _local_mean(_features(result), sigma)
    stats = []
    for e in exemplars:
        small = e.detach().to("cpu", torch.float32)
        if scale < 1:  # the photo's pixel scale, so the neighbourhoods match
            small = small.resize(
                max(1, round(small.height * scale)), max(1, round(small.width * scale))
            )
        fe = _local_mean(_features(small), sigma)
        stats.append((fe.mean((0, 2, 3)), fe.std((0, 2, 3))))
    mu = torch.stack([m for m, _ in stats])  # [K, 5]
    spread = torch.stack([s for _, s in stats]).pow(2).mean(0).sqrt()
    spread = torch.maximum(spread, 0.05 * mu.std(0) + 0.02)
    z = (f[0][None] - mu[:, :, None, None]) / spread[None, :, None, None]  # [K, 5, h, w]
    return torch.softmax(-0.5 * (z**2).sum(1), 0)[None]


@torch.no_grad()
def assign(
    svbrdf: Svbrdf, exemplars: Sequence[Svbrdf], window: float = 0.01
) -> tuple[torch.Tensor, torch.Tensor]:
    """Which exemplar each pixel of a result most resembles, and how sure that is.

    Each pixel's features (log diffuse level and chroma, roughness, log specular level),
    averaged over a Gaussian neighbourhood of σ = ``window`` × the long side, are compared with
    each exemplar's mean features, in units of the exemplars' pooled per-feature spread.

    Args:
        svbrdf: the result, batch 1.
        exemplars: the K exemplars.
        window: neighbourhood σ as a share of the long side.

    Returns:
        ``(index [1, 1, H, W] int64 in 0 … K−1, confidence [1, 1, H, W] in [1/K, 1])``: the
        confidence is the chosen exemplar's softmax share of −distance²/2.
    """
    if not exemplars:
        raise ValueError("exemplars must hold at least one material")
    h, w = svbrdf.height, svbrdf.width
    if len(exemplars) == 1:
        return torch.zeros(1, 1, h, w, dtype=torch.long), torch.ones(1, 1, h, w)
    return _decide(map_shares(svbrdf, exemplars, window), (h, w))


def _assign_size(h: int, w: int) -> tuple[int, int]:
    s = min(1.0, ASSIGN_SIDE / max(h, w))
    return max(1, round(h * s)), max(1, round(w * s))


def _decide(share: torch.Tensor, size: tuple[int, int]) -> tuple[torch.Tensor, torch.Tensor]:
    """``(index, confidence)`` at ``size`` from per-exemplar shares ``[1, K, h, w]``."""
    conf, idx = share.max(1, keepdim=True)
    if tuple(share.shape[-2:]) != tuple(size):
        idx = F.interpolate(idx.float(), size=size, mode="nearest").long()
        conf = F.interpolate(conf, size=size, mode="bilinear", align_corners=False)
    return idx, conf


@torch.no_grad()
def source_shares(source: torch.Tensor, n_exemplars: int, window: float = 0.01) -> torch.Tensor:
    """``[1, K, h, w]``: each exemplar's share of a Gaussian-weighted vote of the per-pixel
    source exemplar, on a copy of at most :data:`ASSIGN_SIDE` px (see :func:`vote_assignment`)."""
    h, w = source.shape[-2:]
    small_hw = _assign_size(h, w)
    src = source.cpu()
    # Each exemplar's share of every small pixel, without a full-size one-hot tensor.
    one_hot = torch.cat(
        [
            F.interpolate((src == k).float(), size=small_hw, mode="area")
            if small_hw != (h, w)
            else (src == k).float()
            for k in range(n_exemplars)
        ],
        1,
    )
    share = feather(one_hot, window * max(small_hw))
    return share / share.sum(1, keepdim=True).clamp_min(1e-12)


def vote_assignment(
    source: torch.Tensor,
    n_exemplars: int,
    window: float = 0.01,
    size: tuple[int, int] | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Smooth a per-pixel source exemplar (``[1, 1, H, W]`` int64, e.g. the exemplar a patch
    match or a colour lookup copied from) by a Gaussian-weighted vote of σ = ``window`` × the
    long side; the confidence is the winner's share of the vote. ``size``: the ``(H, W)`` to
    answer at (default the source's)."""
    size = tuple(size or source.shape[-2:])
    if n_exemplars == 1:
        return torch.zeros(1, 1, *size, dtype=torch.long), torch.ones(1, 1, *size)
    return _decide(source_shares(source, n_exemplars, window), size)


@torch.no_grad()
def appearance_source(photo: torch.Tensor, exemplars: Sequence[Svbrdf]) -> torch.Tensor:
    """``[1, 1, h, w]``: the exemplar whose appearance each pixel of the photo, shrunk to at
    most :data:`ASSIGN_SIDE` px, is nearest to (the colour lookup's source,
    :func:`swatch.methods.lookup.nearest_colour_lookup`)."""
    from swatch.methods.lookup import nearest_colour_lookup

    h, w = photo.shape[-2:]
    small_hw = _assign_size(h, w)
    small = photo if small_hw == (h, w) else F.interpolate(photo, size=small_hw, mode="area")
    found: dict = {}
    nearest_colour_lookup(
        small.float().cpu(), [e.to("cpu", torch.float32) for e in exemplars], info=found
    )
    return found["source_exemplar"]


def combined_assignment(
    shares: Sequence[torch.Tensor], size: tuple[int, int]
) -> tuple[torch.Tensor, torch.Tensor]:
    """Several opinions ``[1, K, h, w]`` (e.g. :func:`map_shares` and :func:`source_shares`)
    multiplied and renormalised, decided at ``size``."""
    p = shares[0]
    for q in shares[1:]:
        p = p * q
    return _decide(p / p.sum(1, keepdim=True).clamp_min(1e-12), size)


def encode_assignment(index: torch.Tensor) -> np.ndarray:
    """``H×W×3`` uint8: exemplar k (index k − 1) painted in ``PALETTE[k − 1]``."""
    idx = index.reshape(index.shape[-2:]).cpu().numpy()
    if idx.size and (idx.min() < 0 or idx.max() >= len(PALETTE)):
        raise ValueError(f"assignment indices must lie in 0 … {len(PALETTE) - 1}")
    return np.asarray(PALETTE, dtype=np.uint8)[idx]


def area_fractions(index: torch.Tensor, n_exemplars: int) -> list[float]:
    """Each exemplar's share of the image in an assignment."""
    counts = torch.bincount(index.flatten().cpu(), minlength=n_exemplars).float()
    return [float(v) for v in counts / max(1, index.numel())]


def apply_user_regions(
    index: torch.Tensor, confidence: torch.Tensor, regions: Regions
) -> tuple[torch.Tensor, torch.Tensor]:
    """Where a user region holds at least half a pixel, it is the assignment; its weight is
    the confidence."""
    w = regions.weights.to(confidence.device)
    top, k = w.max(1, keepdim=True)
    user = top >= 0.5
    return torch.where(user, k, index), torch.where(user, top, confidence)


def write_region_outputs(folder: str | Path, index: torch.Tensor, confidence: torch.Tensor) -> dict:
    """Write ``assignment.png`` (palette colours) and ``confidence.png`` (8-bit gray) into
    ``folder``; returns their names for ``material.json``."""
    from swatch.outputs import write_image

    folder = Path(folder)
    write_image(encode_assignment(index).astype(np.float32) / 255.0, folder / "assignment.png")
    write_image(confidence.reshape(1, *confidence.shape[-2:]).cpu(), folder / "confidence.png")
    return {"assignment": "assignment.png", "confidence": "confidence.png"}
