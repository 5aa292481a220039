"""Tests for the map conventions of :mod:`swatch.maps` (docs/design.md §2).

Every numeric test here compares against an independent expectation (a hand formula, the
inverse operation, or a property that must hold) and would fail on a wrong constant: e.g. a
dielectric F0 other than 0.04, a missing y flip, or a ×3 normal scale that is not undone.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import torch

from swatch.color import srgb_to_linear
from swatch.errors import SwatchError
from swatch.maps import (
    DIELECTRIC_F0,
    Svbrdf,
    decode_normal,
    diffuse_specular_to_metal_rough,
    encode_normal,
    metal_rough_to_diffuse_specular,
    mix,
    normal_dx_to_gl,
    normal_gl_to_dx,
)

DATA = Path(
    os.environ.get("SWATCH_TEST_DATA")
    or Path(__file__).resolve().parents[1] / ".." / "shared" / "data"
)


def random_normals(b: int, h: int, w: int, gen: torch.Generator, max_slope: float = 2.0):
    """Unit normals with |n_x/n_z|, |n_y/n_z| ≤ max_slope (upper hemisphere)."""
    xy = (torch.rand(b, 2, h, w, generator=gen) * 2 - 1) * max_slope
    return torch.nn.functional.normalize(torch.cat([xy, torch.ones(b, 1, h, w)], 1), dim=1)


def random_svbrdf(b: int = 2, h: int = 8, w: int = 8, seed: int = 0) -> Svbrdf:
    gen = torch.Generator().manual_seed(seed)
    return Svbrdf(
        random_normals(b, h, w, gen),
        torch.rand(b, 3, h, w, generator=gen),
        torch.rand(b, 1, h, w, generator=gen),
        torch.rand(b, 3, h, w, generator=gen),
    )


# --------------------------------------------------------------------------- validate
def test_validate_accepts_valid_and_chains():
    m = random_svbrdf()
    assert m.validate() is m
    Svbrdf.constant(1, 4, 5, diffuse=(1.0, 0.0, 0.5), specular=0.0, roughness=1.0).validate()


def _with(m: Svbrdf, **maps) -> Svbrdf:
    d = dict(m.items())
    d.update(maps)
    return Svbrdf(**d)


@pytest.mark.parametrize(
    ("change", "pattern"),
    [
        (
            lambda m: _with(m, normal=m.normal[:, :2]),
            r"normal must have shape \[B, 3, H, W\], got \[2, 2, 8, 8\]",
        ),
        (
            lambda m: _with(m, roughness=m.roughness[0]),
            r"roughness must have shape \[B, 1, H, W\], got \[1, 8, 8\]",
        ),
        (
            lambda m: _with(m, specular=m.specular.numpy()),
            r"specular must be a torch.Tensor, got ndarray",
        ),
        (
            lambda m: _with(m, diffuse=m.diffuse[..., :7]),
            r"map sizes differ: normal is 8x8.*diffuse is 7x8",
        ),
        (lambda m: _with(m, roughness=m.roughness[:1]), r"map sizes differ:.*batch 2.*batch 1"),
        (
            lambda m: _with(m, diffuse=m.diffuse.index_fill(2, torch.tensor([3]), float("nan"))),
            r"diffuse contains NaN",
        ),
        (
            lambda m: _with(m, specular=m.specular.index_fill(3, torch.tensor([0]), float("inf"))),
            r"specular contains NaN or infinite",
        ),
        (
            lambda m: _with(m, roughness=m.roughness.index_fill(3, torch.tensor([2]), 1.5)),
            r"roughness values must lie in \[0, 1\], found \[.*, 1.5\]",
        ),
        (
            lambda m: _with(m, diffuse=m.diffuse.index_fill(2, torch.tensor([1]), -0.2)),
            r"diffuse values must lie in \[0, 1\], found \[-0.2,",
        ),
        (
            lambda m: _with(m, normal=m.normal * 1.01),
            r"normals are not unit length \(max \| \|n\|-1 \| = 0.01\)",
        ),
        (
            lambda m: _with(m, normal=m.normal * torch.tensor([1.0, 1.0, -1.0]).view(1, 3, 1, 1)),
            r"n_z < 0",
        ),
    ],
    ids=[
        "channels",
        "ndim",
        "type",
        "width",
        "batch",
        "nan",
        "inf",
        "range_hi",
        "range_lo",
        "unit",
        "flipped_z",
    ],
)
def test_validate_rejects_with_clear_one_line_message(change, pattern):
    bad = change(random_svbrdf())
    with pytest.raises(SwatchError, match=pattern) as info:
        bad.validate(source="maps/wood")
    text = str(info.value)
    assert text.startswith("maps/wood: "), text  # names the source
    assert "\n" not in text
    if "must have shape" not in text and "must be a torch" not in text:
        assert " — " in text  # and says what to do


def test_validate_unit_tolerance_is_honoured():
    m = random_svbrdf()
    slightly = _with(m, normal=m.normal * (1 + 5e-4))
    slightly.validate()  # within the default 1e-3 (8-bit files after renormalising)
    with pytest.raises(SwatchError, match="unit length"):
        slightly.validate(unit_tol=1e-4)


# --------------------------------------------------------------------------- normals
def test_gl_dx_round_trip_and_axis():
    n = random_normals(2, 5, 7, torch.Generator().manual_seed(1))
    dx = normal_gl_to_dx(n)
    torch.testing.assert_close(dx[:, 1], -n[:, 1], rtol=0, atol=0)
    torch.testing.assert_close(dx[:, [0, 2]], n[:, [0, 2]], rtol=0, atol=0)
    torch.testing.assert_close(normal_dx_to_gl(dx), n, rtol=0, atol=0)


def test_encode_decode_normal_round_trip():
    n = random_normals(1, 6, 6, torch.Generator().manual_seed(2))
    torch.testing.assert_close(decode_normal(encode_normal(n)), n, rtol=0, atol=1e-6)
    # 8-bit storage keeps the direction to within half a level.
    q = torch.round(encode_normal(n) * 255) / 255
    assert float((decode_normal(q) - n).abs().max()) < 1.5 / 255 * 2
    # Black pixels decode to the flat normal instead of NaN.
    flat = decode_normal(torch.full((1, 3, 1, 1), 0.5))
    torch.testing.assert_close(flat.flatten(), torch.tensor([0.0, 0.0, 1.0]))


def _load_rgb(path: Path, size: int = 128) -> torch.Tensor:
    from PIL import Image

    with Image.open(path) as im:
        im = im.convert("RGB").resize((size, size), Image.BILINEAR)
        a = np.asarray(im, dtype=np.float32) / 255.0
    return torch.from_numpy(a).permute(2, 0, 1).unsqueeze(0)


def test_gl_dx_on_real_ambientcg_pair():
    """ambientCG ships the same normals as NormalGL and NormalDX: our flip must map one to the other."""
    folder = DATA / "ambientcg_via_renderer_rs" / "Bricks102_1K-JPG"
    if not folder.is_dir():
        pytest.skip(
            "shared data not available — put the sample materials at ../shared/data beside the repository (or set SWATCH_TEST_DATA)"
        )
    gl = decode_normal(_load_rgb(folder / "Bricks102_1K-JPG_NormalGL.jpg"))
    dx = decode_normal(_load_rgb(folder / "Bricks102_1K-JPG_NormalDX.jpg"))
    after = float((normal_gl_to_dx(gl) - dx).abs().mean())
    before = float((gl - dx).abs().mean())
    assert after < 0.02, after  # JPEG noise only
    assert before > 5 * after  # the maps really differ in y, so the test can fail


# --------------------------------------------------------------------------- metal-rough
def test_metal_rough_forward_formula():
    base = torch.tensor([0.8, 0.5, 0.2]).view(1, 3, 1, 1)
    for m in (0.0, 0.3, 1.0):
        d, s = metal_rough_to_diffuse_specular(base, torch.full((1, 1, 1, 1), m))
        torch.testing.assert_close(d, base * (1 - m))
        torch.testing.assert_close(s, 0.04 * (1 - m) + base * m)
    assert DIELECTRIC_F0 == 0.04


def _random_base_metal(n: int, seed: int, binary: bool, min_mean_base: float):
    """Base colours whose channel mean is ≥ min_mean_base (the unambiguous region, see below)."""
    gen = torch.Generator().manual_seed(seed)
    base = torch.rand(1, 3, n, n, generator=gen, dtype=torch.float64)
    mean = base.mean(1, keepdim=True)
    base = torch.where(mean < min_mean_base, base + (min_mean_base - mean), base).clamp(0, 1)
    metal = torch.rand(1, 1, n, n, generator=gen, dtype=torch.float64)
    if binary:
        metal = (metal > 0.5).to(metal)
    return base, metal


@pytest.mark.parametrize("binary", [True, False], ids=["binary", "fractional"])
def test_metal_rough_round_trip_unambiguous_region(binary):
    """metal-rough → diffuse/specular → metal-rough is exact where the inverse is unique.

    The inverse solves 0.04x² − (d̄+s̄)x + d̄ = 0 (x = 1−m, channel means). Its roots are the
    true x and b̄/0.04, so for a mean base colour b̄ ≥ 0.04 the second root is ≥ 1 and the
    answer is unique; we test b̄ ≥ 0.06 to stay clear of the double root at b̄ = 0.04, where
    float32 loses digits in the square root.
    """
    base, metal = _random_base_metal(32, 3, binary, min_mean_base=0.06)
    for dtype, tol in ((torch.float64, 1e-9), (torch.float32, 2e-4)):
        d, s = metal_rough_to_diffuse_specular(base.to(dtype), metal.to(dtype))
        base2, metal2 = diffuse_specular_to_metal_rough(d, s)
        torch.testing.assert_close(metal2, metal.to(dtype), rtol=0, atol=tol)
        # Where m = 1 the base colour is all in the specular; where m < 1 it is recoverable too.
        torch.testing.assert_close(base2, base.to(dtype), rtol=0, atol=tol)


def test_metal_rough_ambiguous_region_keeps_appearance():
    """For b̄ < 0.04 a dark dielectric and a dark metal render alike, and the inverse prefers
    the dielectric. We check what can be promised there: where specular ≥ 0.04 the round trip
    reproduces the appearance (diffuse, specular) exactly even if (base, m) differ; where a dark
    metal has s̄ < 0.04 (below any dielectric) it is projected to the dielectric, i.e.
    specular 0.04 and the diffuse kept."""
    gen = torch.Generator().manual_seed(4)
    base = torch.rand(1, 3, 32, 32, generator=gen, dtype=torch.float64) * 0.06  # b̄ < 0.04 mostly
    grey = base.mean(1, keepdim=True).expand_as(base)  # grey: per-channel data cannot disambiguate
    metal = torch.rand(1, 1, 32, 32, generator=gen, dtype=torch.float64)
    d, s = metal_rough_to_diffuse_specular(grey, metal)
    b2, m2 = diffuse_specular_to_metal_rough(d, s)
    d2, s2 = metal_rough_to_diffuse_specular(b2, m2)
    below = s.mean(1, keepdim=True) <= DIELECTRIC_F0
    assert bool(below.any()) and bool((~below).any())
    above = (~below).expand_as(d)
    torch.testing.assert_close(d2[above], d[above], rtol=0, atol=1e-9)
    torch.testing.assert_close(s2[above], s[above], rtol=0, atol=1e-9)
    # Ambiguous indeed: the metal found is the other root (or the true one), never garbage.
    other = (grey.mean(1, keepdim=True) / DIELECTRIC_F0).clamp(0, 1)
    found_x = 1 - m2
    true_x = 1 - metal
    ok = torch.isclose(found_x, true_x, atol=1e-7) | torch.isclose(found_x, other, atol=1e-7)
    assert bool(ok[~below].all())
    # Below 0.04: a dielectric (m = 0) with the diffuse kept.
    assert bool((m2[below] == 0).all())
    torch.testing.assert_close(d2[below.expand_as(d)], d[below.expand_as(d)], rtol=0, atol=1e-9)
    torch.testing.assert_close(
        s2[below.expand_as(s)], torch.full_like(s2[below.expand_as(s)], 0.04)
    )


def test_metal_rough_round_trip_on_real_material():
    folder = DATA / "ambientcg_via_renderer_rs" / "Metal049A_1K-JPG"
    if not folder.is_dir():
        pytest.skip(
            "shared data not available — put the sample materials at ../shared/data beside the repository (or set SWATCH_TEST_DATA)"
        )
    base = srgb_to_linear(_load_rgb(folder / "Metal049A_1K-JPG_Color.jpg")).double()
    metal = _load_rgb(folder / "Metal049A_1K-JPG_Metalness.jpg")[:, :1].double()
    d, s = metal_rough_to_diffuse_specular(base, metal)
    b2, m2 = diffuse_specular_to_metal_rough(d, s)
    d2, s2 = metal_rough_to_diffuse_specular(b2, m2)
    # Appearance is what renders; it must survive exactly wherever the inverse is defined.
    ok = (s.mean(1, keepdim=True) > DIELECTRIC_F0 + 1e-3).expand_as(d)
    assert float(ok.double().mean()) > 0.9
    torch.testing.assert_close(d2[ok], d[ok], rtol=0, atol=1e-6)
    torch.testing.assert_close(s2[ok], s[ok], rtol=0, atol=1e-6)
    bright = (base.mean(1, keepdim=True) >= 0.06).expand_as(base)
    torch.testing.assert_close(b2[bright], base[bright], rtol=0, atol=1e-6)


# --------------------------------------------------------------------------- packed layouts
def test_network_layout_round_trips():
    m = random_svbrdf(seed=5)
    # Normals within the ×3 slope range survive to_network → from_network.
    gen = torch.Generator().manual_seed(6)
    m.normal = random_normals(2, 8, 8, gen, max_slope=2.9)
    out = m.to_network()
    assert out.shape == (2, 9, 8, 8)
    assert float(out.abs().max()) <= 1
    back = Svbrdf.from_network(out)
    for name, t in m.items():
        torch.testing.assert_close(getattr(back, name), t, rtol=0, atol=1e-5, msg=name)
    # And the other way round: raw tanh outputs → maps → the same 9 channels.
    raw = torch.rand(2, 9, 8, 8, generator=gen) * 2 - 1
    torch.testing.assert_close(Svbrdf.from_network(raw).to_network(), raw, rtol=0, atol=1e-5)
    # Channel order [n_x, n_y | d(3) | r | s(3)]: a pure red diffuse ends up in channel 2.
    red = Svbrdf.constant(1, 1, 1, diffuse=(1.0, 0.0, 0.0), specular=0.0, roughness=1.0)
    torch.testing.assert_close(
        red.to_network().flatten(), torch.tensor([0, 0, 1, -1, -1, 1, -1, -1, -1.0])
    )


def test_network_layout_saturates_steep_normals():
    steep = torch.nn.functional.normalize(torch.tensor([4.0, 0.0, 1.0]), dim=0).view(1, 3, 1, 1)
    m = Svbrdf.constant(1, 1, 1)
    m.normal = steep
    assert float(m.to_network()[0, 0]) == 1.0  # atan(3) ≈ 72° is the steepest encodable tilt


def test_packed12_round_trip():
    m = random_svbrdf(seed=7)
    x = m.to_packed12()
    assert x.shape == (2, 12, 8, 8)
    torch.testing.assert_close(x[:, 6], x[:, 8])  # three roughness copies
    back = Svbrdf.from_packed12(x)
    for name, t in m.items():
        torch.testing.assert_close(getattr(back, name), t, rtol=0, atol=1e-6, msg=name)
    torch.testing.assert_close(x[:, 3:6], m.diffuse * 2 - 1)
    with pytest.raises(SwatchError, match="12"):
        Svbrdf.from_packed12(x[:, :9])


# --------------------------------------------------------------------------- mixing, resize
@pytest.mark.parametrize("alpha", [0.0, 0.37, 1.0, "map"])
def test_mix_of_identical_materials_is_identity(alpha):
    m = random_svbrdf(seed=8)
    if alpha == "map":
        alpha = torch.rand(2, 1, 8, 8, generator=torch.Generator().manual_seed(9))
    out = mix(m, m.clone(), alpha)
    for name, t in m.items():
        torch.testing.assert_close(getattr(out, name), t, rtol=0, atol=1e-6, msg=name)


def test_mix_endpoints_and_midpoint():
    a, b = random_svbrdf(seed=10), random_svbrdf(seed=11)
    for name, t in mix(a, b, 1.0).items():
        torch.testing.assert_close(t, getattr(a, name), rtol=0, atol=1e-6, msg=name)
    for name, t in mix(a, b, 0.0).items():
        torch.testing.assert_close(t, getattr(b, name), rtol=0, atol=1e-6, msg=name)
    half = mix(a, b, 0.25)
    torch.testing.assert_close(half.diffuse, 0.25 * a.diffuse + 0.75 * b.diffuse)
    torch.testing.assert_close(half.normal.norm(dim=1), torch.ones(2, 8, 8))


@pytest.mark.parametrize("size", [(4, 4), (16, 16), (5, 12), (3, 9)])
def test_resize_keeps_unit_normals_and_ranges(size):
    m = random_svbrdf(h=8, w=8, seed=12)
    r = m.resize(*size)
    assert (r.height, r.width) == size
    torch.testing.assert_close(r.normal.norm(dim=1), torch.ones(2, *size), rtol=0, atol=1e-6)
    r.validate()


def test_resize_constant_material_is_constant():
    m = Svbrdf.constant(1, 8, 8, diffuse=(0.2, 0.4, 0.6), specular=0.1, roughness=0.3)
    r = m.resize(3, 13)
    torch.testing.assert_close(r.diffuse[0, :, 1, 5], torch.tensor([0.2, 0.4, 0.6]))
    torch.testing.assert_close(float(r.roughness.mean()), 0.3)
