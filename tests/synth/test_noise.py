"""Tests of the noise primitives (swatch.synth.noise)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from swatch.synth.noise import good_fft_size, perlin, spectral_noise, worley


def rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


def _seam_ratio(x: torch.Tensor) -> float:
    """Jump across the right/left wrap relative to the mean jump between neighbours."""
    inner = (x[..., :, 1:] - x[..., :, :-1]).abs().mean()
    seam = (x[..., :, 0] - x[..., :, -1]).abs().mean()
    return float(seam / inner)


def test_good_fft_size():
    assert good_fft_size(1) == 1
    assert good_fft_size(7) == 8
    assert good_fft_size(97) == 100
    assert good_fft_size(256) == 256
    with pytest.raises(ValueError):
        good_fft_size(0)


def test_spectral_noise_shape_stats_determinism():
    a = spectral_noise(rng(1), 40, 70, count=3)
    assert a.shape == (3, 40, 70)
    assert torch.allclose(a.mean(dim=(1, 2)), torch.zeros(3), atol=1e-5)
    assert torch.allclose(a.std(dim=(1, 2)), torch.ones(3), atol=1e-4)
    assert torch.equal(a, spectral_noise(rng(1), 40, 70, count=3))
    assert not torch.equal(a, spectral_noise(rng(2), 40, 70, count=3))


def test_spectral_noise_tileable():
    t = spectral_noise(rng(0), 64, 64, beta=4.0, tileable=True)[0]
    p = spectral_noise(rng(0), 64, 64, beta=4.0, tileable=False)[0]
    assert _seam_ratio(t) < 2.0
    assert _seam_ratio(p) > 3 * _seam_ratio(t)


def test_spectral_noise_smoothness_follows_beta():
    smooth = spectral_noise(rng(0), 64, 64, beta=4.0)[0]
    rough = spectral_noise(rng(0), 64, 64, beta=0.5)[0]
    d = lambda x: float((x[:, 1:] - x[:, :-1]).abs().mean())  # noqa: E731
    assert d(smooth) < 0.5 * d(rough)


def test_spectral_noise_anisotropy():
    n = spectral_noise(rng(0), 64, 64, beta=1.5, f_low=2, anisotropy=30, angle=0.0)[0]
    along = float((n[:, 1:] - n[:, :-1]).abs().mean())  # along columns (x): streak direction
    across = float((n[1:] - n[:-1]).abs().mean())
    assert along < 0.3 * across


def test_worley_properties():
    f1, f2, cell, n = worley(rng(0), 48, 48, 6, jitter=1.0)
    assert f1.shape == (48, 48) and (f2 >= f1).all() and (f1 >= 0).all()
    assert float(f1.max()) < 1.5  # a feature point in every cell: bounded distance
    assert int(cell.max()) < n and int(cell.min()) >= 0
    ids = torch.unique(cell)
    assert 20 <= len(ids) <= 60  # about 36 cells visible
    # regular grid: cell centres at distance 0 from pixel (0.5+k)/6 of the tile
    g1, _, _, _ = worley(rng(0), 60, 60, 6, jitter=0.0)
    assert float(g1.min()) < 0.1


def test_worley_tileable():
    f1, _, cell, _ = worley(rng(3), 64, 64, 5, tileable=True)
    p1, _, _, _ = worley(rng(3), 64, 64, 5.3, tileable=False)
    assert _seam_ratio(f1) < 2.0
    assert torch.equal(cell[:, 0], cell[:, -1]) or (cell[:, 0] == cell[:, -1]).float().mean() > 0.6
    assert _seam_ratio(p1) > _seam_ratio(f1)


def test_perlin_range_and_lattice_zeros():
    n = perlin(rng(0), 64, 64, (2, 2))
    assert n.shape == (64, 64)
    assert float(n.abs().max()) <= 1.5
    # gradient noise is zero on the lattice nodes (the node at the image centre)
    n = perlin(rng(0), 65, 65, (2, 2))
    assert abs(float(n[32, 32])) < 0.1
    with pytest.raises(ValueError):
        perlin(rng(0), 8, 8, (0, 1))
