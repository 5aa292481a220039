"""Random photo lightings (swatch.render.photo_lighting)."""

from __future__ import annotations

import pytest
import torch

from swatch.maps import Svbrdf
from swatch.render.lights import PointLight
from swatch.render.photo_lighting import (
    PhotoLightingConfig,
    render_photo_lighting,
    temperature_rgb,
)
from swatch.render.scenes import INPUT_LIGHT_DISTANCE, INPUT_LIGHT_INTENSITY, render_point_light
from swatch.synth.procedural import generate


def _flat(value: float = 0.5, size: int = 16) -> Svbrdf:
    normal = torch.zeros(1, 3, size, size)
    normal[:, 2] = 1
    full = torch.full((1, 3, size, size), value)
    return Svbrdf(normal, full, torch.full((1, 1, size, size), 0.6), torch.full_like(full, 0.04))


def test_temperature_rgb_is_white_at_6500_and_warm_to_cool():
    rgb = temperature_rgb(torch.tensor([2700.0, 6500.0, 9000.0]))
    assert torch.allclose(rgb[1], torch.ones(3), atol=1e-5)
    warm, cool = rgb[0], rgb[2]
    assert warm[0] > warm[1] > warm[2] and cool[2] > cool[1] > cool[0]
    luminance = rgb @ torch.tensor([0.2126, 0.7152, 0.0722])
    assert torch.allclose(luminance, torch.ones(3), atol=1e-5)


def test_the_degenerate_range_is_the_input_scenes_overhead_light():
    # One white light straight overhead at the input scene's distance, no sky, no gradient, no
    # exposure change: exactly the input scene's point light without its sky-dome term.
    cfg = PhotoLightingConfig(
        max_lights=1,
        max_polar_degrees=0,
        distance_range=(INPUT_LIGHT_DISTANCE, INPUT_LIGHT_DISTANCE),
        sky_range=(0, 0),
        gradient=0,
        temperature_range=(6500, 6500),
        exposure_ev=0,
    )
    m = generate(3, 32)
    got = render_photo_lighting(m, torch.Generator().manual_seed(0), cfg, noise=False, bits=None)
    light = PointLight(
        torch.tensor([[[0.0, 0.0, INPUT_LIGHT_DISTANCE]]]),
        torch.full((1, 1, 1), INPUT_LIGHT_INTENSITY),
    )
    want = render_point_light(m, light)[:, 0].clamp(0, 1)
    assert torch.allclose(got, want, atol=1e-5)


def test_draws_vary_with_the_seed_and_repeat_with_it():
    m = generate(5, 32)
    a = render_photo_lighting(m, torch.Generator().manual_seed(1))
    b = render_photo_lighting(m, torch.Generator().manual_seed(1))
    c = render_photo_lighting(m, torch.Generator().manual_seed(2))
    assert a.shape == (1, 3, 32, 32) and torch.equal(a, b) and not torch.equal(a, c)
    assert float(a.min()) >= 0 and float(a.max()) <= 1


def test_lightings_span_colour_and_exposure():
    m = _flat()
    means = torch.stack(
        [
            render_photo_lighting(m, torch.Generator().manual_seed(s), noise=False, bits=None).mean(
                (0, 2, 3)
            )
            for s in range(40)
        ]
    )
    chroma = means[:, 0] / means[:, 2]
    assert float(chroma.max()) > 1.3 and float(chroma.min()) < 0.9  # warm and cool photos
    level = means.mean(1)
    assert float(level.max() / level.min()) > 2  # exposures more than a stop apart


def test_a_gradient_lights_one_side_more():
    cfg = PhotoLightingConfig(
        max_lights=1, max_polar_degrees=0, sky_range=(0, 0), gradient=0.9, exposure_ev=0
    )
    m = _flat(size=64)
    ratios = []
    for s in range(8):
        img = render_photo_lighting(
            m, torch.Generator().manual_seed(s), cfg, noise=False, bits=None
        )
        left, right = img[..., :8].mean(), img[..., -8:].mean()
        top, bottom = img[..., :8, :].mean(), img[..., -8:, :].mean()
        ratios.append(max(left / right, right / left, top / bottom, bottom / top))
    assert max(float(r) for r in ratios) > 1.2


def test_batch_elements_get_their_own_lighting():
    m = _flat()
    pair = Svbrdf(*(torch.cat([t, t]) for t in (m.normal, m.diffuse, m.roughness, m.specular)))
    img = render_photo_lighting(pair, torch.Generator().manual_seed(0), noise=False, bits=None)
    assert img.shape == (2, 3, 16, 16) and not torch.allclose(img[0], img[1])


@pytest.mark.parametrize(
    "bad",
    [
        {"max_lights": 0},
        {"max_polar_degrees": 90},
        {"distance_range": (2.0, 1.0)},
        {"sky_range": (-0.1, 0.2)},
        {"gradient": 1.0},
        {"temperature_range": (500.0, 6500.0)},
        {"exposure_ev": -1},
    ],
)
def test_bad_ranges_name_the_parameter(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        PhotoLightingConfig(**bad)
