"""examples/experiments/region_assignment.py: the assignment by map statistics."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
import torch

from swatch.maps import Svbrdf
from swatch.regions.assignment import area_fractions, vote_assignment

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "examples"))
from experiments.region_assignment import assign, combined_assignment, map_shares  # noqa: E402

pytestmark = pytest.mark.usefixtures("single_thread")


def _material(rough: float, spec: float, h: int, w: int, seed: int) -> Svbrdf:
    g = torch.Generator().manual_seed(seed)
    m = Svbrdf.constant(1, h, w)
    m.diffuse[:] = 0.4
    m.roughness = (rough + 0.03 * torch.randn(1, 1, h, w, generator=g)).clamp(0, 1)
    m.specular = (spec + 0.01 * torch.randn(1, 1, h, w, generator=g)).clamp(0, 1).expand(1, 3, h, w)
    return m


def _two_halves() -> tuple[Svbrdf, Svbrdf, Svbrdf, torch.Tensor]:
    glossy, rough = _material(0.2, 0.5, 48, 64, 2), _material(0.75, 0.04, 48, 64, 3)
    truth = torch.zeros(1, 1, 48, 64, dtype=torch.long)
    truth[..., 24:] = 1
    result = glossy.clone()
    for name in ("roughness", "specular"):
        getattr(result, name)[..., 24:] = getattr(rough, name)[..., 24:]
    return result, glossy, rough, truth


def test_assignment_finds_which_material_is_where():
    result, glossy, rough, truth = _two_halves()
    idx, conf = assign(result, [glossy, rough])
    assert float((idx == truth).float().mean()) > 0.95
    assert float(conf.min()) >= 0.5 and float(conf[..., :, :16].mean()) > 0.9
    # It can fail: the exemplars given the other way round give the other answer.
    swapped, _ = assign(result, [rough, glossy])
    assert float((swapped == truth).float().mean()) < 0.05
    one, c1 = assign(result, [glossy])
    assert int(one.max()) == 0 and float(c1.min()) == 1.0
    assert area_fractions(idx, 2) == pytest.approx([0.375, 0.625], abs=0.03)


def test_combined_opinions_multiply():
    result, glossy, rough, truth = _two_halves()
    shares = map_shares(result, [glossy, rough])
    assert shares.shape == (1, 2, 48, 64)
    assert torch.allclose(shares.sum(1), torch.ones(1, 48, 64), atol=1e-5)
    undecided = torch.full_like(shares, 0.5)
    idx, _ = combined_assignment([shares, undecided], (48, 64))
    assert torch.equal(idx, assign(result, [glossy, rough])[0])
    # Opinions multiply: a surer second one turns a weak first one, at the size asked for.
    weak = torch.tensor([0.6, 0.4]).view(1, 2, 1, 1).expand(1, 2, 2, 3)
    sure = torch.tensor([0.3, 0.7]).view(1, 2, 1, 1).expand(1, 2, 2, 3)
    turned, conf = combined_assignment([weak, sure], (4, 6))
    assert turned.shape == (1, 1, 4, 6) and int(turned.min()) == 1
    assert float(conf.mean()) == pytest.approx(0.28 / 0.46, abs=1e-5)
    kept, _ = combined_assignment([weak, torch.full_like(weak, 0.5)], (2, 3))
    assert int(kept.max()) == 0
    # The vote of swatch agrees with the statistics on this clean case.
    voted, _ = vote_assignment(truth, 2, window=0.05)
    assert float((voted == idx).float().mean()) > 0.95
