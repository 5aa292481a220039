"""The training loss of the paper (docs/design.md §5.3):

    L = L_render + (1 − MS-SSIM) + 0.1 · L_maps

* L_render: mean |ln(R_gt + 0.01) − ln(R_pred + 0.01)| over K random light/view configurations
  (3 directional + 6 mirror by default) rendered from both SVBRDFs with the *same* configuration;
* MS-SSIM on the same log renders (pytorch-msssim: 5 scales, 11×11 Gaussian σ = 1.5, data range 1
  as in the reference's nominal ``max_val``; its blur run as matrix products, swatch.train.ssim);
* L_maps: L1 on normals and roughness in [−1, 1] space, L1 on log albedos.

The render path is memory-bound elementwise work: eager PyTorch runs each of its ≈ 200 operations
as its own pass over ``[B, 9, 3, H, W]`` tensors, forward and backward. :func:`make_loss` can
compile the renders alone (``compile_render``, the fine-tune default: one fused kernel per pass,
the same values to float rounding) or the whole loss (``compile_loss``, pre-training's opt-in);
docs/benchmarks.md has the figures.
"""

from __future__ import annotations

import functools
import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass

import torch

from swatch.maps import Svbrdf
from swatch.render.scenes import LossViews, render_loss_views
from swatch.train.ssim import ms_ssim

RENDER_EPS = 0.01
MAP_LOG_EPS = 0.01
MAP_WEIGHT = 0.1
# pytorch-msssim needs min(H, W) > (win − 1) · 2⁴ = 160 for its 5 scales.
MSSSIM_MIN_SIZE = 161


@dataclass
class LossTerms:
    total: torch.Tensor
    render: torch.Tensor
    ssim: torch.Tensor
    maps: torch.Tensor

    def as_floats(self) -> dict[str, float]:
        return {k: float(getattr(self, k).detach()) for k in ("total", "render", "ssim", "maps")}


def map_loss(
    pred: Svbrdf, target: Svbrdf, normal_weight: float = 1.0, normal_l2_weight: float = 0.0
) -> torch.Tensor:
    """Sum of four mean L1 terms (normals, log diffuse, roughness ×2 for [−1,1] space, log specular).

    Args:
        normal_weight: extra factor on the normal term (1 in the paper; stage-3 priors raise it
            because ambient renders constrain relief weakly, see weights/MODEL_CARD.md).
        normal_l2_weight: weight of an extra mean *squared* normal error (0 in the paper). L1
            pulls each normal towards the median of what the photo allows, which for relief a
            single light leaves inside-out ambiguous is one of the two readings; L2 pulls it
            towards their mean, the estimate with the lowest RMSE.
    """
    ln = torch.log
    d_normal = pred.normal - target.normal
    l2 = normal_l2_weight * d_normal.square().mean() if normal_l2_weight else 0.0
    return (
        l2
        + normal_weight * d_normal.abs().mean()
        + (ln(pred.diffuse + MAP_LOG_EPS) - ln(target.diffuse + MAP_LOG_EPS)).abs().mean()
        + 2 * (pred.roughness - target.roughness).abs().mean()
        + (ln(pred.specular + MAP_LOG_EPS) - ln(target.specular + MAP_LOG_EPS)).abs().mean()
    )


RenderFn = Callable[[Svbrdf, LossViews], torch.Tensor]


def log_renders(
    svbrdf: Svbrdf, views: LossViews, render_fn: RenderFn = render_loss_views
) -> torch.Tensor:
    return torch.log(render_fn(svbrdf, views) + RENDER_EPS)


def ssim_view_indices(n_views: int, ssim_views: int, n_diffuse: int = 3) -> list[int]:
    """Which loss views get the MS-SSIM term: all of them, or a spread of diffuse and mirror ones.

    MS-SSIM costs ≈ 4× the nine renders themselves on CPU (benchmarks/bench_loss.py), so the
    shipped configs evaluate it on a subset; ``ssim_views = 9`` is the paper's setting.
    """
    if ssim_views >= n_views:
        return list(range(n_views))
    n_d = min(n_diffuse, max(1, ssim_views // 3))
    idx = list(range(n_d)) + list(range(n_diffuse, n_diffuse + ssim_views - n_d))
    return [i for i in idx if i < n_views][:ssim_views]


def svbrdf_loss(
    pred: Svbrdf,
    target: Svbrdf,
    views: LossViews,
    use_ssim: bool = True,
    ssim_views: int = 9,
    map_weight: float = MAP_WEIGHT,
    normal_weight: float = 1.0,
    normal_l2_weight: float = 0.0,
    render_fn: RenderFn = render_loss_views,
) -> LossTerms:
    """The full loss for one batch; ``views`` must be drawn once and shared by both renders.

    Args:
        ssim_views: number of the K views that also enter MS-SSIM (see :func:`ssim_view_indices`).
        map_weight: weight of the direct L1 map term (0.1 in the paper; see docs/decisions.md).
        normal_weight: extra factor on the normal part of the map term (see :func:`map_loss`).
        normal_l2_weight: weight of the squared normal error in the map term (see :func:`map_loss`).
        render_fn: the function that renders the views (:func:`compiled_render` or the eager
            :func:`swatch.render.scenes.render_loss_views`).
    """
    lp = log_renders(pred, views, render_fn)
    with torch.no_grad():
        lt = log_renders(target, views, render_fn)
    render = (lp - lt).abs().mean()
    if use_ssim and ssim_views > 0 and min(pred.height, pred.width) >= MSSSIM_MIN_SIZE:
        idx = ssim_view_indices(lp.shape[1], ssim_views)
        sp, st = (lp, lt) if len(idx) == lp.shape[1] else (lp[:, idx], lt[:, idx])
        b, k = sp.shape[:2]
        flat_p = sp.reshape(b * k, 3, pred.height, pred.width)
        flat_t = st.reshape(b * k, 3, pred.height, pred.width)
        ssim = 1 - ms_ssim(flat_p, flat_t, data_range=1.0)
    else:
        ssim = torch.zeros((), dtype=lp.dtype, device=lp.device)
    maps = map_loss(pred, target, normal_weight, normal_l2_weight)
    return LossTerms(render + ssim + map_weight * maps, render, ssim, maps)


_COMPILED: dict = {}


def _compiled(key: str, fn: Callable, what: str) -> Callable:
    """``fn`` through ``torch.compile``, shared by every caller in the process under ``key``.

    Inductor needs a working C++ toolchain: if compiling or running the compiled code fails,
    one warning says so and ``fn`` runs eagerly from then on — a run never fails on it.
    """
    if key in _COMPILED:
        return _COMPILED[key]
    compiled = torch.compile(fn, dynamic=False)
    state = {"ok": True}

    @functools.wraps(fn)
    def run(*args, **kwargs):
        if state["ok"]:
            try:
                return compiled(*args, **kwargs)
            except Exception as e:
                warnings.warn(
                    f"torch.compile of the {what} failed ({type(e).__name__}); using eager",
                    stacklevel=2,
                )
                state["ok"] = False
        return fn(*args, **kwargs)

    _COMPILED[key] = run
    return run


def compiled_render() -> RenderFn:
    """:func:`swatch.render.scenes.render_loss_views` through ``torch.compile`` (eager if the
    compiler fails). The kernels are also cached on disk by inductor, so only the first process
    on a machine pays the full compilation (docs/benchmarks.md)."""
    return _compiled("render", render_loss_views, "loss renders")


def make_loss(compile_loss: bool = False, compile_render: bool = False):
    """Return ``svbrdf_loss``, the same with compiled renders, or a compiled copy of the whole
    loss (each falls back to eager if the compiler fails).

    The compiled functions are shared by every caller in the process, so repeated fine-tunes
    (evaluation, demo) pay the compilation once.

    Args:
        compile_loss: compile the whole loss (minutes of compilation per shape on 2 cores).
        compile_render: compile the renders only (ignored when ``compile_loss`` is set).
    """
    if compile_loss:
        return _compiled("loss", svbrdf_loss, "loss")
    if compile_render:
        return functools.partial(svbrdf_loss, render_fn=compiled_render())
    return svbrdf_loss


def rmse(a: torch.Tensor, b: torch.Tensor) -> float:
    return math.sqrt(float(((a - b) ** 2).mean()))
