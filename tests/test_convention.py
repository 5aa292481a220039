"""The normal-convention test: integrable relief reads one way only; the rules around it."""

from __future__ import annotations

import math

import pytest
import torch

from swatch.convention import (
    ConventionConfig,
    NormalConventionScore,
    check_convention,
    choose_convention,
    curl_fractions,
    detect_normal_convention,
    normal_convention_score,
)
from swatch.errors import SwatchError

pytestmark = pytest.mark.usefixtures("single_thread")


def _encode(nx: torch.Tensor, ny: torch.Tensor) -> torch.Tensor:
    n = torch.stack([nx, ny, torch.ones_like(nx)])[None]
    return (n / n.norm(dim=1, keepdim=True) + 1) / 2


def _gl_from_height(h: torch.Tensor) -> torch.Tensor:
    """OpenGL normals of a height field (rows grow downwards, +Y up): n ∝ (−∂h/∂col, ∂h/∂row, 1)."""
    d_row, d_col = torch.gradient(h)
    return _encode(-d_col, d_row)


def _flip(encoded: torch.Tensor) -> torch.Tensor:
    out = encoded.clone()
    out[:, 1] = 1 - out[:, 1]
    return out


def _bumps(h: int = 96, w: int = 128, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    noise = torch.randn(1, 1, h, w, generator=g)
    smooth = torch.nn.functional.avg_pool2d(noise, 7, 1, 3, count_include_pad=False)
    return 40 * smooth[0, 0]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_opengl_relief_scores_high_and_its_flip_low(seed):
    enc = _gl_from_height(_bumps(seed=seed))
    score = float(normal_convention_score(enc)[0])
    assert score > 0.8
    # Flipping green swaps the two readings: the score changes sign exactly.
    assert float(normal_convention_score(_flip(enc))[0]) == pytest.approx(-score, abs=1e-9)
    ev = detect_normal_convention(_flip(enc))
    assert ev.convention == "dx" and not ev.weak and ev.curl_gl > ev.curl_dx


def test_separable_relief_and_noise_are_weak_evidence():
    y, x = torch.meshgrid(torch.arange(128.0), torch.arange(128.0), indexing="ij")
    grooves = 3 * torch.sin(x / 7) + 2 * torch.cos(y / 11)  # h = f(col) + g(row)
    assert detect_normal_convention(_gl_from_height(grooves)).weak
    g = torch.Generator().manual_seed(0)
    noise = _encode(*(0.3 * torch.randn(2, 256, 256, generator=g)))
    ev = detect_normal_convention(noise)
    assert ev.weak and abs(ev.score) < 0.03
    flat = torch.full((1, 3, 32, 32), 0.5)
    flat[:, 2] = 1.0
    assert float(normal_convention_score(flat)[0]) == 0.0


def test_batches_large_maps_and_module_form():
    a = _gl_from_height(_bumps(seed=3))
    b = _flip(_gl_from_height(_bumps(seed=4)))
    batch = torch.cat([a, b])
    scores = normal_convention_score(batch)
    assert scores.shape == (2,) and scores[0] > 0.5 and scores[1] < -0.5
    torch.testing.assert_close(NormalConventionScore()(batch), scores)
    gl, dx = curl_fractions(batch)
    assert bool(((gl >= 0) & (gl <= 1) & (dx >= 0) & (dx <= 1)).all())
    # A map above max_side is averaged down first and reads the same way.
    big = torch.nn.functional.interpolate(a, scale_factor=4, mode="bilinear")
    assert float(normal_convention_score(big, max_side=128)[0]) > 0.5


def test_shape_and_config_errors():
    with pytest.raises(SwatchError, match=r"\[B, 3, H, W\]"):
        normal_convention_score(torch.zeros(3, 8, 8))
    with pytest.raises(SwatchError, match="at least 4x4"):
        normal_convention_score(torch.zeros(1, 3, 2, 8))
    with pytest.raises(SwatchError, match="one map"):
        detect_normal_convention(torch.rand(2, 3, 8, 8))
    with pytest.raises(SwatchError, match="weak_below"):
        ConventionConfig(weak_below=0.5, disagree_above=0.2).check()
    with pytest.raises(SwatchError, match="min_period_px"):
        ConventionConfig(min_period_px=math.nan).check()
    with pytest.raises(SwatchError, match="normal_convention must be 'auto', 'gl' or 'dx'"):
        check_convention("opengl")
    assert check_convention("DX") == "dx"


def test_choice_order_requested_stated_measured_default():
    gl = _gl_from_height(_bumps())
    measured = choose_convention(gl, "n.png")
    assert not measured.directx and measured.text.startswith("OpenGL (detected, score +")
    assert not measured.warnings
    dx = choose_convention(_flip(gl), "n.png")
    assert dx.directx and dx.text.startswith("DirectX (green flipped; detected")
    # A statement wins over the measurement, but a strong contradiction is warned about.
    stated = choose_convention(_flip(gl), "n_gl.png", stated="gl", stated_by="file name")
    assert (
        not stated.directx
        and "file name says OpenGL but the map measures DirectX" in (stated.warnings[0])
    )
    asked = choose_convention(gl, "n.png", requested="dx", stated="gl")
    assert asked.directx and "as asked" in asked.text and asked.warnings
    # Weak evidence: OpenGL, with a warning that names the override.
    y, x = torch.meshgrid(torch.arange(64.0), torch.arange(64.0), indexing="ij")
    weak = choose_convention(_gl_from_height(3 * torch.sin(x / 5)), "Wall_Normal.jpg")
    assert not weak.directx and "weak evidence" in weak.text
    assert "normal_convention='dx'" in weak.warnings[0] and "Wall_Normal.jpg" in weak.warnings[0]
    tiny = choose_convention(torch.rand(1, 3, 2, 2), "t.png")
    assert tiny.evidence is None and tiny.warnings
