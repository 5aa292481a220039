"""Transfers above the streaming threshold: the same maps, written as strips."""

import numpy as np
import pytest

from swatch.images.decode import read_image
from swatch.materials import save_material, save_material_rows
from swatch.outputs import write_image
from swatch.pipeline import run_transfer
from swatch.readers import load_material
from swatch.render.scenes import render_input
from swatch.synth.procedural import generate

MAPS = ("normal", "diffuse", "specular", "roughness", "basecolor", "metallic")


@pytest.fixture
def photo_file(tmp_path):
    import torch

    from swatch.color import linear_to_srgb

    gt = generate(3, size=(300, 280))
    photo = render_input(gt, torch.Generator().manual_seed(0), augment=False)
    path = write_image(linear_to_srgb(photo[0]), tmp_path / "photo.png")
    return path, [gt.crop(0, 0, 64, 64).clone()]


@pytest.mark.parametrize("keep", ["off", "on"])
def test_streamed_transfer_writes_the_in_memory_maps(
    photo_file, tiny_weights, tmp_path, single_thread, keep, monkeypatch
):
    import swatch.methods.net as net_method

    photo, ex = photo_file
    # Streamed photos are tiled: the in-memory path is tiled too to give the same maps.
    monkeypatch.setattr(net_method, "WHOLE_IMAGE_PIXELS", 0)
    kw = dict(
        do_finetune=False,
        method="net",
        weights=tiny_weights(),
        tile=256,
        overlap=128,
        runtime="torch",
    )
    kw |= dict(keep_pretrained_normals=keep)
    whole = run_transfer(photo, ex, stream_pixels=None, **kw)
    streamed = run_transfer(photo, ex, stream_pixels=1000, **kw)  # threshold lowered
    assert whole.streamed is None and streamed.svbrdf is None
    assert whole.info["inference"] == streamed.info["inference"] == "tiles"
    maps = streamed.streamed
    assert (maps.height, maps.width) == (300, 280)
    save_material(whole.svbrdf, tmp_path / "whole")
    small = save_material_rows(maps.rows(), tmp_path / "streamed", 300, 280, preview_side=64)
    assert "inference_s" in streamed.info["timings"] and streamed.info["streamed"]
    assert max(small.height, small.width) <= 64
    for name in MAPS:
        a = read_image(tmp_path / "whole" / f"{name}.png")
        b = read_image(tmp_path / "streamed" / f"{name}.png")
        # Photo bands may differ from the whole photo in the last float32 bit (see PhotoRows):
        # at most one level, and almost never.
        assert np.abs(a - b).max() <= 1 / 255 + 1e-6, name
        assert (a != b).mean() < 1e-3, name
    assert streamed.info["exposure"] == whole.info["exposure"]
    assert load_material(tmp_path / "streamed").height == 300


@pytest.mark.parametrize("whole_pixels", [None, 0], ids=["whole", "tiles"])
def test_onnx_runtime_gives_the_torch_maps_within_one_level(
    photo_file, tiny_weights, monkeypatch, whole_pixels
):
    import swatch.methods.net as net_method

    pytest.importorskip("onnxruntime")
    pytest.importorskip("onnx")
    if whole_pixels is not None:
        monkeypatch.setattr(net_method, "WHOLE_IMAGE_PIXELS", whole_pixels)
    photo, ex = photo_file
    kw = dict(do_finetune=False, method="net", weights=tiny_weights(), tile=256, overlap=128)
    a = run_transfer(photo, ex, runtime="torch", **kw)
    b = run_transfer(photo, ex, runtime="onnx", **kw)
    assert b.info["runtime"] == "onnx"
    assert b.info["inference"] == ("whole" if whole_pixels is None else "tiles")
    for name in ("normal", "diffuse", "roughness", "specular"):
        diff = (getattr(a.svbrdf, name) - getattr(b.svbrdf, name)).abs().max()
        assert float(diff) < 1 / 255, name


def test_unknown_runtime_is_refused_naming_the_parameter(photo_file):
    from swatch.errors import ParameterError

    with pytest.raises(ParameterError, match="runtime"):
        run_transfer(*photo_file, do_finetune=False, runtime="tensorrt")


def test_large_maps_read_for_a_small_size_are_box_filtered(tmp_path, monkeypatch):
    import swatch.readers.folder as folder_reader
    from swatch.maps import Svbrdf

    sv = generate(5, size=(256, 192))
    save_material(sv, tmp_path / "m")
    full = load_material(tmp_path / "m", size=32)
    monkeypatch.setattr(folder_reader, "SHRINK_ON_READ_PIXELS", 1000)
    shrunk = load_material(tmp_path / "m", size=32)
    assert isinstance(shrunk, Svbrdf) and (shrunk.height, shrunk.width) == (full.height, full.width)
    # Box-filtering the encoded values first differs from resampling linear values by little.
    assert float((shrunk.diffuse - full.diffuse).abs().mean()) < 0.02
    assert float((shrunk.roughness - full.roughness).abs().mean()) < 0.02


def test_cli_streams_above_the_threshold(photo_file, tiny_weights, tmp_path, monkeypatch):
    import json

    import swatch.pipeline as pipeline
    from swatch.cli import main

    photo, ex = photo_file
    save_material(ex[0], tmp_path / "ex")
    monkeypatch.setattr(pipeline, "STREAM_PIXELS", 1000)  # the CLI reads it at each call
    out = tmp_path / "out"
    args = ["transfer", str(photo), "-e", str(tmp_path / "ex"), "-o", str(out), "--method", "net"]
    args += ["--iterations", "0", "--weights", str(tiny_weights()), "--tile", "256"]
    args += ["--overlap", "128", "--runtime", "torch"]
    assert main(args) == 0
    meta = json.loads((out / "material.json").read_text())
    assert meta["width"] == 280 and meta["height"] == 300
    assert meta["metadata"]["streamed"] is True and "inference_s" in meta["metadata"]["timings"]
    for name in (*MAPS, "preview.png", "render_top.png"):
        assert (out / (name if name.endswith(".png") else f"{name}.png")).is_file(), name
    assert read_image(out / "diffuse.png").shape == (300, 280, 3)


def test_cli_streams_the_default_method_and_matches_the_whole_photo(
    photo_file, tmp_path, monkeypatch
):
    """The patch method streams a large photo band by band; the band layout depends only on
    the photo's size, so its maps equal those of the same photo read whole."""
    import json

    import swatch.pipeline as pipeline
    from swatch.cli import main

    photo, ex = photo_file
    save_material(ex[0], tmp_path / "ex")
    base = ["transfer", str(photo), "-e", str(tmp_path / "ex")]
    assert main([*base, "-o", str(tmp_path / "whole")]) == 0
    monkeypatch.setattr(pipeline, "STREAM_PIXELS", 1000)
    assert main([*base, "-o", str(tmp_path / "streamed")]) == 0
    meta = json.loads((tmp_path / "streamed" / "material.json").read_text())["metadata"]
    assert meta["streamed"] is True and meta["method"] == "patch"
    whole = json.loads((tmp_path / "whole" / "material.json").read_text())["metadata"]
    assert "streamed" not in whole
    for name in MAPS:
        a = read_image(tmp_path / "whole" / f"{name}.png")
        b = read_image(tmp_path / "streamed" / f"{name}.png")
        assert abs(a - b).max() <= 1 / 255 + 1e-6, name


def test_full_size_export_that_cannot_fit_asks_for_a_size(tmp_path, monkeypatch, capsys):
    import swatch.cli.material
    from swatch.cli import main

    save_material(generate(1, size=(32, 32)), tmp_path / "m")
    # As if the material were huge.
    monkeypatch.setattr(swatch.cli.material, "_EXPORT_BYTES_PER_PX", 10**15)
    args = ["export", str(tmp_path / "m"), "--format", "gltf", "-o", str(tmp_path / "m.glb")]
    assert main(args) == 2
    assert "--size" in capsys.readouterr().err
    assert not (tmp_path / "m.glb").exists()


def test_cli_streams_a_photo_with_regions_and_matches_the_whole_photo(
    photo_file, tmp_path, monkeypatch
):
    """Regions constrain the patch method's matches on a streamed photo too (read at the
    preview's size — here the photo's own — and dithered band by band), as on the whole photo."""
    import json

    import torch

    import swatch.pipeline as pipeline
    from swatch.cli import main

    photo, ex = photo_file
    other = generate(8, size=(64, 64))
    save_material(ex[0], tmp_path / "ex0")
    save_material(other, tmp_path / "ex1")
    # Exemplar 1 on the left, exemplar 2 on the right, a 24-px soft edge between.
    t = ((torch.arange(280, dtype=torch.float32) - 128) / 24).clamp(0, 1).view(1, 1, 280)
    masks = []
    for i, m in enumerate([1 - t, t]):
        masks += ["--mask", str(write_image(m.expand(1, 300, 280), tmp_path / f"m{i}.png"))]
    base = ["transfer", str(photo), "-e", str(tmp_path / "ex0"), "-e", str(tmp_path / "ex1")]
    base += masks
    assert main([*base, "-o", str(tmp_path / "whole")]) == 0
    monkeypatch.setattr(pipeline, "STREAM_PIXELS", 1000)
    assert main([*base, "-o", str(tmp_path / "streamed")]) == 0
    meta = json.loads((tmp_path / "streamed" / "material.json").read_text())["metadata"]
    whole = json.loads((tmp_path / "whole" / "material.json").read_text())["metadata"]
    assert meta["streamed"] is True and "streamed" not in whole
    assert meta["regions"]["constraint"] == whole["regions"]["constraint"] == "matching"
    for name in MAPS:
        a = read_image(tmp_path / "whole" / f"{name}.png")
        b = read_image(tmp_path / "streamed" / f"{name}.png")
        assert abs(a - b).max() <= 1 / 255 + 1e-6, name
    # The two exemplars' roughness differs, and each side shows its own.
    r = read_image(tmp_path / "streamed" / "roughness.png")
    r0, r1 = float(ex[0].roughness.mean()), float(other.roughness.mean())
    left, right = float(r[:, :100].mean()), float(r[:, -100:].mean())
    assert abs(left - r0) < abs(left - r1) and abs(right - r1) < abs(right - r0)
