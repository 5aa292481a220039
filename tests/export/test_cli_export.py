"""The export, view and preview commands on a saved material folder (the shape of a demo result)."""

from __future__ import annotations

import json

import pytest

from swatch.cli import main
from swatch.color import linear_to_srgb
from swatch.export import FORMATS
from swatch.export.gltf import read_glb
from swatch.materials import save_material
from swatch.readers import load_material
from swatch.readers.export_folder import read_export

pytestmark = pytest.mark.usefixtures("single_thread")


@pytest.fixture
def result_dir(tmp_path, make_material):
    """A material written by ``save_material``, as ``swatch transfer``/``demo`` write results."""
    return save_material(make_material(h=40, w=56, fits=False), tmp_path / "result")


@pytest.mark.parametrize(
    "fmt", ["gltf", "mtlx", "usd", "usdz", "unreal", "unity", "hdrp", "blender"]
)
def test_export_every_format_loads_back(tmp_path, result_dir, fmt, capsys):
    out = tmp_path / {"gltf": "out.glb", "usdz": "out.usdz"}.get(fmt, f"out_{fmt}")
    assert (
        main(["export", str(result_dir), "--format", fmt, "-o", str(out), "--name", "Result"]) == 0
    )
    assert "wrote" in capsys.readouterr().out
    original = load_material(result_dir)
    if fmt == "usdz":
        back_m = load_material(out)
        back = {"roughness": back_m.roughness, "normal": back_m.normal, "diffuse": back_m.diffuse}
    else:
        back = read_glb(out) if fmt == "gltf" else read_export(out)
    assert float((back["roughness"] - original.roughness).abs().max()) <= 0.51 / 255
    assert float((back["normal"] * original.normal).sum(1).min()) > 0.9998
    if "diffuse" in back:
        err = (linear_to_srgb(back["diffuse"]) - linear_to_srgb(original.diffuse)).abs().max()
        assert float(err) <= 1.01 / 255
    if fmt not in ("gltf", "usdz"):
        assert json.loads((out / "export.json").read_text())["name"] == "Result"


def test_export_all_writes_every_target_atomically(tmp_path, result_dir, capsys):
    out = tmp_path / "all"
    assert main(["export", str(result_dir), "--format", "all", "-o", str(out), "--size", "32"]) == 0
    lines = [x for x in capsys.readouterr().out.splitlines() if x.startswith("wrote")]
    assert len(lines) == len(FORMATS)  # one summary line per target
    for fmt, line in zip(sorted(FORMATS), sorted(lines), strict=True):
        assert f"({fmt}, " in line
    # The default name is the material folder's: files are <name>_<Map>.<ext>.
    assert (out / "gltf" / "result.glb").is_file() and (out / "usdz" / "result.usdz").is_file()
    assert (out / "hdrp" / "result_MaskMap.png").is_file()
    assert (out / "blender" / "result_BaseColor.png").is_file()
    for fmt in ("mtlx", "usd", "unreal", "unity", "hdrp", "blender"):
        back = read_export(out / fmt)
        assert back["roughness"].shape[-1] == 32, fmt
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no staging left
    # A failing target leaves nothing: EXR cannot go into glTF, so nothing is written at all.
    code = main(
        [
            "export",
            str(result_dir),
            "--format",
            "all",
            "-o",
            str(tmp_path / "x"),
            "--texture-format",
            "exr",
        ]
    )
    assert code == 2 and "glTF" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
    # Replacing needs --force, and replaces the whole set.
    assert main(["export", str(result_dir), "--format", "all", "-o", str(out)]) == 2
    assert (
        main(
            ["export", str(result_dir), "--format", "all", "-o", str(out), "--force", "--name", "B"]
        )
        == 0
    )
    assert (out / "unity" / "B_Albedo.png").is_file()
    assert not (out / "unity" / "result_Albedo.png").exists()


def test_export_all_is_atomic_when_a_writer_fails(tmp_path, result_dir, monkeypatch):
    from swatch.errors import SwatchError
    from swatch.export import engines, export_material

    def broken(*args, **kwargs):
        raise SwatchError("disk full")

    monkeypatch.setattr(engines, "write_hdrp", broken)
    with pytest.raises(SwatchError, match="disk full"):
        export_material(load_material(result_dir), tmp_path / "all", "all")
    assert list(tmp_path.iterdir()) == [result_dir]


def test_gltf_json_from_the_command_line(tmp_path, result_dir, capsys):
    out = tmp_path / "scene" / "wall.gltf"
    assert (
        main(["export", str(result_dir), "--format", "gltf", "-o", str(out), "--name", "Wall"]) == 0
    )
    assert (out.parent / "Wall_BaseColor.png").is_file() and (out.parent / "wall.bin").is_file()
    back = load_material(out)
    assert float((back.roughness - load_material(result_dir).roughness).abs().max()) <= 0.51 / 255


def test_export_errors_are_one_line(tmp_path, result_dir, capsys):
    out = tmp_path / "u"
    assert main(["export", str(result_dir), "--format", "unreal", "-o", str(out)]) == 0
    capsys.readouterr()
    assert main(["export", str(result_dir), "--format", "unreal", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--force" in err
    assert (
        main(
            [
                "export",
                str(result_dir),
                "--format",
                "unreal",
                "-o",
                str(out),
                "--force",
                "--size",
                "32",
            ]
        )
        == 0
    )
    assert json.loads((out / "export.json").read_text())["size"] == [32, 23]
    assert (
        main(["export", str(tmp_path / "nope"), "--format", "gltf", "-o", str(tmp_path / "n.glb")])
        == 2
    )
    assert (
        main(
            [
                "export",
                str(result_dir),
                "--format",
                "gltf",
                "-o",
                str(tmp_path / "n.glb"),
                "--texture-format",
                "exr",
            ]
        )
        == 2
    )
    assert "exr" in capsys.readouterr().err
    assert not (tmp_path / "n.glb").exists()


def test_view_and_preview(tmp_path, result_dir, capsys, monkeypatch):
    (tmp_path / "cwd").mkdir()
    monkeypatch.chdir(tmp_path / "cwd")
    page = tmp_path / "v.html"
    assert main(["view", str(result_dir), "-o", str(page), "--no-open", "--size", "32"]) == 0
    assert page.is_file() and "swatchViewer" in page.read_text()
    before = sorted(p.name for p in result_dir.iterdir())
    assert main(["view", str(result_dir), "--no-open"]) == 0
    # Without -o the page lands in the current folder; the material folder stays as it was.
    assert (tmp_path / "cwd" / "result_viewer.html").is_file()
    assert sorted(p.name for p in result_dir.iterdir()) == before
    assert main(["view", str(result_dir), "--no-open"]) == 2  # exists: needs --force
    gif = tmp_path / "relight.gif"
    assert main(["preview", str(result_dir), "-o", str(gif), "--frames", "4", "--size", "32"]) == 0
    assert gif.is_file() and (tmp_path / "relight_sheet.png").is_file()
    assert (
        main(
            [
                "preview",
                str(result_dir),
                "-o",
                str(tmp_path / "r.gif"),
                "--no-sheet",
                "--frames",
                "2",
            ]
        )
        == 0
    )
    assert not (tmp_path / "r_sheet.png").exists()
    assert main(["preview", str(result_dir), "-o", str(tmp_path / "r.webm")]) == 2
