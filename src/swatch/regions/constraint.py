"""The regions' constraint: what each pixel may copy, and each region's maps moved to its
exemplar's statistics.

:func:`allowed_exemplars` is what a method that honours regions while matching may copy from
each pixel. :func:`match_region_statistics` constrains any other result: the transfer runs as
without regions; then, inside each region, every channel of the constrained maps (roughness and
specular by default, :class:`RegionConfig`) is moved to that region's exemplar's statistics:
y = μ_e + g·(x − μ_r), where μ_r, σ_r are the region's weighted mean and spread in the
prediction, μ_e, σ_e the exemplar's, and g = min(σ_e / σ_r, ``max_gain``) (the net's
within-region detail is kept, never amplified into noise). The corrected maps are blended in
with the region's weights feathered by a Gaussian (:func:`feather`), so unmasked pixels stay
exactly as they were. It costs a few array passes, no second fine-tune.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as F

from swatch.errors import ParameterError
from swatch.maps import Svbrdf
from swatch.regions.masks import Regions

MAPS = ("diffuse", "roughness", "specular")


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


# An ordered-dither threshold pattern (4×4 Bayer): in any 4×4 block its 16 thresholds are
# (k + ½)/16, spread so that every share is laid out evenly.
_BAYER = (torch.tensor([[0, 8, 2, 10], [12, 4, 14, 6], [3, 11, 1, 9], [15, 7, 13, 5]]) + 0.5) / 16


def allowed_exemplars(regions: Regions, size: tuple[int, int] | None = None) -> torch.Tensor:
    """``[H, W]`` int8: the exemplar (0-based) each pixel's region gives it, −1 where it is
    free — what a method that honours regions while matching may copy from there.

    Pixels of one region (or free) get it outright. On a soft edge, where a pixel's weight is
    shared, the pixels are dithered among the shares (an ordered 4×4 pattern), so that each
    exemplar is copied by as many of them as its share: the method's vote, which averages
    neighbouring matches, then blends the results of the exemplars as the edge does.

    Args:
        regions: the user's regions.
        size: ``(H, W)`` of the photo when the regions were read smaller (a streamed photo's
            preview): the shares are resampled bilinearly a band of rows at a time, so no float
            image of the photo's size is held; ``None``: the regions' own size.
    """
    shares = torch.cat([regions.free[0], regions.weights[0]])  # [1 + K, h, w]
    shares = shares / shares.sum(0, keepdim=True).clamp_min(1e-12)
    hs, ws = shares.shape[1:]
    h, w = size or (hs, ws)
    if (h, w) == (hs, ws):
        return _dithered(shares, 0)
    out = torch.empty((h, w), dtype=torch.int8)
    x0, x1, fx = _bilinear(ws, w)
    step = max(1, (1 << 20) // w)
    for y in range(0, h, step):
        y0, y1, fy = _bilinear(hs, h, y, min(h, y + step))
        rows = shares[:, y0] * (1 - fy[:, None]) + shares[:, y1] * fy[:, None]  # [C, n, ws]
        rows = rows[..., x0] * (1 - fx) + rows[..., x1] * fx
        out[y : y + rows.shape[1]] = _dithered(rows, y)
    return out


def _bilinear(n_in: int, n_out: int, start: int = 0, stop: int | None = None):
    """Source indices and weights of output positions ``start … stop − 1`` resampled from
    ``n_in`` to ``n_out`` (pixel centres aligned, as ``F.interpolate(align_corners=False)``)."""
    pos = (torch.arange(start, n_out if stop is None else stop) + 0.5) * (n_in / n_out) - 0.5
    pos = pos.clamp(0, n_in - 1)
    lo = pos.floor().long()
    return lo, (lo + 1).clamp(max=n_in - 1), pos - lo


def _dithered(shares: torch.Tensor, row0: int) -> torch.Tensor:
    """``[n, w]`` int8 labels of ``[1 + K, n, w]`` shares of photo rows ``row0 …``."""
    n, w = shares.shape[1:]
    ys, xs = torch.arange(row0, row0 + n) % 4, torch.arange(w) % 4
    threshold = _BAYER[ys[:, None], xs[None, :]]
    # The first share whose running total passes the pixel's threshold.
    label = (shares.cumsum(0) <= threshold).sum(0).clamp(max=shares.shape[0] - 1)
    return (label - 1).to(torch.int8)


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
