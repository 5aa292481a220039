"""Tests of Perlin masks and pair mixing (swatch.synth.mixing)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from swatch.errors import SwatchError
from swatch.maps import Svbrdf
from swatch.synth.mixing import mix_pair, perlin_mask, random_alpha
from swatch.synth.procedural import generate


def _components(mask: np.ndarray) -> int:
    """Number of 4-connected regions of both values (flood fill, test helper)."""
    h, w = mask.shape
    seen = np.zeros_like(mask, dtype=bool)
    count = 0
    for i in range(h):
        for j in range(w):
            if seen[i, j]:
                continue
            count += 1
            stack = [(i, j)]
            seen[i, j] = True
            while stack:
                y, x = stack.pop()
                for dy, dx in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                    yy, xx = y + dy, x + dx
                    if (
                        0 <= yy < h
                        and 0 <= xx < w
                        and not seen[yy, xx]
                        and mask[yy, xx] == mask[y, x]
                    ):
                        seen[yy, xx] = True
                        stack.append((yy, xx))
    return count


def test_mask_shape_binary_deterministic():
    a = perlin_mask(64, 96, torch.Generator().manual_seed(3))
    b = perlin_mask(64, 96, torch.Generator().manual_seed(3))
    c = perlin_mask(64, 96, torch.Generator().manual_seed(4))
    assert a.shape == (1, 1, 64, 96) and a.dtype == torch.float32
    assert set(torch.unique(a).tolist()) <= {0.0, 1.0}
    assert torch.equal(a, b) and not torch.equal(a, c)


@pytest.mark.parametrize("coverage", [0.1, 0.3, 0.5, 0.8])
def test_mask_coverage(coverage):
    for seed in range(5):
        m = perlin_mask(64, 64, seed, coverage=coverage)
        assert abs(float(m.mean()) - coverage) < 0.01


def test_random_coverage_varies_and_keeps_both_sides():
    cov = [float(perlin_mask(64, 64, s).mean()) for s in range(30)]
    assert min(cov) >= 0.19 and max(cov) <= 0.81
    assert max(cov) - min(cov) > 0.3


def test_mask_is_low_frequency():
    """A few cells give a few large connected regions, not speckle."""
    counts = [
        _components(perlin_mask(64, 64, s, cells=(2, 4)).numpy()[0, 0] > 0.5) for s in range(20)
    ]
    assert max(counts) <= 20 and np.mean(counts) <= 12
    assert np.mean(counts) >= 2
    # boundary length is small: few pixels differ from their right/lower neighbour
    m = perlin_mask(128, 128, 1, cells=(2, 2), coverage=0.5)[0, 0]
    edges = (m[:, 1:] != m[:, :-1]).float().mean() + (m[1:] != m[:-1]).float().mean()
    assert float(edges) < 0.06


def test_more_cells_more_regions():
    few = np.mean(
        [_components(perlin_mask(64, 64, s, cells=(1, 1)).numpy()[0, 0] > 0.5) for s in range(10)]
    )
    many = np.mean(
        [_components(perlin_mask(64, 64, s, cells=(8, 8)).numpy()[0, 0] > 0.5) for s in range(10)]
    )
    assert many > few


def test_not_the_extrapolation_quirk():
    """The original mask had nearly straight boundaries over part of the image; ours keeps
    curvature everywhere: every quadrant of a 4-cell mask has some boundary on average."""
    hits = np.zeros(4)
    for s in range(20):
        m = perlin_mask(64, 64, s, cells=(4, 4), coverage=0.5)[0, 0]
        e = ((m[:, 1:] != m[:, :-1])[:-1] | (m[1:] != m[:-1])[:, :-1]).float()
        q = [e[:32, :32], e[:32, 32:], e[32:, :32], e[32:, 32:]]
        hits += [float(x.sum() > 0) for x in q]
    assert hits.min() >= 10


def test_mask_errors():
    with pytest.raises(SwatchError):
        perlin_mask(0, 10)
    with pytest.raises(SwatchError):
        perlin_mask(10, 10, coverage=1.0)
    with pytest.raises(SwatchError):
        perlin_mask(10, 10, cells=(3, 2))


def test_tileable_mask_wraps():
    m = perlin_mask(64, 64, 2, cells=(3, 3), tileable=True, coverage=0.5)[0, 0]
    seam = float((m[:, 0] != m[:, -1]).float().mean())
    inner = float((m[:, 1:] != m[:, :-1]).float().mean(0).max())
    assert seam <= inner + 1e-6


def test_mix_pair_scalar_and_mask():
    a = generate(1, 32, "stone")
    b = generate(2, 32, "brushed_metal")
    m = mix_pair(a, b, 0.3)
    assert torch.allclose(m.diffuse, 0.3 * a.diffuse + 0.7 * b.diffuse)
    m.validate()
    mask = perlin_mask(32, 32, 0, coverage=0.5)
    hard = mix_pair(a, b, mask)
    on = mask[0, 0] > 0.5
    assert torch.allclose(hard.diffuse[0][:, on], a.diffuse[0][:, on])
    assert torch.allclose(hard.roughness[0][:, ~on], b.roughness[0][:, ~on])
    assert torch.allclose(hard.normal[0][:, on], a.normal[0][:, on], atol=1e-5)


def test_mix_pair_normals_in_slope_space():
    a = Svbrdf.constant(1, 4, 4)
    b = Svbrdf.constant(1, 4, 4)
    a.normal = torch.nn.functional.normalize(
        torch.tensor([1.0, 0, 1]).view(1, 3, 1, 1).expand(1, 3, 4, 4), dim=1
    )
    m = mix_pair(a, b, 0.5)
    # slope 1 and slope 0 average to slope 0.5 (not the bisector of the unit vectors)
    assert torch.allclose(m.normal[0, 0] / m.normal[0, 2], torch.full((4, 4), 0.5), atol=1e-5)


def test_mix_pair_errors():
    a = Svbrdf.constant(1, 4, 4)
    with pytest.raises(SwatchError):
        mix_pair(a, Svbrdf.constant(1, 5, 4), 0.5)
    with pytest.raises(SwatchError):
        mix_pair(a, a, 1.5)
    with pytest.raises(SwatchError):
        mix_pair(a, a, torch.ones(1, 3, 4, 4))


def test_random_alpha_range():
    g = torch.Generator().manual_seed(0)
    values = [random_alpha(g) for _ in range(200)]
    assert min(values) >= 0.1 and max(values) <= 0.9
    assert max(values) - min(values) > 0.6
