"""Tests of the procedural SVBRDF generator (swatch.synth.procedural)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from swatch.errors import SwatchError
from swatch.maps import Svbrdf
from swatch.render import PointLight, render_input
from swatch.synth import procedural
from swatch.synth.procedural import (
    FAMILIES,
    generate,
    generate_batch,
    height_to_normal,
    sample_family,
)


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    """The generator is tuned for one core; extra threads only add overhead on small fields."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def _maps_equal(a: Svbrdf, b: Svbrdf) -> bool:
    return all(
        torch.equal(getattr(a, n), getattr(b, n))
        for n in ("normal", "diffuse", "roughness", "specular")
    )


def test_at_least_twelve_families():
    assert len(FAMILIES) >= 12
    assert len(set(FAMILIES)) == len(FAMILIES)


@pytest.mark.parametrize("family", FAMILIES)
def test_family_valid_and_deterministic(family):
    a = generate(3, 64, family)
    b = generate(3, 64, family)
    a.validate()
    assert a.normal.shape == (1, 3, 64, 64) and a.roughness.shape == (1, 1, 64, 64)
    assert _maps_equal(a, b)
    c = generate(4, 64, family)
    assert not torch.equal(a.diffuse, c.diffuse)


@pytest.mark.parametrize("family", FAMILIES)
def test_odd_sizes(family):
    i = FAMILIES.index(family)
    for size in (8, [37, 100, (48, 80), (90, 33)][i % 4]):
        for tileable in (False, True):
            m = generate(i, size, family, tileable=tileable).validate()
            h, w = (size, size) if isinstance(size, int) else size
            assert (m.height, m.width) == (h, w)


@pytest.mark.parametrize(
    ("family", "size"), [("stone", 256), ("fabric", 256), ("rusty_metal", 512)]
)
def test_larger_sizes(family, size):
    m = generate(11, size, family).validate()
    assert m.height == size


def test_value_ranges_are_plausible():
    """Linear albedo stays in a realistic range, metals are dark-diffuse with high specular."""
    for s in range(6):
        m = generate(s, 64, "brushed_metal")
        assert float(m.specular.mean()) > 0.4
        assert float(m.diffuse.mean()) < 0.1
        d = generate(s, 64, "concrete")
        assert float(d.specular.max()) < 0.1
        assert 0.02 < float(d.diffuse.mean()) < 0.8
        assert float(d.diffuse.max()) <= 0.9 + 1e-6


def test_seed_determines_family():
    fams = {sample_family(s) for s in range(200)}
    assert len(fams) == len(FAMILIES)  # weighted draw reaches every family
    assert sample_family(7) == sample_family(7)
    a = generate(7, 32)
    b = generate(7, 32, sample_family(7))
    assert _maps_equal(a, b)


def test_batch():
    m = generate_batch([1, 2, 3], 32)
    assert m.batch == 3
    assert _maps_equal(m.index(1), generate(2, 32))
    with pytest.raises(SwatchError):
        generate_batch([], 32)


def test_bad_arguments():
    with pytest.raises(SwatchError, match="unknown material family"):
        generate(0, 32, "plutonium")
    with pytest.raises(SwatchError, match="at least 8x8"):
        generate(0, 4)


def _edge_jump(t: torch.Tensor) -> float:
    """Jump across the left/right and top/bottom wrap, relative to the largest jump between two
    interior columns (rows): patterns with sharp edges (grout) have large interior jumps."""
    cols = (t.roll(-1, -1) - t).abs().mean(dim=(0, 1, 2))
    rows = (t.roll(-1, -2) - t).abs().mean(dim=(0, 1, 3))
    return max(
        float(cols[-1] / cols[:-1].max().clamp_min(1e-6)),
        float(rows[-1] / rows[:-1].max().clamp_min(1e-6)),
    )


@pytest.mark.parametrize("family", FAMILIES)
def test_tileable_wraps(family):
    for s in range(2):
        t = generate(s, 96, family, tileable=True)
        for name in ("diffuse", "normal", "roughness"):
            # Across the wrap a tileable map changes no more than across a pattern edge inside
            # (a seam may coincide with a grout line or plank end, hence the margin).
            assert _edge_jump(getattr(t, name)) < 1.6, (name, s)


def _corr(a: torch.Tensor, b: torch.Tensor) -> float:
    a, b = a - a.mean(), b - b.mean()
    return float((a * b).sum() / ((a * a).sum().sqrt() * (b * b).sum().sqrt() + 1e-12))


def _seam_decorrelation(m: Svbrdf) -> float:
    """How much less the first and last column (row) correlate than two adjacent ones."""
    x = torch.cat([m.diffuse, m.normal[:, :2], m.roughness], 1)[0]
    x = x - x.mean(dim=(1, 2), keepdim=True)
    out = 0.0
    for axis in (2, 1):
        first = x.select(axis, 0)
        out += _corr(first, x.select(axis, 1)) - _corr(first, x.select(axis, -1))
    return out / 2


def test_tileable_seams_are_continuous_in_aggregate():
    """Edge pixels of a tileable material correlate across the wrap like neighbours do; those
    of a non-tileable one do not (so the per-family check above can fail)."""
    tiled = [_seam_decorrelation(generate(i, 96, f, tileable=True)) for i, f in enumerate(FAMILIES)]
    plain = [
        _seam_decorrelation(generate(i, 96, f, tileable=False)) for i, f in enumerate(FAMILIES)
    ]
    mean_t, mean_p = sum(tiled) / len(tiled), sum(plain) / len(plain)
    assert mean_t < 0.15, tiled
    assert mean_p > mean_t + 0.2, (mean_t, mean_p)


def _bump(size: int = 64, sigma: float = 10.0) -> torch.Tensor:
    r = torch.arange(size, dtype=torch.float32) - (size - 1) / 2
    yy, xx = torch.meshgrid(r, r, indexing="ij")
    return (torch.exp(-(xx**2 + yy**2) / (2 * sigma**2)) * 15.0).view(1, 1, size, size)


def test_normal_orientation_ramp():
    """A ramp rising towards the bottom (h grows with the row index) faces +y (up), and one
    rising to the right faces −x."""
    rows = torch.arange(16.0).view(1, 1, 16, 1).expand(1, 1, 16, 16) * 0.5
    n = height_to_normal(rows)[:, :, 1:-1, 1:-1]  # borders use one-sided (halved) slopes
    expected = 0.5 / math.sqrt(1.25)
    assert torch.allclose(n[:, 1], torch.full_like(n[:, 1], expected), atol=1e-5)
    assert float(n[:, 0].abs().max()) < 1e-6
    cols = torch.arange(16.0).view(1, 1, 1, 16).expand(1, 1, 16, 16) * 0.5
    n = height_to_normal(cols)[:, :, 1:-1, 1:-1]
    assert torch.allclose(n[:, 0], torch.full_like(n[:, 0], -expected), atol=1e-5)
    assert torch.allclose(n.norm(dim=1), torch.ones(1, 14, 14), atol=1e-5)


def test_normal_orientation_rendered():
    """Under a light from +y (the top of the image), the upper flank of a bump is brighter."""
    size = 64
    normal = height_to_normal(_bump(size))
    m = Svbrdf.constant(1, size, size, diffuse=0.5, roughness=0.8)
    m.normal = normal
    light = PointLight(torch.tensor([[[0.0, 1.5, 1.0]]]), torch.full((1, 1, 1), 5.0))
    flat = Svbrdf.constant(1, size, size, diffuse=0.5, roughness=0.8)
    img = render_input(m, light=light, augment=False, noise=False, bits=None)
    ref = render_input(flat, light=light, augment=False, noise=False, bits=None)
    ratio = (img / ref.clamp_min(1e-6)).mean(1)[0]
    c = size // 2
    upper = float(ratio[c - 14 : c - 4, c - 5 : c + 5].mean())
    lower = float(ratio[c + 4 : c + 14, c - 5 : c + 5].mean())
    assert upper > 1.05 * lower
    # and the tilt of the flank is about what the height's slope says
    slope = float((_bump(size)[0, 0, c - 10, c] - _bump(size)[0, 0, c - 12, c]) / 2)
    tilt = math.degrees(math.atan(slope))
    measured = math.degrees(math.acos(float(normal[0, 2, c - 11, c])))
    assert abs(measured - tilt) < 1.0


def test_finish_keeps_orientation_and_hits_target_tilt():
    """The generator's post-processing (random rot90/mirror, bump scaling) turns a centred bump
    into normals whose upper flank faces +y, with the requested RMS tilt."""
    size = 64
    for seed in range(4):
        ctx = procedural._Ctx(np.random.default_rng(seed), size, size, False)
        layers = procedural._Layers(
            _bump(size)[0, 0].clone(),
            torch.full((3, size, size), 0.5),
            torch.full((size, size), 0.5),
            torch.full((3, size, size), 0.04),
            tilt=20.0,
        )
        m = procedural._finish(ctx, layers)
        c = size // 2
        assert float(m.normal[0, 1, c - 10, c]) > 0.1  # above the peak: faces up
        assert float(m.normal[0, 1, c + 10, c]) < -0.1
        assert float(m.normal[0, 0, c, c - 10]) < -0.1  # left of the peak: faces left
        slope = (m.normal[0, 0] ** 2 + m.normal[0, 1] ** 2).sqrt() / m.normal[0, 2]
        rms = math.degrees(math.atan(float((slope**2).mean().sqrt())))
        assert abs(rms - 20.0) < 1.5


def test_rms_tilt_is_size_independent():
    a = generate(9, 128, "cobbles")
    b = generate(9, 256, "cobbles")
    ta = torch.rad2deg(torch.acos(a.normal[:, 2])).mean()
    tb = torch.rad2deg(torch.acos(b.normal[:, 2])).mean()
    assert abs(float(ta - tb)) < 0.35 * float(ta)


def test_rust_relief_follows_rust_colour():
    """Dark rust lies low (corrosion pits), like the crevices that _cavity_darkening darkens in
    every family: relief correlates with the rust's luminance, so the prior is taught neither
    bumps that no cue reveals nor a rust-only exception to the cavity cue."""
    for seed in range(8):
        c = procedural._Ctx(np.random.default_rng(seed), 128, 128, False)
        _, albedo, relief = procedural._rust_layer(c, 0.5)
        lum = albedo.mean(0).flatten()
        corr = float(torch.corrcoef(torch.stack([lum, relief.flatten()]))[0, 1])
        assert corr > 0.25, (seed, corr)  # was near 0 (either sign) with an independent relief


@pytest.mark.parametrize("family", ["rusty_metal", "painted_metal"])
def test_rust_lies_below_the_surrounding_surface(family, monkeypatch):
    """Rust patches on bare steel are pits, as rust in the chips of painted metal lies below the
    paint: one look, one step, in both families (a raised patch was read inside out)."""
    masks = []
    original = procedural._rust_layer

    def recording(c, coverage):
        out = original(c, coverage)
        masks.append(out[0])
        return out

    monkeypatch.setattr(procedural, "_rust_layer", recording)
    done = 0
    for seed in range(40):
        masks.clear()
        ctx = procedural._Ctx(np.random.default_rng(seed), 128, 128, False)
        layers = procedural._FAMILY_FUNCS[family](ctx)
        if not masks:
            continue  # painted metal without rust under the paint
        rust, other = masks[0] > 0.8, masks[0] < 0.2
        if family == "painted_metal":
            rust &= layers.roughness > 0.85  # visible in a chip (paint roughness <= 0.68)
            other = ~rust
        if rust.float().mean() < 0.05 or other.float().mean() < 0.05:
            continue
        assert float(layers.height[rust].mean()) < float(layers.height[other].mean()), seed
        done += 1
    assert done >= 5
