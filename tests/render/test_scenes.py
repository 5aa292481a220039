"""Tests for :mod:`swatch.render.scenes` and the sensor's colour transforms (docs/design.md §3).

Golden images are not stored files: each is computed in the test from the closed form of the
scene (by hand, or per pixel with the independent numpy Cook-Torrance below, written from
docs/design.md §3), so an expected image can never drift with the code it checks.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from swatch.color import linear_to_srgb, quantize, srgb_to_linear
from swatch.maps import Svbrdf
from swatch.render.geometry import CAMERA_DISTANCE, crop_window, plane_grid
from swatch.render.lights import PointLight
from swatch.render.scenes import (
    FLASH_INTENSITY,
    INPUT_LIGHT_DISTANCE,
    LOSS_LIGHT_INTENSITY,
    SKY_DOME_FACTOR,
    LossViews,
    render_flash_input,
    render_input,
    render_loss_views,
    render_point_light,
    sample_input_light,
    sample_loss_views,
    sensor,
)

F64 = torch.float64


# --------------------------------------------------------------------------- helpers
def numpy_grid(h: int, w: int) -> np.ndarray:
    """Pixel centres [3, H, W] (docs/design.md §3.1): x = linspace(−1,1)[j],
    y = −linspace(−1,1)[i]."""
    y, x = np.meshgrid(-np.linspace(-1, 1, h), np.linspace(-1, 1, w), indexing="ij")
    return np.stack([x, y, np.zeros_like(x)])


def unit(v: np.ndarray, axis: int = 0) -> np.ndarray:
    return v / np.linalg.norm(v, axis=axis, keepdims=True)


def numpy_cook_torrance(n, rd, rs, r, wi, wo) -> np.ndarray:
    """f(wi, wo) on [3, H, W] arrays: GGX D (α = r²), Smith–Schlick G' (k = α/2, floors 1e-3),
    Schlick F, f_d = ρd(1−ρs)/π. Written from the formulas, not from the code under test."""

    def dot(a, b):
        return np.maximum((a * b).sum(0), 0.0)

    h = unit(wi + wo)
    nl, nv, nh, vh = dot(n, wi), dot(n, wo), dot(n, h), dot(wo, h)
    a = np.maximum(r, 1e-3) ** 2
    d = a**2 / (math.pi * (nh**2 * (a**2 - 1) + 1) ** 2)
    f = rs + (1 - rs) * (1 - vh) ** 5
    k = a / 2
    g = 1 / np.maximum(nl * (1 - k) + k, 1e-3) / np.maximum(nv * (1 - k) + k, 1e-3)
    return rd * (1 - rs) / math.pi + f * d * g / 4, nl


def to_svbrdf(n, rd, rs, r) -> Svbrdf:
    """numpy [C, H, W] maps → a float64 batch of one."""
    t = [torch.as_tensor(np.ascontiguousarray(x), dtype=F64).unsqueeze(0) for x in (n, rd, r, rs)]
    return Svbrdf(t[0], t[1], t[2], t[3]).validate()


def patterned_maps(h: int = 16, w: int = 16):
    """Spatially varying maps (checker normals, ramps) so a transposed or flipped frame fails."""
    i, j = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
    checker = ((i // 4 + j // 4) % 2).astype(float)
    n = np.stack([0.35 * checker - 0.2 * (1 - checker), 0.25 * (1 - checker), np.ones((h, w))])
    n = unit(n)
    rd = np.stack([0.2 + 0.6 * j / (w - 1), 0.5 * np.ones((h, w)), 0.8 - 0.5 * i / (h - 1)])
    rs = np.stack([0.04 + 0.3 * i / (h - 1)] * 3) * np.array([1.0, 0.9, 0.8])[:, None, None]
    r = (0.3 + 0.6 * (i + j) / (h + w - 2))[None]
    return n, rd, rs, r


def random_svbrdf(
    b: int, h: int, w: int, gen: torch.Generator, dtype=torch.float32, extreme=False
) -> Svbrdf:
    """Random valid maps; ``extreme`` reaches roughness 0 and 1, albedos 0 and 1, 80° normals."""
    slope = 5.6 if extreme else 1.0
    xy = (torch.rand(b, 2, h, w, generator=gen, dtype=dtype) * 2 - 1) * slope
    normal = torch.nn.functional.normalize(
        torch.cat([xy, torch.ones(b, 1, h, w, dtype=dtype)], 1), dim=1
    )
    maps = [torch.rand(b, c, h, w, generator=gen, dtype=dtype) for c in (3, 1, 3)]
    if extreme:
        maps = [
            torch.where(m < 0.2, torch.zeros_like(m), torch.where(m > 0.8, torch.ones_like(m), m))
            for m in maps
        ]
    return Svbrdf(normal, maps[0], maps[1], maps[2]).validate()


# --------------------------------------------------------------------------- analytic renders
@pytest.mark.parametrize("height", [1.0, INPUT_LIGHT_DISTANCE])
@pytest.mark.parametrize("dtype", [torch.float32, F64])
def test_white_lambertian_under_overhead_point_light(height, dtype):
    """ρd = 1, ρs = 0 under a point light at (0, 0, d): L = ρ/π·I·π/dist²·cosθ per pixel, with
    dist the pixel's distance to the light and cosθ = d/dist. The specular lobe is not zero
    (Schlick adds (1−v·h)^5 even for ρs = 0), but wi and wo are within 28° of each other over
    the image, so it contributes < 1e-8 — far below the 1e-5 tolerance."""
    h, w, intensity = 16, 20, 3.0
    m = Svbrdf.constant(1, h, w, diffuse=1.0, specular=0.0, roughness=0.5, dtype=dtype)
    light = PointLight(torch.tensor([[[0.0, 0.0, height]]]), torch.full((1, 1, 1), intensity))
    img = render_point_light(m, light)
    assert img.shape == (1, 1, 3, h, w) and img.dtype == dtype
    g = plane_grid(h, w, dtype=F64)[0]
    dist = (g[0] ** 2 + g[1] ** 2 + height**2).sqrt()
    expected = (1 / math.pi) * intensity * math.pi / dist**2 * (height / dist)
    torch.testing.assert_close(img[0, 0].to(F64), expected.expand(3, h, w), rtol=0, atol=1e-5)
    # The falloff is really per pixel: the corner is much darker than the centre.
    assert float(expected.min()) < 0.75 * float(expected.max())


def test_golden_point_light_full_brdf():
    """16×16, patterned maps, an off-axis point light: per-pixel f·I·π/dist²·max(0, n·l)."""
    n, rd, rs, r = patterned_maps()
    p_light, intensity = np.array([0.4, -0.3, 1.8]), 3.0
    grid = numpy_grid(16, 16)
    to_light = p_light[:, None, None] - grid
    dist2 = (to_light**2).sum(0)
    wi = to_light / np.sqrt(dist2)
    wo = unit(np.array([0, 0, CAMERA_DISTANCE])[:, None, None] - grid)
    f, nl = numpy_cook_torrance(n, rd, rs, r, wi, wo)
    expected = f * intensity * math.pi / dist2 * nl
    light = PointLight(
        torch.tensor(np.array([[p_light]]), dtype=F64), torch.full((1, 1, 1), intensity, dtype=F64)
    )
    img = render_point_light(to_svbrdf(n, rd, rs, r), light)[0, 0].numpy()
    np.testing.assert_allclose(img, expected, rtol=0, atol=1e-5)
    # ... and in float32, the training dtype.
    img32 = render_point_light(to_svbrdf(n, rd, rs, r).to(torch.float32), light)[0, 0].numpy()
    np.testing.assert_allclose(img32, expected, rtol=1e-5, atol=1e-5)


def test_golden_flat_ggx_plane_directional_loss_view_by_hand():
    """A flat plane under one of the loss's directional configurations is a constant image.

    n = z, light at θ = 30° (φ = 0), view at θ = 20° (φ = 180°), ρd = 0.3, ρs = 0.5, r = 0.4:
    L = 1.5π · f · (n·l) / l_z = 1.5π · f, with f written out by hand below.
    """
    tl, tv = math.radians(30), math.radians(20)
    l_dir = np.array([math.sin(tl), 0, math.cos(tl)])
    v = np.array([-math.sin(tv), 0, math.cos(tv)])
    rd, rs, r = 0.3, 0.5, 0.4
    a = r * r
    h = (l_dir + v) / np.linalg.norm(l_dir + v)  # θ_h = 5°, since the azimuths are opposite
    assert math.degrees(math.acos(h[2])) == pytest.approx(5.0)
    nh, vh, nl, nv = h[2], float(v @ h), l_dir[2], v[2]
    D = a * a / (math.pi * (nh * nh * (a * a - 1) + 1) ** 2)
    F = rs + (1 - rs) * (1 - vh) ** 5
    k = a / 2
    G = 1 / ((nl * (1 - k) + k) * (nv * (1 - k) + k))
    f = rd * (1 - rs) / math.pi + F * D * G / 4
    expected = 1.5 * math.pi * f
    m = Svbrdf.constant(1, 16, 16, diffuse=rd, specular=rs, roughness=r, dtype=F64)
    views = LossViews(
        torch.tensor(np.array([[l_dir]]), dtype=F64),
        torch.tensor(np.array([[v]]), dtype=F64),
        torch.zeros(1, 1, 1, dtype=F64),
    )
    img = render_loss_views(m, views)
    assert img.shape == (1, 1, 3, 16, 16)
    torch.testing.assert_close(img, torch.full_like(img, expected), rtol=0, atol=1e-5)
    assert math.isclose(LOSS_LIGHT_INTENSITY, 1.5 * math.pi)


def test_golden_patterned_directional_loss_view():
    n, rd, rs, r = patterned_maps()
    l_dir, v = unit(np.array([-0.5, 0.3, 0.8])), unit(np.array([0.2, 0.4, 0.9]))
    f, nl = numpy_cook_torrance(
        n, rd, rs, r, l_dir[:, None, None] + 0 * n, v[:, None, None] + 0 * n
    )
    expected = f * 1.5 * math.pi * nl / l_dir[2]
    views = LossViews(
        torch.tensor(np.array([[l_dir]])), torch.tensor(np.array([[v]])), torch.zeros(1, 1, 1)
    )
    img = render_loss_views(to_svbrdf(n, rd, rs, r), views)[0, 0].numpy()
    np.testing.assert_allclose(img, expected, rtol=0, atol=1e-5)


def test_golden_mirror_point_configuration():
    """A specular (point) loss view: per pixel wi, wo and L = f·1.5π·max(0,n·l)/max(l_z, 1e-3).
    At the shift point the configuration is a perfect mirror (h = n), where by hand
    L = 1.5π·(ρd(1−ρs)/π + ρs/(4πα²)·G'), G' = 1/(l_z(1−k)+k)²."""
    n, rd, rs, r = patterned_maps()
    n[:] = np.array([0, 0, 1.0])[:, None, None]  # flat, so the mirror pixel is known
    grid = numpy_grid(16, 16)
    shift = np.array([grid[0, 5, 9], grid[1, 5, 9], 1e-4])
    wv = unit(np.array([0.3, -0.4, 0.7]))
    wl = wv * np.array([-1, -1, 1])
    p_view, p_light = wv * 1.7 + shift, wl * 2.3 + shift
    wi = unit(p_light[:, None, None] - grid)
    wo = unit(p_view[:, None, None] - grid)
    f, nl = numpy_cook_torrance(n, rd, rs, r, wi, wo)
    expected = f * 1.5 * math.pi * nl / np.maximum(wi[2], 1e-3)
    views = LossViews(
        torch.tensor(np.array([[p_light]])), torch.tensor(np.array([[p_view]])), torch.ones(1, 1, 1)
    )
    img = render_loss_views(to_svbrdf(n, rd, rs, r), views)[0, 0].numpy()
    np.testing.assert_allclose(img, expected, rtol=0, atol=1e-5)
    # The mirror pixel by hand (the shift is 1e-4 above the plane, hence the loose 1e-3).
    a = r[0, 5, 9] ** 2
    k, lz = a / 2, wl[2]
    by_hand = (
        1.5
        * math.pi
        * (
            rd[:, 5, 9] * (1 - rs[:, 5, 9]) / math.pi
            + rs[:, 5, 9] / (4 * math.pi * a * a) / (lz * (1 - k) + k) ** 2
        )
    )
    np.testing.assert_allclose(img[:, 5, 9], by_hand, rtol=1e-3)
    assert int(img[0].argmax()) == 5 * 16 + 9  # and it is the highlight


def test_golden_input_scene_without_sensor():
    """The ambient input scene with a given light and no noise/quantisation: the point-light
    render of ρd + 0.15·ρs (sky-dome term), clipped to [0, 1]."""
    n, rd, rs, r = patterned_maps()
    p_light = INPUT_LIGHT_DISTANCE * unit(np.array([0.5, 0.2, 1.0]))
    intensity = 5.0
    grid = numpy_grid(16, 16)
    to_light = p_light[:, None, None] - grid
    dist2 = (to_light**2).sum(0)
    wo = unit(np.array([0, 0, CAMERA_DISTANCE])[:, None, None] - grid)
    f, nl = numpy_cook_torrance(n, rd + SKY_DOME_FACTOR * rs, rs, r, to_light / np.sqrt(dist2), wo)
    expected = np.clip(f * intensity * math.pi / dist2 * nl, 0, 1)
    light = PointLight(torch.tensor(np.array([[p_light]])), torch.full((1, 1, 1), intensity))
    img = render_input(to_svbrdf(n, rd, rs, r), light=light, noise=False, bits=None)[0].numpy()
    np.testing.assert_allclose(img, expected, rtol=0, atol=1e-5)
    assert SKY_DOME_FACTOR == 0.15


def test_windowed_input_render_is_the_crop_of_the_photo_render():
    """A crop rendered through its window of the photo plane sees the photo's light and camera:
    it equals the same pixels of the whole photo's render (what fine-tuning relies on)."""
    g = torch.Generator().manual_seed(3)
    photo = Svbrdf(
        torch.nn.functional.normalize(torch.randn(1, 3, 40, 72, generator=g).abs() + 0.5, dim=1),
        torch.rand(1, 3, 40, 72, generator=g),
        torch.rand(1, 1, 40, 72, generator=g),
        torch.rand(1, 3, 40, 72, generator=g) * 0.2,
    )
    light = PointLight(torch.tensor([[[0.6, -0.4, 2.0]]]), torch.full((1, 1, 1), 5.0))
    whole = render_input(photo, light=light, noise=False, bits=None)
    top, left, size = 9, 30, 24
    crop = photo.crop(top, left, size, size)
    window = crop_window(top, left, size, size, 40, 72)
    windowed = render_input(crop, light=light, noise=False, bits=None, window=window)
    expected = whole[:, :, top : top + size, left : left + size]
    torch.testing.assert_close(windowed, expected, rtol=0, atol=1e-5)
    # Without the window the crop is a whole plane of its own: different light falloff.
    alone = render_input(crop, light=light, noise=False, bits=None)
    assert float((alone - expected).abs().max()) > 0.05


def test_golden_flash_scene_white_lambertian():
    """Flash at the camera, intensity 2.75²: a white Lambertian reads I·cosθ/dist² = 1 at the
    image centre (wi = wo, so Schlick's term vanishes exactly everywhere)."""
    m = Svbrdf.constant(1, 17, 17, diffuse=1.0, specular=0.0, roughness=0.5, dtype=F64)
    img = render_flash_input(m, augment=False, noise=False, bits=None)[0]
    g = plane_grid(17, 17, dtype=F64)[0]
    dist = (g[0] ** 2 + g[1] ** 2 + CAMERA_DISTANCE**2).sqrt()
    expected = FLASH_INTENSITY * (CAMERA_DISTANCE / dist) / dist**2
    torch.testing.assert_close(img, expected.expand(3, 17, 17), rtol=0, atol=1e-5)
    assert float(img[0, 8, 8]) == pytest.approx(1.0, abs=1e-12)


# --------------------------------------------------------------------------- gradients
def _gradcheck_inputs(seed: int):
    gen = torch.Generator().manual_seed(seed)
    xy = (torch.rand(1, 2, 8, 8, generator=gen, dtype=F64) * 2 - 1) * 0.4
    raw_n = torch.cat([xy, torch.ones(1, 1, 8, 8, dtype=F64)], 1)
    rd = torch.rand(1, 3, 8, 8, generator=gen, dtype=F64) * 0.4 + 0.1
    r = torch.rand(1, 1, 8, 8, generator=gen, dtype=F64) * 0.5 + 0.3
    rs = torch.rand(1, 3, 8, 8, generator=gen, dtype=F64) * 0.3 + 0.02
    return tuple(t.requires_grad_() for t in (raw_n, rd, r, rs))


def _material(raw_n, rd, r, rs) -> Svbrdf:
    return Svbrdf(torch.nn.functional.normalize(raw_n, dim=1), rd, r, rs)


def test_gradcheck_loss_views():
    views = sample_loss_views(1, torch.Generator().manual_seed(3))
    inputs = _gradcheck_inputs(4)
    # Full (not fast-mode) check: every output against every map value, all 9 views.
    assert torch.autograd.gradcheck(lambda *x: render_loss_views(_material(*x), views), inputs)


def test_gradcheck_input_scene_without_quantisation():
    """Quantisation has a straight-through estimator, so gradcheck only applies without it."""
    inputs = _gradcheck_inputs(5)

    def fn(*x):
        gen = torch.Generator().manual_seed(6)  # the same light on every call
        return render_input(_material(*x), gen, jitter=True, noise=False, bits=None)

    assert torch.autograd.gradcheck(fn, inputs)

    # The check has teeth: with 8-bit quantisation the straight-through gradient is not the
    # (almost everywhere zero) derivative of the step function, and gradcheck says so.
    def quantised(*x):
        return render_input(_material(*x), torch.Generator().manual_seed(6), noise=False, bits=8)

    assert not torch.autograd.gradcheck(quantised, inputs, fast_mode=True, raise_exception=False)


def test_quantisation_passes_gradients_straight_through():
    x = (
        torch.linspace(0.05, 0.9, 40, dtype=F64)
        .view(1, 1, 40, 1)
        .expand(1, 3, 40, 1)
        .clone()
        .requires_grad_()
    )
    y = sensor(x, None, noise=False, bits=8)
    y.sum().backward()
    # The rounding step is skipped: the gradient is s'(x)·(s⁻¹)'(q(s(x))) ≈ 1 (s = sRGB curve,
    # evaluated at the quantised code on the way back), where round() alone would give 0.
    xs = x.detach().clone().requires_grad_()
    enc = linear_to_srgb(xs)
    (ds,) = torch.autograd.grad(enc.sum(), xs)
    q = quantize(enc.detach()).requires_grad_()
    (dl,) = torch.autograd.grad(srgb_to_linear(q).sum(), q)
    torch.testing.assert_close(x.grad, ds * dl, rtol=1e-10, atol=0)
    torch.testing.assert_close(x.grad, torch.ones_like(x), rtol=0.02, atol=0)


# --------------------------------------------------------------------------- batching, seeds
def test_batch_equals_each_element():
    gen = torch.Generator().manual_seed(7)
    m = random_svbrdf(3, 12, 12, gen)
    views = sample_loss_views(3, gen)
    batched = render_loss_views(m, views)
    light = PointLight(
        torch.rand(3, 2, 3, generator=gen) + torch.tensor([0, 0, 1.0]),
        torch.rand(3, 2, 1, generator=gen) + 1,
    )
    batched_point = render_point_light(m, light)
    batched_input = render_input(
        m, light=PointLight(light.position[:, :1], light.intensity[:, :1]), noise=False
    )
    for i in range(3):
        one = m.index(i)
        v = LossViews(views.light[i : i + 1], views.view[i : i + 1], views.is_point[i : i + 1])
        torch.testing.assert_close(batched[i : i + 1], render_loss_views(one, v), rtol=0, atol=1e-6)
        li = PointLight(light.position[i : i + 1], light.intensity[i : i + 1])
        torch.testing.assert_close(
            batched_point[i : i + 1], render_point_light(one, li), rtol=0, atol=1e-6
        )
        l1 = PointLight(li.position[:, :1], li.intensity[:, :1])
        torch.testing.assert_close(
            batched_input[i : i + 1], render_input(one, light=l1, noise=False), rtol=0, atol=1e-6
        )
    # The elements really differ, so a broadcast of element 0 would fail.
    assert float((batched[0] - batched[1]).abs().max()) > 1e-2


@pytest.mark.parametrize("scene", ["input", "input_jitter", "flash", "loss"])
def test_fixed_generator_is_deterministic(scene):
    m = random_svbrdf(2, 16, 16, torch.Generator().manual_seed(8))

    def run(seed):
        gen = torch.Generator().manual_seed(seed)
        if scene == "input":
            return render_input(m, gen)
        if scene == "input_jitter":
            return render_input(m, gen, jitter=True)
        if scene == "flash":
            return render_flash_input(m, gen, jitter=True)
        return render_loss_views(m, sample_loss_views(2, gen))

    a, b, c = run(11), run(11), run(12)
    assert torch.equal(a, b)
    assert float((a - c).abs().max()) > 1e-3


@pytest.mark.parametrize("dtype", [torch.float32, F64])
def test_outputs_finite_and_non_negative(dtype):
    gen = torch.Generator().manual_seed(9)
    m = random_svbrdf(4, 24, 24, gen, dtype=dtype, extreme=True)
    outs = {
        "loss": render_loss_views(m, sample_loss_views(4, gen)),
        "input": render_input(m, gen, jitter=True),
        "flash": render_flash_input(m, gen, jitter=True),
        "point": render_point_light(m, sample_input_light(4, gen)[0]),
    }
    for name, img in outs.items():
        assert img.dtype == dtype, name
        assert bool(torch.isfinite(img).all()), name
        assert float(img.min()) >= 0, name
    for name in ("input", "flash"):
        assert float(outs[name].max()) <= 1, name  # a photo is clipped


# --------------------------------------------------------------------------- scene sampling
def test_ambient_input_light_sampling():
    gen = torch.Generator().manual_seed(10)
    light, camera = sample_input_light(20000, gen)
    p = light.position[:, 0]
    assert light.position.shape == (20000, 1, 3) and camera.shape == (20000, 1, 3)
    torch.testing.assert_close(
        p.norm(dim=1), torch.full((20000,), INPUT_LIGHT_DISTANCE), rtol=0, atol=1e-5
    )
    assert INPUT_LIGHT_DISTANCE == 2.197
    polar = torch.rad2deg(torch.acos(p[:, 2] / p.norm(dim=1)))
    assert float(polar.max()) <= 45.0 + 1e-3
    assert float(polar.max()) > 44.0  # the cap is reached, not a narrower cone
    # sin²θ uniform on [0.001, 0.5]: mean 0.2505, and the azimuth is uniform.
    sin2 = (p[:, 0] ** 2 + p[:, 1] ** 2) / p.norm(dim=1) ** 2
    assert float(sin2.mean()) == pytest.approx(0.2505, abs=0.005)
    assert float(torch.atan2(p[:, 1], p[:, 0]).cos().mean()) == pytest.approx(0.0, abs=0.02)
    torch.testing.assert_close(
        camera[:, 0], torch.tensor([[0.0, 0.0, CAMERA_DISTANCE]]).expand(20000, 3)
    )
    # Intensity |N(5, 0.15)| times one exposure factor per call.
    assert float(light.intensity.mean()) == pytest.approx(5.0, rel=0.2)
    assert 0.1 < float(light.intensity.std()) < 0.2
    # With jitter the light moves by at most 0.05 per axis.
    jittered, _ = sample_input_light(2000, torch.Generator().manual_seed(10), jitter=True)
    assert (
        float(jittered.position.norm(dim=-1).sub(INPUT_LIGHT_DISTANCE).abs().max())
        <= 0.05 * math.sqrt(3) + 1e-6
    )


def test_loss_view_sampling(monkeypatch):
    """3 directional + 6 point (mirror) configurations.

    Recording the sampled view directions, the point lights must satisfy
    light − δ ∥ (−v_x, −v_y, v_z) with one shift δ = (U[−1,1], U[−1,1], 1e-4) shared with the
    viewer (view − δ ∥ v), and log-normal distances e^{N(0.5, 0.75)} drawn independently.
    """
    import swatch.render.scenes as scenes

    recorded: list[torch.Tensor] = []
    original = scenes.sample_hemisphere

    def record(n, generator, u1_max, *args, **kwargs):
        out = original(n, generator, u1_max, *args, **kwargs)
        recorded.append(out.clone())
        return out

    monkeypatch.setattr(scenes, "sample_hemisphere", record)
    batch = 4000
    views = sample_loss_views(batch, torch.Generator().manual_seed(13))
    assert views.count == 9
    assert views.light.shape == views.view.shape == (batch, 9, 3)
    torch.testing.assert_close(views.is_point[0, :, 0], torch.tensor([0.0] * 3 + [1.0] * 6))
    # Directional ones: unit, upper hemisphere, polar angle ≤ 71.57° (u1 ≤ 0.9).
    for t in (views.light[:, :3], views.view[:, :3]):
        torch.testing.assert_close(t.norm(dim=-1), torch.ones(batch, 3))
        assert (
            float(torch.rad2deg(torch.acos(t[..., 2])).max())
            <= math.degrees(math.asin(math.sqrt(0.9))) + 1e-3
        )
    # Light and view of a diffuse pair are independent.
    corr = np.corrcoef(
        views.light[:, :3, 0].flatten().numpy(), views.view[:, :3, 0].flatten().numpy()
    )[0, 1]
    assert abs(corr) < 0.05
    # Mirror configurations: find the recorded view directions.
    (wv,) = [r for r in recorded if r.shape[0] == batch * 6]
    wv = wv.view(batch, 6, 3)
    light, view = views.light[:, 3:].double(), views.view[:, 3:].double()
    dv = (view[..., 2] - 1e-4) / wv[..., 2]
    shift = view - wv * dv[..., None]
    assert float(shift[..., 2].sub(1e-4).abs().max()) < 1e-6
    assert float(shift[..., :2].abs().max()) <= 1.0
    assert float(shift[..., :2].abs().mean()) == pytest.approx(0.5, abs=0.02)  # U[−1, 1]
    mirror = wv.double() * torch.tensor([-1.0, -1.0, 1.0], dtype=F64)
    to_light = light - shift
    dl = to_light.norm(dim=-1)
    torch.testing.assert_close(to_light / dl[..., None], mirror, rtol=0, atol=1e-4)
    for d in (dl, dv):
        assert float(d.log().mean()) == pytest.approx(0.5, abs=0.03)
        assert float(d.log().std()) == pytest.approx(0.75, abs=0.03)
    assert abs(np.corrcoef(dl.log().flatten(), dv.log().flatten())[0, 1]) < 0.05


def test_loss_view_counts_are_configurable():
    v = sample_loss_views(2, torch.Generator().manual_seed(0), n_diffuse=0, n_specular=2)
    assert v.count == 2 and bool((v.is_point == 1).all())
    v = sample_loss_views(2, torch.Generator().manual_seed(0), n_diffuse=4, n_specular=0)
    assert v.count == 4 and bool((v.is_point == 0).all())


# --------------------------------------------------------------------------- sensor
@pytest.mark.parametrize(("gamma", "noise"), [(None, True), (None, False), (2.2, True)])
def test_sensor_quantises_to_8bit_levels(gamma, noise):
    m = random_svbrdf(2, 32, 32, torch.Generator().manual_seed(14))
    img = render_input(m, torch.Generator().manual_seed(15), noise=noise, gamma=gamma)
    code = linear_to_srgb(img, gamma) * 255
    assert float((code - code.round()).abs().max()) < 2e-3
    assert len(torch.unique(code.round())) > 50  # many levels used: not a clipped image
    # Without quantisation the same render is off the grid almost everywhere.
    raw = render_input(m, torch.Generator().manual_seed(15), noise=noise, gamma=gamma, bits=None)
    off = (linear_to_srgb(raw, gamma) * 255 - (linear_to_srgb(raw, gamma) * 255).round()).abs()
    assert float((off > 0.01).double().mean()) > 0.5
    # And quantisation moves a value by at most half a level in the encoded space.
    assert (
        float((linear_to_srgb(img, gamma) - linear_to_srgb(raw, gamma)).abs().max())
        <= 0.5 / 255 + 1e-5
    )


def test_sensor_noise_level():
    flat = torch.full((1, 3, 64, 64), 0.3)
    noisy = sensor(flat, torch.Generator().manual_seed(16), bits=None)
    sigma = float((noisy - flat).std())
    # σ = exp(N(ln 0.005, 0.3)): within ±4 standard deviations of the log-normal.
    assert 0.005 * math.exp(-1.2) < sigma < 0.005 * math.exp(1.2)


def _plane_material(h: int, w: int) -> Svbrdf:
    g = torch.Generator().manual_seed(0)
    tilt = torch.rand(1, 2, h, w, generator=g) * 0.4 - 0.2
    normal = torch.nn.functional.normalize(torch.cat([tilt, torch.ones(1, 1, h, w)], 1), dim=1)
    return Svbrdf(
        normal,
        torch.rand(1, 3, h, w, generator=g) * 0.8,
        torch.rand(1, 1, h, w, generator=g) * 0.8 + 0.1,
        torch.full((1, 3, h, w), 0.04),
    )


def test_light_from_angles_sits_at_the_input_distance():
    from swatch.render.scenes import INPUT_LIGHT_DISTANCE, INPUT_LIGHT_INTENSITY, light_from

    top = light_from(0.0, 0.0)
    assert top.position.shape == (1, 1, 3) and float(top.intensity) == INPUT_LIGHT_INTENSITY
    assert torch.allclose(top.position[0, 0], torch.tensor([0.0, 0.0, INPUT_LIGHT_DISTANCE]))
    left = light_from(40.0, 180.0, distance=2.0, intensity=3.0)
    assert float(left.position.norm()) == pytest.approx(2.0) and float(left.position[0, 0, 0]) < 0
    assert float(left.intensity) == 3.0


def test_render_under_is_the_point_light_render_of_one_light():
    from swatch.errors import ParameterError
    from swatch.render.scenes import light_from, render_under

    m = _plane_material(16, 16)
    light = light_from(30.0, 45.0)
    out = render_under(m, light)
    assert out.shape == (1, 3, 16, 16)
    assert torch.equal(out, render_point_light(m, light)[:, 0])
    two = PointLight(light.position.expand(1, 2, 3), light.intensity.expand(1, 2, 1))
    with pytest.raises(ParameterError, match="one light per batch element"):
        render_under(m, two)


def test_scene_photo_with_a_fixed_light_keeps_the_scene_s_sky_term_and_sensor():
    from swatch.errors import ParameterError
    from swatch.render.scenes import render_scene_photo

    m = _plane_material(16, 16)
    pos = (0.3, -0.2, 2.0)
    ambient = render_scene_photo(m, "ambient", torch.Generator().manual_seed(0), pos)
    flash = render_scene_photo(m, "flash", torch.Generator().manual_seed(0), pos)
    # The same light and noise draw: only the ambient scene's sky term differs.
    assert ambient.shape == flash.shape == (1, 3, 16, 16)
    assert float(ambient.mean()) > float(flash.mean())
    # Without a light: the scene's own input render, draw for draw.
    assert torch.equal(
        render_scene_photo(m, "flash", torch.Generator().manual_seed(1)),
        render_flash_input(m, torch.Generator().manual_seed(1)),
    )
    with pytest.raises(ParameterError, match="scene must be ambient or flash"):
        render_scene_photo(m, "studio")
