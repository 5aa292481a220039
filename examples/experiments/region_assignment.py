"""The assignment by map statistics, measured against the vote swatch writes (research only).

``examples/regions_check.py assignment`` scores each way of deciding which exemplar is where on
the demo wall; this module holds the ways swatch does not write: :func:`assign`, the nearest
exemplar by the result's local map statistics (each pixel's log diffuse level and chroma,
roughness and log specular level, averaged over a Gaussian neighbourhood, against each
exemplar's mean features in units of the exemplars' pooled spread), and
:func:`combined_assignment`, several opinions multiplied. What swatch writes is the vote of
:mod:`swatch.regions.assignment` (docs/decisions.md, "How the assignment is decided").

    from experiments.region_assignment import assign  # with examples/ on sys.path
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from swatch.maps import Svbrdf
from swatch.regions.assignment import decide, working_size
from swatch.regions.constraint import feather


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
    at most :data:`swatch.regions.assignment.ASSIGN_SIDE` px (see :func:`assign`)."""
    h, w = svbrdf.height, svbrdf.width
    small_hw = working_size(h, w)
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
    return decide(map_shares(svbrdf, exemplars, window), (h, w))


def combined_assignment(
    shares: Sequence[torch.Tensor], size: tuple[int, int]
) -> tuple[torch.Tensor, torch.Tensor]:
    """Several opinions ``[1, K, h, w]`` (e.g. :func:`map_shares` and :func:`source_shares`)
    multiplied and renormalised, decided at ``size``."""
    p = shares[0]
    for q in shares[1:]:
        p = p * q
    return decide(p / p.sum(1, keepdim=True).clamp_min(1e-12), size)
