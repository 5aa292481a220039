"""Tests for swatch.materials: writing the swatch layout, save/load round trips, atomicity."""

from __future__ import annotations

import errno
import json
import shutil
import time

import numpy as np
import pytest
import torch

import swatch.materials as materials
from swatch.color import linear_to_srgb, quantize, srgb_to_linear
from swatch.errors import SwatchError
from swatch.images.decode import read_image
from swatch.maps import (
    Svbrdf,
    decode_normal,
    diffuse_specular_to_metal_rough,
    encode_normal,
    metal_rough_to_diffuse_specular,
)
from swatch.materials import save_material
from swatch.readers import load_material, load_material_with_report

pytestmark = pytest.mark.usefixtures("single_thread")


def _random_material(h: int = 24, w: int = 20, seed: int = 0) -> Svbrdf:
    g = torch.Generator().manual_seed(seed)
    n = torch.randn(1, 3, h, w, generator=g) * 0.4
    n[:, 2] = n[:, 2].abs() + 0.5
    n = n / n.norm(dim=1, keepdim=True)
    base = torch.rand(1, 3, h, w, generator=g)
    metal = (torch.rand(1, 1, h, w, generator=g) > 0.5).float()
    d, s = metal_rough_to_diffuse_specular(base, metal)
    return Svbrdf(n, d, torch.rand(1, 1, h, w, generator=g), s)


def test_save_load_round_trip_8bit(tmp_path):
    m = _random_material()
    out = save_material(m, tmp_path / "mat", metadata={"seed": 3, "command": "test"})
    back, report = load_material_with_report(out)
    assert report.layout == "swatch" and report.model == "diffuse-specular"
    step = 1 / 255 + 1e-6
    # Compare in each file's stored encoding, where 8-bit quantisation is at most half a level.
    assert float((linear_to_srgb(back.diffuse) - linear_to_srgb(m.diffuse)).abs().max()) <= step / 2
    assert (
        float((linear_to_srgb(back.specular) - linear_to_srgb(m.specular)).abs().max()) <= step / 2
    )
    assert float((back.roughness - m.roughness).abs().max()) <= step / 2
    assert float((encode_normal(back.normal) - encode_normal(m.normal)).abs().max()) <= step
    ignored = dict(report.ignored)
    assert "basecolor.png" in ignored and "metallic.png" in ignored
    sidecar = json.loads((out / "material.json").read_text())
    assert sidecar["format_version"] == 1 and sidecar["bits"] == 8
    assert (sidecar["width"], sidecar["height"]) == (20, 24)
    assert sidecar["normal_convention"] == "opengl"
    assert sidecar["files"]["diffuse.png"]["colorspace"] == "srgb"
    assert sidecar["files"]["roughness.png"]["colorspace"] == "linear"
    assert sidecar["metadata"] == {"seed": 3, "command": "test"}
    assert sorted(p.name for p in out.iterdir()) == [
        "basecolor.png",
        "diffuse.png",
        "material.json",
        "metallic.png",
        "normal.png",
        "roughness.png",
        "specular.png",
    ]


def test_save_load_round_trip_16bit_exact(tmp_path):
    m = _random_material(seed=1)
    out = save_material(m, tmp_path / "mat16", bits=16)
    back = load_material(out)
    assert read_image(out / "normal.png").dtype == np.float32

    def q16(
        t: torch.Tensor,
    ) -> torch.Tensor:  # the file's levels, rounded in float64 like the writer
        return quantize(t.double(), 16).float()

    exp_d = srgb_to_linear(q16(linear_to_srgb(m.diffuse)))
    exp_s = srgb_to_linear(q16(linear_to_srgb(m.specular)))
    exp_r = q16(m.roughness)
    exp_n = decode_normal(q16(encode_normal(m.normal)))
    for got, exp in (
        (back.diffuse, exp_d),
        (back.specular, exp_s),
        (back.roughness, exp_r),
        (back.normal, exp_n),
    ):
        torch.testing.assert_close(got, exp, rtol=0, atol=2e-6)
    assert float((back.diffuse - m.diffuse).abs().max()) < 5e-5


@pytest.mark.parametrize(
    "folder",
    [
        "ambientcg_via_renderer_rs/Metal049A_1K-JPG",
        "ambientcg_via_simonwadsack/facade",
        "ambientcg_via_simonwadsack/metal",
        "polyhaven_via_edward_h26_personalwebsite/cliff_side",
    ],
)
def test_metal_rough_round_trip_on_shared_materials(shared_data, tmp_path, folder):
    src = shared_data / folder
    if not src.is_dir():
        pytest.skip(
            f"{folder} not in shared data — put the sample materials at ../shared/data beside the repository (or set SWATCH_TEST_DATA)"
        )
    m = load_material(src, size=128)
    out = save_material(m, tmp_path / "saved")
    # A metal-rough-only copy: base colour + metalness + normal + roughness, no diffuse/specular.
    mr = tmp_path / "metal_rough"
    mr.mkdir()
    for name in ("basecolor.png", "metallic.png", "normal.png", "roughness.png"):
        shutil.copy(out / name, mr / name)
    back, report = load_material_with_report(mr)
    assert report.model == "metal-rough" and report.map("metallic").file.name == "metallic.png"
    # 8-bit base colour and metalness: a few levels of error in the re-derived albedos.
    assert float((back.diffuse - m.diffuse).abs().max()) < 0.02
    assert float((back.specular - m.specular).abs().max()) < 0.02
    assert float((back.diffuse - m.diffuse).abs().mean()) < 2e-3
    # The inverse recovers the source base colour and metalness where they are consistent.
    base, metal = diffuse_specular_to_metal_rough(m.diffuse, m.specular)
    saved_metal = torch.from_numpy(read_image(out / "metallic.png")).permute(2, 0, 1)[None]
    torch.testing.assert_close(saved_metal, metal, rtol=0, atol=0.5 / 255 + 1e-6)


def test_save_refuses_existing_and_force_replaces(tmp_path):
    out = save_material(_random_material(seed=2), tmp_path / "mat")
    before = (out / "diffuse.png").read_bytes()
    with pytest.raises(SwatchError, match="already exists") as e:
        save_material(_random_material(seed=3), out)
    assert "\n" not in str(e.value) and "mat" in str(e.value)
    assert (out / "diffuse.png").read_bytes() == before
    save_material(_random_material(seed=3), out, force=True)
    assert (out / "diffuse.png").read_bytes() != before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mat"]  # no temp or old folders left


@pytest.mark.parametrize("force", [False, True])
def test_failed_save_leaves_no_partial_folder(tmp_path, monkeypatch, force):
    target = tmp_path / "mat"
    if force:
        save_material(_random_material(seed=4), target)
        before = {p.name: p.read_bytes() for p in target.iterdir()}
    real = materials.encode_image
    calls = {"n": 0}

    def flaky(image, fh, fmt, bits=8):
        calls["n"] += 1
        if calls["n"] == 3:
            fh.write(b"half a file")
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(image, fh, fmt, bits)

    monkeypatch.setattr(materials, "encode_image", flaky)
    with pytest.raises(SwatchError, match="No space left") as e:
        save_material(_random_material(seed=5), target, force=force)
    assert "\n" not in str(e.value)
    if force:
        assert sorted(p.name for p in tmp_path.iterdir()) == ["mat"]
        assert {p.name: p.read_bytes() for p in target.iterdir()} == before  # old one intact
    else:
        assert list(tmp_path.iterdir()) == []


def test_save_material_argument_errors(tmp_path):
    with pytest.raises(SwatchError, match="batch of 2"):
        save_material(Svbrdf.constant(2, 4, 4), tmp_path / "a")
    with pytest.raises(SwatchError, match="16"):
        save_material(Svbrdf.constant(1, 4, 4), tmp_path / "a", bits=12)
    # Missing parent folders are created (mkdir -p); a file in the way is refused.
    assert save_material(Svbrdf.constant(1, 4, 4), tmp_path / "missing" / "a").is_dir()
    (tmp_path / "file").write_text("x")
    with pytest.raises(SwatchError, match="is not a folder"):
        save_material(Svbrdf.constant(1, 4, 4), tmp_path / "file" / "a")
    with pytest.raises(SwatchError, match="not a folder"):
        save_material(Svbrdf.constant(1, 4, 4), tmp_path / "file", force=True)
    bad = Svbrdf.constant(1, 4, 4)
    bad.diffuse[0, 0, 0, 0] = float("nan")
    with pytest.raises(SwatchError, match="NaN"):
        save_material(bad, tmp_path / "a")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "missing"]


def test_a_failed_map_write_stops_the_queue_at_once():
    """Side by side: once one write fails, no queued write begins, however late the waiting
    thread hears of it. Deterministic: the first write holds its thread until the error has
    reached the caller, so the only free thread is the one that failed."""
    import threading
    from concurrent.futures import ThreadPoolExecutor

    release, begun = threading.Event(), []

    def hold():
        begun.append("hold")
        assert release.wait(10)

    def fail():
        begun.append("fail")
        raise KeyboardInterrupt

    def later(i):
        begun.append(i)

    calls = [hold, fail, *(lambda i=i: later(i) for i in range(4))]
    with ThreadPoolExecutor(2) as pool:
        with pytest.raises(KeyboardInterrupt):
            materials._all_done(pool, calls)
        release.set()
    assert begun == ["hold", "fail"]


def _strips(n: int, width: int = 8, fail_at: int | None = None, made: list | None = None):
    """``n`` 4-row strips of a flat material; raises at strip ``fail_at``; appends each
    strip's index to ``made``."""
    for k in range(n):
        if k == fail_at:
            raise SwatchError("the maker failed")
        buf = np.full((10, 4, width), 0.1 * (k + 1), np.float32)
        buf[0:2], buf[2] = 0.0, 1.0  # normals straight up
        if made is not None:
            made.append(k)
        yield 4 * k, buf


def test_streamed_strips_are_written_in_order(tmp_path):
    """Strips are made one ahead on another thread and written in their order."""
    materials.save_material_rows(_strips(3), tmp_path / "m", 12, 8)
    rough = read_image(tmp_path / "m" / "roughness.png")
    levels = np.unique(np.round(np.asarray(rough).reshape(12, -1)[:, 0] * 255))
    assert list(levels) == [26, 51, 77]  # 0.1, 0.2, 0.3: no strip overwritten by the next


def test_a_failing_strip_maker_leaves_nothing_behind(tmp_path):
    with pytest.raises(SwatchError, match="maker failed"):
        materials.save_material_rows(_strips(3, fail_at=2), tmp_path / "m", 12, 8)
    assert not (tmp_path / "m").exists()


def test_a_failing_writer_stops_the_strip_maker(tmp_path):
    made: list = []
    with pytest.raises(ValueError, match="rows written to a PNG of height 12"):
        # 4-row strips without end for a 12-row material: the fourth is refused.
        materials.save_material_rows(_strips(50, made=made), tmp_path / "m", 12, 8)
    time.sleep(0.2)
    assert len(made) <= 6 and not (tmp_path / "m").exists()  # at most one made ahead
