import math

import pytest
import torch

from swatch.eval.baselines import mean_material
from swatch.eval.metrics import all_metrics, map_rmse
from swatch.maps import Svbrdf
from swatch.synth.procedural import generate


def test_identical_maps_have_zero_error():
    m = generate(1, size=64)
    out = all_metrics(m, m)
    for k in ("normal", "diffuse", "roughness", "specular", "render_rmse"):
        assert out[k] == pytest.approx(0.0, abs=1e-7)
    assert out["render_ssim"] == pytest.approx(1.0, abs=1e-5)


def test_hand_computed_rmse():
    a = Svbrdf.constant(1, 4, 4, diffuse=0.5, roughness=0.2)
    b = Svbrdf.constant(1, 4, 4, diffuse=0.5, roughness=0.2)
    b.diffuse[0, 0, 0, 0] = 0.9  # one of 48 values off by 0.4
    b.roughness[0, 0, :2, :] = 0.5  # 8 of 16 values off by 0.3
    r = map_rmse(b, a)
    assert r["diffuse"] == pytest.approx(math.sqrt(0.4**2 / 48), rel=1e-6)
    assert r["roughness"] == pytest.approx(math.sqrt(8 * 0.3**2 / 16), rel=1e-6)
    assert r["normal"] == 0.0


def test_mean_material_is_the_exemplars_average_everywhere():
    m = generate(5, size=64)
    mean = mean_material([m], 32, 48)
    assert (mean.height, mean.width) == (32, 48)
    assert torch.allclose(mean.diffuse[0, :, 0, 0], m.diffuse.mean((0, 2, 3)), atol=1e-6)
    assert torch.allclose(mean.diffuse[0, :, 31, 47], m.diffuse.mean((0, 2, 3)), atol=1e-6)
