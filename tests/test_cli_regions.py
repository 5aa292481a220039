"""``swatch transfer --regions/--mask`` and the assignment it writes, at the CLI level.

Bad masks end like every user error (exit 2, one ``error:`` line naming the file or flag,
nothing written) and are refused before fine-tuning starts; every transfer writes
``assignment.png`` and ``confidence.png``, which read back as a regions image, and ``swatch
view`` lays them over the material. Networks are tiny (``ngf=4``), photos 64 px.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

import swatch.methods.net
import swatch.pipeline
import swatch.train.finetune
from swatch.cli import main
from swatch.cli.root import EXIT_USER_ERROR
from swatch.color import linear_to_srgb
from swatch.export.viewer import read_viewer_data
from swatch.materials import save_material
from swatch.net.unet import NetConfig, SvbrdfUNet
from swatch.net.weights import save_weights
from swatch.outputs import write_image
from swatch.regions.masks import PALETTE
from swatch.render import render_input
from swatch.synth.procedural import generate
from swatch.train.losses import make_loss

pytestmark = pytest.mark.usefixtures("single_thread")

SIZE = 64


@pytest.fixture(scope="module")
def assets(tmp_path_factory) -> dict:
    root = tmp_path_factory.mktemp("regions")
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        a, b = generate(3, SIZE, family="bricks"), generate(4, SIZE, family="painted_metal")
        wall = a.clone()
        for name in ("normal", "diffuse", "roughness", "specular"):
            getattr(wall, name)[..., SIZE // 2 :] = getattr(b, name)[..., SIZE // 2 :]
        photo = render_input(wall, torch.Generator().manual_seed(0))
        torch.manual_seed(0)
        out = {
            "root": root,
            "photo": write_image(linear_to_srgb(photo[0]), root / "photo.png"),
            "ex": [save_material(a, root / "a"), save_material(b, root / "b")],
            "weights": save_weights(SvbrdfUNet(NetConfig(ngf=4)), root / "tiny.safetensors"),
        }
    finally:
        torch.set_num_threads(before)
    halves = np.zeros((SIZE, SIZE, 3), np.uint8)
    halves[:, : SIZE // 2] = PALETTE[0]
    halves[:, SIZE // 2 :] = PALETTE[1]
    Image.fromarray(halves).save(root / "halves.png")
    return out


@pytest.fixture
def no_finetune_allowed(monkeypatch):
    """Fail the test if fine-tuning starts: mask errors must come before it."""

    def refuse(*args, **kwargs):
        raise AssertionError("fine-tuning started before the masks were checked")

    monkeypatch.setattr(swatch.methods.net.NetMethod, "_finetune", refuse)


def _transfer(capsys, assets, out: Path, *extra) -> tuple[int, str, str]:
    args = ["transfer", assets["photo"], "-e", assets["ex"][0], "-e", assets["ex"][1]]
    args += ["-o", out, "--weights", assets["weights"], "--iterations", 1, *extra]
    rc = main([str(a) for a in args])
    o, e = capsys.readouterr()
    return rc, o, e


def _refused(rc: int, err: str, out: Path, *needles: str) -> None:
    lines = [line for line in err.splitlines() if line.strip()]
    assert rc == EXIT_USER_ERROR, err
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in err
    for n in needles:
        assert n in lines[0], lines[0]
    assert not out.exists()
    assert not [p.name for p in out.parent.iterdir() if p.name.startswith(f".{out.name}.")]


def _mask(path: Path, cols: slice) -> Path:
    m = np.zeros((SIZE, SIZE), np.uint8)
    m[:, cols] = 255
    Image.fromarray(m).save(path)
    return path


def test_wrong_mask_count_is_one_line_before_any_work(
    capsys, assets, tmp_path, no_finetune_allowed
):
    out = tmp_path / "out"
    m1 = _mask(tmp_path / "m1.png", slice(0, 32))
    rc, _, err = _transfer(capsys, assets, out, "--mask", m1)
    _refused(rc, err, out, "--mask has 1 mask(s) for 2 exemplar(s)", "order of the exemplars")


def test_empty_mask_names_its_file(capsys, assets, tmp_path, no_finetune_allowed):
    out = tmp_path / "out"
    m1 = _mask(tmp_path / "m1.png", slice(0, 32))
    empty = _mask(tmp_path / "empty.png", slice(0, 0))
    rc, _, err = _transfer(capsys, assets, out, "--mask", m1, "--mask", empty)
    _refused(rc, err, out, "empty.png", "exemplar 2 no pixel")


def test_unknown_colour_names_its_file(capsys, assets, tmp_path, no_finetune_allowed):
    out = tmp_path / "out"
    img = np.full((SIZE, SIZE, 3), 128, np.uint8)
    img[:, :20] = PALETTE[0]
    Image.fromarray(img).save(tmp_path / "grey.png")
    rc, _, err = _transfer(capsys, assets, out, "--regions", tmp_path / "grey.png")
    _refused(rc, err, out, "grey.png", "#808080 on", "no regions colour", "grayscale mask")


def test_painted_primaries_are_read_and_the_reading_printed_first(capsys, assets, tmp_path):
    img = np.zeros((SIZE, SIZE, 3), np.uint8)
    img[:, : SIZE // 2] = (255, 0, 0)  # an editor's red and green, not the palette's
    img[:, SIZE // 2 :] = (0, 255, 0)
    Image.fromarray(img).save(tmp_path / "painted.png")
    out = tmp_path / "out"
    rc, _, err = _transfer(
        capsys, assets, out, "--method", "lookup", "--regions", tmp_path / "painted.png"
    )
    assert rc == 0, err
    lines = [line for line in err.splitlines() if line.strip()]
    n = SIZE * SIZE // 2
    a, b = (Path(e).name for e in assets["ex"])
    reading = f"#ff0000 on {n} px → exemplar 1 ({a}); #00ff00 on {n} px → exemplar 2 ({b})"
    assert lines[0] == f"regions: {tmp_path / 'painted.png'}: {reading}", err
    assert sum("regions:" in line for line in lines) == 1
    assignment = np.asarray(Image.open(out / "assignment.png").convert("RGB"))
    assert {tuple(c) for c in assignment[:, : SIZE // 2].reshape(-1, 3)} == {PALETTE[0]}
    assert {tuple(c) for c in assignment[:, SIZE // 2 :].reshape(-1, 3)} == {PALETTE[1]}
    meta = json.loads((out / "material.json").read_text())["metadata"]["regions"]
    assert meta["user"]["reading"] == [
        {"colour": [255, 0, 0], "hex": "#ff0000", "pixels": n, "exemplar": 1},
        {"colour": [0, 255, 0], "hex": "#00ff00", "pixels": n, "exemplar": 2},
    ]
    legend = np.asarray(Image.open(out / "legend.png").convert("RGB"))
    assert legend.shape[0] == 8 + 2 * 40 and tuple(legend[24, 24]) == PALETTE[0]


def test_ambiguous_colours_are_one_line_before_any_work(
    capsys, assets, tmp_path, no_finetune_allowed
):
    img = np.zeros((SIZE, SIZE, 3), np.uint8)
    img[:, : SIZE // 2] = (255, 0, 0)
    img[:, SIZE // 2 :] = PALETTE[0]  # two reds: which one is exemplar 1?
    Image.fromarray(img).save(tmp_path / "reds.png")
    out = tmp_path / "out"
    rc, _, err = _transfer(capsys, assets, out, "--regions", tmp_path / "reds.png")
    n = SIZE * SIZE // 2
    _refused(
        rc,
        err,
        out,
        "reds.png: cannot tell which exemplar each colour is for",
        f"#e6194b on {n} px → exemplar 1 (red), as is #ff0000",
        f"#ff0000 on {n} px → exemplar 1 (red), as is #e6194b",
    )
    assert "regions:" not in err


def test_help_shows_the_palette_in_hex(capsys, monkeypatch):
    from swatch.regions.masks import NAMES, hex_colour

    monkeypatch.setenv("COLUMNS", "400")
    assert main(["transfer", "--help"]) == 0
    out = " ".join(capsys.readouterr().out.split())
    for k, (colour, name) in enumerate(zip(PALETTE, NAMES, strict=True)):
        assert f"{k + 1} {name} {hex_colour(colour)}" in out
    readme = (Path(__file__).parents[1] / "README.md").read_text()
    for colour in PALETTE:
        assert f"`{hex_colour(colour)}`" in readme


def test_regions_and_masks_together_are_refused(capsys, assets, tmp_path, no_finetune_allowed):
    out = tmp_path / "out"
    m = _mask(tmp_path / "m.png", slice(0, 32))
    halves = assets["root"] / "halves.png"
    rc, _, err = _transfer(capsys, assets, out, "--regions", halves, "--mask", m, "--mask", m)
    _refused(rc, err, out, "--regions and masks were both given")


def test_missing_regions_file_is_refused(capsys, assets, tmp_path, no_finetune_allowed):
    out = tmp_path / "out"
    rc, _, err = _transfer(capsys, assets, out, "--regions", tmp_path / "nope.png")
    _refused(rc, err, out, "nope.png")


@pytest.mark.parametrize("method", ["lookup", "net"])
def test_assignment_round_trip(capsys, assets, tmp_path, monkeypatch, method):
    monkeypatch.setattr(swatch.train.finetune, "make_loss", lambda **kw: make_loss())
    first = tmp_path / "first"
    rc, _, err = _transfer(capsys, assets, first, "--method", method)
    assert rc == 0, err
    for name in ("assignment.png", "confidence.png"):
        assert (first / name).is_file()
    assignment = np.asarray(Image.open(first / "assignment.png").convert("RGB"))
    assert assignment.shape == (SIZE, SIZE, 3)
    assert {tuple(c) for c in assignment.reshape(-1, 3)} <= {PALETTE[0], PALETTE[1]}
    meta = json.loads((first / "material.json").read_text())["metadata"]["regions"]
    assert sum(meta["exemplar_area"]) == pytest.approx(1.0)
    assert meta["files"] == {
        "assignment": "assignment.png",
        "confidence": "confidence.png",
        "legend": "legend.png",
    }
    conf = np.asarray(Image.open(first / "confidence.png"))
    assert conf.ndim == 2 and conf.min() >= 127  # two exemplars: the winner holds ≥ half

    # An edited assignment goes back in as --regions (same palette) and is what comes out.
    edited = assignment.copy()
    edited[:, : SIZE // 2] = PALETTE[1]
    edited[:, SIZE // 2 :] = PALETTE[0]
    Image.fromarray(edited).save(tmp_path / "edited.png")
    second = tmp_path / "second"
    rc, _, err = _transfer(
        capsys, assets, second, "--method", method, "--regions", tmp_path / "edited.png"
    )
    assert rc == 0, err
    again = np.asarray(Image.open(second / "assignment.png").convert("RGB"))
    assert np.array_equal(again, edited)
    meta2 = json.loads((second / "material.json").read_text())["metadata"]["regions"]
    assert meta2["exemplar_area"] == pytest.approx([0.5, 0.5])
    assert meta2["user"]["sources"] == [str(tmp_path / "edited.png")]
    assert meta2["assignment_from"].endswith("+user")

    # The viewer of the result offers both overlays.
    rc = main(["view", str(second), "--no-open", "-o", str(second / "viewer.html")])
    assert rc == 0
    assert read_viewer_data(second / "viewer.html")["overlays"] == ["assignment", "confidence"]


def test_regions_with_several_photos_are_refused(capsys, assets, tmp_path, no_finetune_allowed):
    import shutil

    other = shutil.copy(assets["photo"], tmp_path / "other.png")
    out = tmp_path / "out"
    args = ["transfer", assets["photo"], other, "-e", assets["ex"][0], "-e", assets["ex"][1]]
    args += ["-o", out, "--weights", assets["weights"], "--iterations", 1]
    rc = main([str(a) for a in [*args, "--regions", assets["root"] / "halves.png"]])
    _, err = capsys.readouterr()
    # (The parent of the per-photo folders is created before the check, as mkdir -p would.)
    _refused(rc, err, out / "other", "--regions describe one photo, got 2 photos")
    assert not (out / "photo").exists()
