"""Material mixing: low-frequency Perlin masks and pair blending (docs/design.md §5.2, §6.3).

* Pre-training blends pairs of materials with one α ~ U[0.1, 0.9] per pair, as the authors'
  code does, normals in slope space (:func:`swatch.maps.mix`; docs/design.md §5.2).
* Fine-tuning switches between two exemplars with a *binary* mask made by thresholding a real
  low-frequency Perlin noise — a few lattice cells spanning the image, a random coverage. The
  original code multiplied the lattice coordinates by 3 and extrapolated a single cell
  (values up to ±1e6, nearly straight boundaries in part of the image); we do what the paper
  describes instead.
"""

from __future__ import annotations

import numpy as np
import torch

from swatch.errors import SwatchError
from swatch.maps import Svbrdf, mix
from swatch.shapes import check_shape
from swatch.synth.noise import perlin

__all__ = ["mix_pair", "perlin_mask", "random_alpha"]


def _numpy_rng(
    generator: torch.Generator | np.random.Generator | int | None,
) -> np.random.Generator:
    """A numpy generator drawn from (and advancing) a torch generator, or wrapping a seed."""
    if isinstance(generator, np.random.Generator):
        return generator
    if generator is None or isinstance(generator, int):
        return np.random.default_rng(generator)
    seed = int(torch.randint(0, 2**62, (1,), generator=generator))
    return np.random.default_rng(seed)


def perlin_mask(
    height: int,
    width: int,
    generator: torch.Generator | np.random.Generator | int | None = None,
    cells: tuple[int, int] = (2, 4),
    coverage: float | None = None,
    tileable: bool = False,
) -> torch.Tensor:
    """A binary low-frequency mask ``[1, 1, H, W]`` (float 0/1) from thresholded Perlin noise.

    The lattice has ``k`` cells across the longer side, ``k`` drawn uniformly from the inclusive
    range ``cells``; the shorter side gets proportionally fewer (at least one). The threshold is
    the noise quantile that gives the requested coverage (fraction of ones), so coverage is
    exact up to ties.

    Args:
        height, width: mask size.
        generator: torch or numpy generator, or an integer seed; ``None`` is nondeterministic.
        cells: inclusive range of lattice cells across the longer side.
        coverage: fraction of ones in (0, 1); ``None`` draws it from U[0.2, 0.8].
        tileable: periodic mask.

    Returns:
        ``[1, 1, H, W]`` float32 tensor of zeros and ones.

    Example:
        >>> m = perlin_mask(64, 64, 0, coverage=0.25)
        >>> abs(float(m.mean()) - 0.25) < 0.02
        True
    """
    if height < 1 or width < 1:
        raise SwatchError(f"mask size must be positive, got {width}x{height}")
    lo, hi = int(cells[0]), int(cells[1])
    if lo < 1 or hi < lo:
        raise SwatchError(f"cells must be an increasing pair of positive integers, got {cells}")
    if coverage is not None and not 0.0 < coverage < 1.0:
        raise SwatchError(f"coverage must lie strictly between 0 and 1, got {coverage}")
    rng = _numpy_rng(generator)
    k = int(rng.integers(lo, hi + 1))
    longest = max(height, width)
    cy = max(1, round(k * height / longest))
    cx = max(1, round(k * width / longest))
    if coverage is None:
        coverage = float(rng.uniform(0.2, 0.8))
    noise = perlin(rng, height, width, (cy, cx), tileable=tileable)
    flat = noise.flatten()
    n_on = int(round(coverage * flat.numel()))
    n_on = min(max(n_on, 1), flat.numel() - 1) if flat.numel() > 1 else n_on
    if n_on <= 0:
        return torch.zeros(1, 1, height, width)
    # Threshold at the (1 − coverage) quantile: the n_on largest values become 1.
    level = torch.kthvalue(flat, flat.numel() - n_on + 1).values
    return (noise >= level).float().view(1, 1, height, width)


def random_alpha(
    generator: torch.Generator | None = None, low: float = 0.1, high: float = 0.9
) -> float:
    """The pre-training mixing weight α ~ U[low, high] (the authors' code: U[0.1, 0.9])."""
    return float(torch.empty(()).uniform_(low, high, generator=generator))


def mix_pair(a: Svbrdf, b: Svbrdf, alpha: float | torch.Tensor) -> Svbrdf:
    """Blend two materials: ``alpha`` of ``a`` and ``1 − alpha`` of ``b``.

    ``alpha`` is a scalar (pre-training α), a per-sample ``[B, 1, 1, 1]`` tensor, or a mask
    ``[B or 1, 1, H, W]`` (fine-tuning). Normals are mixed in slope space (docs/design.md §5.2).

    Example:
        >>> a = Svbrdf.constant(1, 4, 4, diffuse=0.2)
        >>> b = Svbrdf.constant(1, 4, 4, diffuse=0.6)
        >>> round(float(mix_pair(a, b, 0.25).diffuse.mean()), 3)
        0.5
    """
    if (a.batch, a.height, a.width) != (b.batch, b.height, b.width):
        raise SwatchError(
            f"cannot mix materials of different shapes: {a.batch}x{a.width}x{a.height} and "
            f"{b.batch}x{b.width}x{b.height} — crop or resize them to one size first"
        )
    if isinstance(alpha, torch.Tensor):
        check_shape(alpha, "B,1,H,W", name="alpha")
        alpha = alpha.to(a.device, a.dtype)
    elif not 0.0 <= float(alpha) <= 1.0:
        raise SwatchError(f"alpha must lie in [0, 1], got {alpha}")
    return mix(a, b, alpha)
