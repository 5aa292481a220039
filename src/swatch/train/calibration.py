"""Read-out calibration before fine-tuning: match the net's mean maps to the exemplars'.

A pre-trained net's diffuse, roughness and specular read-outs carry the offsets of its synthetic
training data (the shipped ambient prior starts at roughness RMSE ≈ 0.2 on real materials, worse
than a constant). Fine-tuning then spends its first steps, and distorts its features, undoing a
per-channel offset that one forward pass can measure (cf. linear-probe-then-fine-tune, Kumar et
al. 2022). :func:`calibrate_readout_` renders a few exemplar crops as the fine-tune would, and
sets the net's per-channel pre-tanh ``output_shift`` so that the mean prediction of each of the
seven non-normal channels equals the exemplars' mean. Normals are left alone: their mean is flat.
"""

from __future__ import annotations

import torch

from swatch.augment import exemplar_sample
from swatch.images import log_encode
from swatch.maps import Svbrdf
from swatch.render.scenes import render_input

CALIBRATED_CHANNELS = slice(2, 9)  # diffuse (3), roughness, specular (3)


def solve_tanh_offset(
    pre_tanh: torch.Tensor, target_mean: torch.Tensor, iterations: int = 50
) -> torch.Tensor:
    """Per-channel ``b`` with ``mean(tanh(pre_tanh[:, c] + b[c])) = target_mean[c]`` (bisection).

    Args:
        pre_tanh: ``[C, N]`` pre-tanh values of one channel per row.
        target_mean: ``[C]`` wanted means in (−1, 1); clamped to ±0.999.

    Returns:
        ``[C]`` offsets (the mean is increasing in ``b``, so bisection is exact to 2^-50 of 16).
    """
    if pre_tanh.ndim != 2 or target_mean.shape != pre_tanh.shape[:1]:
        raise ValueError(
            f"expected pre_tanh [C, N] and target_mean [C], got {list(pre_tanh.shape)} "
            f"and {list(target_mean.shape)}"
        )
    goal = target_mean.clamp(-0.999, 0.999)
    lo = torch.full_like(goal, -8.0)
    hi = torch.full_like(goal, 8.0)
    for _ in range(iterations):
        mid = (lo + hi) / 2
        above = torch.tanh(pre_tanh + mid[:, None]).mean(1) > goal
        hi = torch.where(above, mid, hi)
        lo = torch.where(above, lo, mid)
    return (lo + hi) / 2


@torch.no_grad()
def calibrate_readout_(
    model: torch.nn.Module,
    exemplars: list[Svbrdf],
    crop_size: int,
    generator: torch.Generator,
    renders: int = 4,
    scale_range: tuple[float, float] = (0.5, 2.0),
) -> torch.Tensor:
    """Set ``model.output_shift`` on the non-normal channels from ``renders`` exemplar crops.

    The crops are drawn like fine-tuning targets (scale and crop, no pair mixing) from
    ``generator``, rendered under the ambient input scene, and predicted in eval mode.

    Returns:
        The ``[7]`` offsets added (diffuse RGB, roughness, specular RGB).
    """
    if renders < 1:
        raise ValueError(f"renders must be ≥ 1, got {renders}")
    was_training = model.training
    model.eval()
    shift = model.output_shift
    pre, goal = [], []
    for _ in range(renders):
        target = exemplar_sample(exemplars, crop_size, generator, True, scale_range, True, 1.0)
        out = model(log_encode(render_input(target, generator)))
        z = torch.atanh(out.clamp(-1 + 1e-6, 1 - 1e-6)) - shift[None, :, None, None]
        pre.append(z[0, CALIBRATED_CHANNELS].flatten(1))
        goal.append(target.to_network()[0, CALIBRATED_CHANNELS].flatten(1))
    b = solve_tanh_offset(torch.cat(pre, 1), torch.cat(goal, 1).mean(1))
    shift[CALIBRATED_CHANNELS] = b
    model.train(was_training)
    return b
