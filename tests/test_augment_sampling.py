"""The fine-tuning targets of :func:`swatch.augment.exemplar_sample` (Deschaintre et al. 2020, §3.4).

``tests/test_augment.py`` checks the single transforms; here, what a fine-tuning step draws:
pieces of two *different* exemplars switched by a binary low-frequency mask of varying
coverage, each piece rotated and mirrored with its normal vectors; one exemplar only scaled and
cropped;
``augment=False`` (``--no-augment``) a plain crop of one exemplar.

Two constant exemplars make every pixel's origin readable: A has diffuse 0.2 and a normal tilted
towards +x, B diffuse 0.8 and a flat normal.
"""

from __future__ import annotations

import pytest
import torch

from swatch.augment import exemplar_sample
from swatch.maps import Svbrdf

SIZE = 32
TILT = (0.6, 0.0, 0.8)


def _constant(diffuse: float, normal: tuple[float, float, float], side: int = 64) -> Svbrdf:
    m = Svbrdf.constant(1, side, side, diffuse=diffuse, roughness=0.5)
    m.normal = torch.tensor(normal).view(1, 3, 1, 1).expand(1, 3, side, side).clone()
    return m


@pytest.fixture(scope="module")
def pair() -> list[Svbrdf]:
    return [_constant(0.2, TILT), _constant(0.8, (0.0, 0.0, 1.0))]


def _draws(exemplars, n=40, seed=0, **kw) -> list[Svbrdf]:
    g = torch.Generator().manual_seed(seed)
    return [exemplar_sample(exemplars, SIZE, g, **kw) for _ in range(n)]


def _from_a(s: Svbrdf) -> torch.Tensor:
    """Per-pixel: does the pixel come from exemplar A? (asserts it comes from A or B)."""
    d = s.diffuse[0, 0]
    a, b = (d - 0.2).abs() < 1e-5, (d - 0.8).abs() < 1e-5
    assert bool((a | b).all()), "a pixel is a blend, not a switch between the two exemplars"
    return a


def test_pairs_are_switched_by_a_varying_binary_mask(pair):
    fractions = {round(float(_from_a(s).float().mean()), 2) for s in _draws(pair)}
    mixed = [f for f in fractions if 0 < f < 1]
    assert len(mixed) >= 5  # most steps mix, with a coverage that varies from step to step


def test_normals_turn_with_their_piece(pair):
    directions = set()
    for s in _draws(pair):
        a = _from_a(s)
        n = s.normal[0]
        flat = torch.tensor([0.0, 0.0, 1.0]).view(3, 1)
        assert torch.allclose(n[:, ~a], flat.expand(3, int((~a).sum())), atol=1e-5)  # B: flat
        if a.any():
            na = n[:, a]
            assert torch.allclose(na[2], torch.full_like(na[2], TILT[2]), atol=1e-5)
            xy = na[:2].mean(1)
            # A's tilt is turned by a multiple of 90° and maybe mirrored: (±0.6, 0) or (0, ±0.6)
            assert torch.allclose(xy.abs().max(), torch.tensor(0.6), atol=1e-5)
            assert torch.allclose(xy.abs().min(), torch.tensor(0.0), atol=1e-5)
            directions.add(tuple(round(float(v), 1) for v in xy))
    assert len(directions) >= 3  # rotations and flips act on the vectors, not only the pixels


def test_one_exemplar_is_only_scaled_and_cropped(pair):
    # Paper §3.4: "when only one exemplar is provided, we only augment it with scaling and
    # cropping" — never mixed, never rotated or mirrored (A's tilt keeps pointing to +x).
    for s in _draws(pair[:1], n=15):
        assert bool(_from_a(s).all())
        xy = s.normal[0, :2].mean((1, 2))
        assert torch.allclose(xy, torch.tensor(TILT[:2]), atol=1e-5)


def test_no_augment_is_a_plain_crop_of_one_exemplar(pair):
    for s in _draws(pair, n=20, augment=False):
        a = _from_a(s)
        assert bool(a.all()) or bool((~a).all())  # never mixed
        if a.all():  # never rotated or mirrored
            expected = torch.tensor(TILT).view(1, 3, 1, 1).expand_as(s.normal)
            assert torch.allclose(s.normal, expected, atol=1e-6)
    g = torch.Generator().manual_seed(0)
    textured = Svbrdf.constant(1, 40, 40)
    textured.diffuse = torch.rand(1, 3, 40, 40, generator=g)
    for _ in range(5):
        s = exemplar_sample([textured], SIZE, g, augment=False)
        crops = [
            textured.diffuse[..., y : y + SIZE, x : x + SIZE]
            for y in range(40 - SIZE + 1)
            for x in range(40 - SIZE + 1)
        ]
        assert any(torch.equal(s.diffuse, c) for c in crops)  # pixels as they are, unscaled


def test_same_generator_seed_same_targets(pair):
    a, b = _draws(pair, n=5, seed=7), _draws(pair, n=5, seed=7)
    assert all(
        torch.equal(x.diffuse, y.diffuse) and torch.equal(x.normal, y.normal)
        for x, y in zip(a, b, strict=True)
    )
    c = _draws(pair, n=5, seed=8)
    assert any(not torch.equal(x.diffuse, y.diffuse) for x, y in zip(a, c, strict=True))
