"""Unseen photo lightings (swatch.eval.lightings)."""

from __future__ import annotations

import pytest
import torch

from swatch.eval.lightings import UNSEEN_LIGHTINGS, render_unseen
from swatch.maps import Svbrdf
from swatch.synth.procedural import generate


def _flat(size: int = 32) -> Svbrdf:
    normal = torch.zeros(1, 3, size, size)
    normal[:, 2] = 1
    full = torch.full((1, 3, size, size), 0.5)
    return Svbrdf(normal, full, torch.full((1, 1, size, size), 0.7), torch.full_like(full, 0.04))


@pytest.mark.parametrize("name", UNSEEN_LIGHTINGS)
def test_unseen_lightings_are_seeded_photos(name):
    m = generate(4, 32)
    a = render_unseen(name, m, torch.Generator().manual_seed(0))
    b = render_unseen(name, m, torch.Generator().manual_seed(0))
    assert a.shape == (1, 3, 32, 32) and torch.equal(a, b)
    assert 0.02 < float(a.mean()) < 0.8 and float(a.max()) <= 1


def test_raking_light_is_warm_and_overcast_falls_off_downwards():
    flat = _flat()
    raking = render_unseen("raking", flat, torch.Generator().manual_seed(0)).mean((0, 2, 3))
    assert float(raking[0]) > 1.2 * float(raking[2])  # a tungsten lamp
    overcast = render_unseen("overcast", flat, torch.Generator().manual_seed(0))
    assert float(overcast[..., :4, :].mean()) > 1.2 * float(overcast[..., -4:, :].mean())


def test_unknown_lighting_names_the_choices():
    with pytest.raises(ValueError, match="raking"):
        render_unseen("studio", _flat(), torch.Generator())
