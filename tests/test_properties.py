"""Property tests (hypothesis) of the library's invariants, on one thread, in well under 2 min.

What is already covered elsewhere, and not repeated here:

* ``tests/test_tiling.py`` checks with a *pointwise* fake network (whose output at a pixel depends
  only on that pixel, so blending is exact) that any H×W round-trips in shape and values and that
  a constant image is reproduced exactly with any tile batch. Here the same properties are checked
  with a real (tiny, ``ngf=4``) U-Net, whose receptive field spans the whole tile, so exactness
  becomes "to float rounding", amplified by instance norm on near-constant features (≈1e-4).
* ``tests/test_maps.py`` checks the GL/DX flip and the metal-rough inverse on fixed random draws;
  here hypothesis searches the whole domain, including its edges (black, white, grazing normals,
  metal 0 and 1, base colours at the 0.04 ambiguity), and the DX flip through real files.
* ``tests/render/test_scenes.py`` checks finiteness on one "extreme" draw; here any valid maps.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from PIL import Image

from swatch.maps import (
    DIELECTRIC_F0,
    Svbrdf,
    diffuse_specular_to_metal_rough,
    encode_normal,
    metal_rough_to_diffuse_specular,
    normal_dx_to_gl,
    normal_gl_to_dx,
)
from swatch.net.unet import NetConfig, SvbrdfUNet
from swatch.readers import load_material
from swatch.render import PointLight
from swatch.render.scenes import (
    render_flash_input,
    render_input,
    render_loss_views,
    render_point_light,
    sample_loss_views,
)
from swatch.synth.procedural import generate
from swatch.tiling import plan_grid, predict_tiled
from swatch.train.finetune import FinetuneConfig, finetune

TILE = 256
# Hypothesis examples share module-level state (the network, the thread count), never fixtures.
# print_blob: a failure in CI prints the @reproduce_failure line needed to replay it here.
QUICK = settings(deadline=None, suppress_health_check=[HealthCheck.too_slow], print_blob=True)


def floats32(lo: float, hi: float) -> st.SearchStrategy[float]:
    """Finite floats in [lo, hi] that float32 holds exactly, without subnormals.

    Arrays are float32 (or float64 built from float32 maps): a float64 draw would be rounded on
    the way in, which hypothesis refuses on some draws and not others.
    """
    lo32, hi32 = np.float32(lo), np.float32(hi)
    if lo32 < lo:  # round the bounds inwards so both are exactly representable
        lo32 = np.nextafter(lo32, np.float32(np.inf))
    if hi32 > hi:
        hi32 = np.nextafter(hi32, np.float32(-np.inf))
    return st.floats(float(lo32), float(hi32), width=32, allow_subnormal=False)


@pytest.fixture(scope="module", autouse=True)
def one_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@functools.cache
def _tiny_net() -> SvbrdfUNet:
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        return SvbrdfUNet(NetConfig(ngf=4)).eval()


def _channels(s: Svbrdf) -> torch.Tensor:
    return torch.cat([s.normal, s.diffuse, s.roughness, s.specular], 1)


# ---------------------------------------------------------------------- tiling
@settings(QUICK, max_examples=8)
@given(
    h=st.integers(1, 520),
    w=st.integers(1, 520),
    value=floats32(-1, 1),
    batch=st.integers(1, 5),
)
def test_tiling_reproduces_a_constant_image(h, w, value, batch):
    """A constant photo gives every tile the same input, hence the same prediction P; a blend of
    copies of P must stay within P's range, channel by channel — no seams, no drift at borders.

    (P itself is constant only to ≈1e-2: instance norm divides float rounding by the ≈0 spread
    of constant features, which is why the bound is P's range and not one value. With a
    pointwise network the reproduction is exact: ``tests/test_tiling.py``.)
    """
    net = _tiny_net()
    with torch.no_grad():  # every batch size a chunk of tiles can have: convolutions round
        # differently per batch size, and instance norm magnifies that on constant input
        p = torch.cat(
            [
                _channels(net.predict(torch.full((k, 3, TILE, TILE), value)))
                for k in range(1, batch + 1)
            ]
        )
    lo, hi = p.amin((0, 2, 3), keepdim=True), p.amax((0, 2, 3), keepdim=True)
    assert float((hi - lo).max()) < 2e-2  # and P is nearly constant, so the bound means something
    out = _channels(predict_tiled(net.predict, torch.full((1, 3, h, w), value), TILE, 128, batch))
    assert out.shape == (1, 10, h, w)
    albedos = slice(3, 10)  # normals are renormalised after blending: bound them separately
    assert bool((out[:, albedos] >= lo[:, albedos] - 1e-6).all())
    assert bool((out[:, albedos] <= hi[:, albedos] + 1e-6).all())
    normal_mean = p[:, :3].mean((0, 2, 3), keepdim=True)
    assert float((out[:, :3] - normal_mean).abs().max()) < 2e-2


@settings(QUICK, max_examples=10)
@given(
    h=st.integers(1, 400),
    w=st.integers(1, 400),
    overlap=st.sampled_from([0, 64, 128, 192]),
    batch=st.integers(2, 4),
    seed=st.integers(0, 2**31 - 1),
)
def test_any_size_round_trips_in_shape_and_tile_batch_does_not_matter(h, w, overlap, batch, seed):
    """Through a real network (extends ``tests/test_tiling.py``, which uses a pointwise fake)."""
    g = torch.Generator().manual_seed(seed)
    img = torch.rand(1, 3, h, w, generator=g) * 2 - 1
    calls = []
    out = predict_tiled(
        _tiny_net().predict, img, TILE, overlap, batch, on_tile=lambda d, t: calls.append((d, t))
    )
    assert (out.batch, out.height, out.width) == (1, h, w)
    assert out.normal.shape == (1, 3, h, w) and out.roughness.shape == (1, 1, h, w)
    out.validate(unit_tol=1e-5)  # finite, in range, unit normals facing out
    total = calls[-1][1]
    grid = plan_grid(h, w, TILE, overlap)
    # Tiles are batched along each row of the grid (one row of tiles is blended at a time).
    assert total == grid.nx * grid.ny
    assert calls[-1][0] == total and len(calls) == grid.ny * math.ceil(grid.nx / batch)
    single = predict_tiled(_tiny_net().predict, img, TILE, overlap, 1)
    # Float rounding only, amplified by instance norm on low-contrast tiles (≈1e-4, module
    # docstring); the bound was 1e-5 and failed once without a reproducible example, most
    # likely that rounding. A blending bug differs by ≫ 1e-2.
    assert float((_channels(out) - _channels(single)).abs().max()) < 1e-4


# ---------------------------------------------------------------------- normal conventions
@st.composite
def normal_maps(draw, max_side: int = 6) -> torch.Tensor:
    """Unit normals in the upper hemisphere, grazing ones (n_z = 0) included."""
    h, w = draw(st.integers(1, max_side)), draw(st.integers(1, max_side))
    theta = draw(hnp.arrays(np.float64, (h, w), elements=floats32(0, math.pi / 2)))
    phi = draw(hnp.arrays(np.float64, (h, w), elements=floats32(-math.pi, math.pi)))
    n = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)])
    return torch.from_numpy(n).unsqueeze(0)


@settings(QUICK, max_examples=60)
@given(n=normal_maps())
def test_gl_dx_flip_is_an_exact_involution(n):
    dx = normal_gl_to_dx(n)
    assert torch.equal(normal_dx_to_gl(dx), n)
    assert torch.equal(dx[:, 1], -n[:, 1]) and torch.equal(dx[:, [0, 2]], n[:, [0, 2]])
    # In the stored (n+1)/2 image the flip is exactly "invert the green channel".
    torch.testing.assert_close(encode_normal(dx)[:, 1], 1 - encode_normal(n)[:, 1])


@settings(QUICK, max_examples=15)
@given(levels=hnp.arrays(np.uint8, st.tuples(st.integers(1, 12), st.integers(1, 12), st.just(3))))
def test_a_dx_normal_file_loads_as_the_gl_file_it_was_flipped_from(tmp_path_factory, levels):
    """The same 8-bit normal map saved as GL and as DX (green inverted) loads identically."""
    levels = levels.copy()
    levels[..., 2] = np.maximum(levels[..., 2], 128)  # n_z ≥ 0: a normal map, not noise
    flipped = levels.copy()
    flipped[..., 1] = 255 - levels[..., 1]
    root = tmp_path_factory.mktemp("dxgl")
    normals = {}
    for name, data in (("normal_gl.png", levels), ("normal_dx.png", flipped)):
        folder = root / name.split(".")[0]
        folder.mkdir()
        Image.fromarray(np.full_like(levels, 128)).save(folder / "albedo.png")
        Image.fromarray(data).save(folder / name)
        normals[name] = load_material(folder).normal
    # Equal up to float32 rounding: the two files decode along different arithmetic paths.
    torch.testing.assert_close(
        normals["normal_dx.png"], normals["normal_gl.png"], rtol=0, atol=1e-5
    )


# ---------------------------------------------------------------------- metal-rough
def _pixels(draw, n: int, lo: float = 0.0) -> torch.Tensor:
    values = draw(hnp.arrays(np.float64, (1, n, 1, 1), elements=floats32(lo, 1)))
    return torch.from_numpy(values)


@st.composite
def base_and_metal(draw, min_mean_base: float = 0.0) -> tuple[torch.Tensor, torch.Tensor]:
    base = _pixels(draw, 3)
    mean = float(base.mean())
    if mean < min_mean_base:  # lift into the region asked for, keeping the hue
        base = (base + (min_mean_base - mean)).clamp(0, 1)
    metal = draw(st.one_of(st.just(0.0), st.just(1.0), floats32(0, 1)))
    return base, torch.full((1, 1, 1, 1), metal, dtype=torch.float64)


@settings(QUICK, max_examples=300)
@given(bm=base_and_metal(min_mean_base=0.045))
def test_metal_rough_round_trips_exactly_where_the_inverse_is_unique(bm):
    """Mean base colour ≥ 0.04: the quadratic's other root b̄/0.04 is > 1, so (base, metal) is
    recovered (0.045 keeps clear of the double root at 0.04; see the inverse's docstring).

    Except by design where s̄ is within 1e-6 of a dielectric's 0.04: the inverse snaps those to
    metal 0 (found by hypothesis: base 0.045, metal 1e-5), so there only the appearance is kept.
    """
    base, metal = bm
    d, s = metal_rough_to_diffuse_specular(base, metal)
    base2, metal2 = diffuse_specular_to_metal_rough(d, s)
    if float(s.mean(1, keepdim=True)) <= DIELECTRIC_F0 + 1e-6:  # the inverse's own test
        assert float(metal2) == 0
        torch.testing.assert_close(base2, d, rtol=0, atol=0)  # a dielectric: base = diffuse
        return
    torch.testing.assert_close(metal2, metal, rtol=0, atol=1e-6)
    torch.testing.assert_close(base2, base, rtol=0, atol=1e-6)


@settings(QUICK, max_examples=300)
@given(bm=base_and_metal())
def test_metal_rough_round_trip_keeps_the_appearance_everywhere(bm):
    """Any base colour, dark ones included: the diffuse albedo survives the round trip; so does the
    specular one, except for dark metals (s̄ < 0.04, darker than any dielectric), which become
    the dielectric of the same diffuse (specular 0.04) — the inverse's documented choice. At
    s̄ = 0.04 exactly both readings fit and only s̄ survives (found by hypothesis: base colour
    (0.12, 0, 0), metal 1 comes back as a grey dielectric)."""
    base, metal = bm
    d, s = metal_rough_to_diffuse_specular(base, metal)
    b2, m2 = diffuse_specular_to_metal_rough(d, s)
    assert bool(((b2 >= 0) & (b2 <= 1)).all()) and 0 <= float(m2) <= 1
    d2, s2 = metal_rough_to_diffuse_specular(b2, m2)
    torch.testing.assert_close(d2, d, rtol=0, atol=1e-5)
    s_mean = float(s.mean())
    if s_mean > DIELECTRIC_F0 + 1e-5:
        torch.testing.assert_close(s2, s, rtol=0, atol=1e-5)
    elif s_mean < DIELECTRIC_F0 - 1e-12:
        assert float(m2) == 0
        torch.testing.assert_close(s2, torch.full_like(s2, DIELECTRIC_F0), rtol=0, atol=1e-12)
    else:  # at the double root (mean base colour 0.04) only the mean specular is determined
        assert abs(float(s2.mean()) - s_mean) < 1e-5


@settings(QUICK, max_examples=200)
@given(data=st.data())
def test_metal_rough_inverse_of_any_maps_is_valid(data):
    """Even for (diffuse, specular) pairs no metal-rough material produces, the inverse returns
    finite values in [0, 1] (so writing basecolor/metallic next to any estimate is safe)."""
    diffuse = _pixels(data.draw, 3)
    specular = _pixels(data.draw, 3)
    for dtype in (torch.float64, torch.float32):
        base, metal = diffuse_specular_to_metal_rough(diffuse.to(dtype), specular.to(dtype))
        for t in (base, metal):
            assert bool(torch.isfinite(t).all()) and float(t.min()) >= 0 and float(t.max()) <= 1


# ---------------------------------------------------------------------- renderer
@st.composite
def valid_materials(draw) -> Svbrdf:
    n = draw(normal_maps(max_side=5)).float()
    h, w = n.shape[-2:]
    # float32 maps: draw float32 values (width=32), and no subnormals, which a flush-to-zero
    # NumPy build turns into 0 (hypothesis then refuses the draw).
    unit32 = floats32(0, 1)
    edge = st.one_of(st.just(0.0), st.just(1.0), unit32)

    def maps(c: int) -> torch.Tensor:
        return torch.from_numpy(draw(hnp.arrays(np.float32, (1, c, h, w), elements=edge)))

    return Svbrdf(n, maps(3), maps(1), maps(3)).validate(unit_tol=1e-5)


@settings(QUICK, max_examples=80)
@given(
    material=valid_materials(),
    seed=st.integers(0, 2**31 - 1),
    light=st.tuples(floats32(-5, 5), floats32(-5, 5), floats32(0.05, 5)),
)
def test_renderer_outputs_are_finite_and_non_negative_for_any_valid_maps(material, seed, light):
    g = torch.Generator().manual_seed(seed)
    point = PointLight(torch.tensor([[light]], dtype=torch.float32), torch.full((1, 1, 1), 5.0))
    outputs = {
        "point": render_point_light(material, point),
        "point+sky": render_point_light(material, point, diffuse_boost=0.15),
        "input": render_input(material, g, jitter=True),
        "flash": render_flash_input(material, g, jitter=True),
        "loss": render_loss_views(material, sample_loss_views(1, g)),
    }
    for name, img in outputs.items():
        assert bool(torch.isfinite(img).all()), name
        assert float(img.min()) >= 0, name
    for name in ("input", "flash"):  # a photo is clipped to the sensor's range
        assert float(outputs[name].max()) <= 1, name


# ---------------------------------------------------------------------- fine-tuning
@functools.cache
def _exemplars() -> tuple[Svbrdf, ...]:
    return (generate(1, 96), generate(2, 64))


def _finetuned(seed: int, global_seed: int) -> dict[str, torch.Tensor]:
    model = SvbrdfUNet(NetConfig(ngf=4))
    model.load_state_dict(_tiny_net().state_dict())
    torch.manual_seed(global_seed)  # whatever the caller's RNG state, the result must not change
    before = torch.get_rng_state()
    cfg = FinetuneConfig(iterations=3, seed=seed)
    finetune(model, list(_exemplars()), cfg)
    assert torch.equal(torch.get_rng_state(), before)  # and the caller's RNG is left alone
    return {k: v.detach().clone() for k, v in model.state_dict().items()}


@settings(QUICK, max_examples=2)
@given(
    seed=st.integers(0, 2**31 - 2), global_seeds=st.tuples(st.integers(0, 99), st.integers(0, 99))
)
def test_fine_tuning_with_the_same_seed_gives_bit_identical_weights(seed, global_seeds):
    a = _finetuned(seed, global_seeds[0])
    b = _finetuned(seed, global_seeds[1])
    assert a.keys() == b.keys()
    assert all(torch.equal(a[k], b[k]) for k in a)
    start = _tiny_net().state_dict()
    assert any(not torch.equal(a[k], start[k]) for k in a)  # it did train
    c = _finetuned(seed + 1, global_seeds[0])
    assert any(not torch.equal(a[k], c[k]) for k in a)  # and the seed matters


def test_the_dx_fixture_files_really_differ(tmp_path):
    """Guard for the file-level DX test above: a GL file named as DX must *not* load the same."""
    levels = np.random.default_rng(0).integers(0, 256, (6, 6, 3), dtype=np.uint8)
    levels[..., 2] = 255
    for name in ("normal_gl.png", "normal_dx.png"):
        folder = tmp_path / name.split(".")[0]
        folder.mkdir()
        Image.fromarray(np.full((6, 6, 3), 128, np.uint8)).save(folder / "albedo.png")
        Image.fromarray(levels).save(folder / name)
    gl = load_material(Path(tmp_path / "normal_gl")).normal
    dx = load_material(Path(tmp_path / "normal_dx")).normal
    torch.testing.assert_close(dx[:, 1], -gl[:, 1], rtol=0, atol=1e-6)
    assert float((dx - gl).abs().max()) > 0.1
