"""Tests for ``swatch info`` (and the one-line errors every command gives on bad inputs)."""

from __future__ import annotations

import shutil
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
import tifffile
from PIL import Image

from swatch.cli import main
from swatch.images.decode import MAX_SIDE
from swatch.images.png import encode_png16

pytestmark = pytest.mark.usefixtures("single_thread")


def _run(capsys, *args: str) -> tuple[int, str, str]:
    rc = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return rc, out, err


def _table(out: str) -> dict[str, list[str]]:
    """Map name → the whitespace-separated fields of its row in the info table."""
    rows = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) > 2 and parts[0] in (
            "normal",
            "basecolor",
            "diffuse",
            "specular",
            "roughness",
            "metallic",
        ):
            rows[parts[0]] = parts[1:]
    return rows


def _assert_one_line_error(rc: int, err: str, name: str) -> None:
    assert rc == 2
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("error: ") and name in lines[0]


def test_info_names_the_right_file_for_every_map(
    capsys, shared_data, expected_folder, expected_maps
):
    path = shared_data / expected_folder
    if not path.is_dir():
        pytest.skip(
            f"{expected_folder} not in shared data — put the sample materials at ../shared/data beside the repository (or set SWATCH_TEST_DATA)"
        )
    rc, out, err = _run(capsys, "info", path, "--size", "64")
    assert rc == 0, err
    rows = _table(out)
    for name, (fname, channels) in expected_maps[expected_folder].items():
        assert name in rows, (expected_folder, name, out)
        assert rows[name][0] == (fname or "(none)"), (expected_folder, name, out)
        if channels is not None:
            assert " ".join(rows[name][1:]).startswith(channels), (expected_folder, name, out)
    assert (
        rows["basecolor"][len(expected_maps[expected_folder]["basecolor"][1].split()) + 1] == "sRGB"
    )
    assert "warnings:" in out


def test_info_bricks_details(capsys, shared_data):
    path = shared_data / "ambientcg_via_renderer_rs/Bricks102_1K-JPG"
    if not path.is_dir():
        pytest.skip(
            "Bricks102 not in shared data — put the sample materials at ../shared/data beside the repository (or set SWATCH_TEST_DATA)"
        )
    rc, out, _ = _run(capsys, "info", path)
    assert rc == 0
    rows = _table(out)
    assert rows["normal"][:5] == ["Bricks102_1K-JPG_NormalGL.jpg", "RGB", "linear", "1024x512", "8"]
    assert "OpenGL" in rows["normal"]
    assert rows["basecolor"][:5] == ["Bricks102_1K-JPG_Color.jpg", "RGB", "sRGB", "1024x512", "8"]
    assert "Bricks102.png: file name names no map" in out
    assert "Bricks102_1K-JPG_NormalDX.jpg" in out and "layout: ambientCG" in out


def test_info_rosewood_16bit_and_green_roughness(capsys, shared_data):
    path = shared_data / "polyhaven_via_robotlocomotion_models/rosewood_veneer1"
    if not path.is_dir():
        pytest.skip(
            "rosewood not in shared data — put the sample materials at ../shared/data beside the repository (or set SWATCH_TEST_DATA)"
        )
    rc, out, _ = _run(capsys, "info", path, "--size", "64")
    assert rc == 0
    rows = _table(out)
    assert rows["normal"][:5] == [
        "rosewood_veneer1_nor_gl_1k.png",
        "RGB",
        "linear",
        "1024x1024",
        "16",
    ]
    assert rows["roughness"][:2] == ["rosewood_veneer1_rough_1k.png", "G"]
    warnings = out.split("warnings:", 1)[1]
    assert "rosewood_veneer1_rough_1k.png" in warnings and "G" in warnings


def test_info_strip_lists_exemplars(capsys, crane_strip):
    rc, out, _ = _run(capsys, "info", crane_strip)
    assert rc == 0
    assert "2 exemplars of 256x256" in out
    assert "Deschaintre strip" in out
    rows = _table(out)
    assert set(rows) == {"normal", "diffuse", "roughness", "specular"}
    assert all(r[0] == "crane1_example.png" for r in rows.values())
    assert all("linear" in r for r in rows.values())


def test_info_synthetic_rgba_and_16bit(capsys, tmp_material):
    mat = tmp_material("generic")
    h, w = mat.arrays["color"].shape[:2]
    rgba = np.concatenate([mat.arrays["color"], np.full((h, w, 1), 255, np.uint8)], -1)
    Image.fromarray(rgba).save(mat.path / "albedo.png")
    (mat.path / "normal.png").write_bytes(
        encode_png16(mat.arrays["normal"].astype(np.uint16) * 257)
    )
    rc, out, err = _run(capsys, "info", mat.path)
    assert rc == 0, err
    rows = _table(out)
    assert rows["normal"][4] == "16"
    assert "alpha channel dropped" in out
    assert err == ""  # warnings are in the report, not printed twice


# ---------------------------------------------------------------------- one-line CLI errors
def _png_header_only(path: Path, width: int, height: int) -> Path:
    def chunk(tag: bytes, payload: bytes) -> bytes:
        return (
            struct.pack(">I", len(payload))
            + tag
            + payload
            + struct.pack(">I", zlib.crc32(tag + payload))
        )

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    path.write_bytes(
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", ihdr)
        + chunk(b"IDAT", zlib.compress(b"\0" * 8))
        + chunk(b"IEND", b"")
    )
    return path


def _truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


@pytest.mark.parametrize(
    "case",
    [
        "zero-byte",
        "truncated-png",
        "truncated-jpg",
        "text-as-png",
        "wrong-channels",
        "no-colour-map",
        "two-candidates",
        "nan-tiff",
        "bomb",
        "missing",
    ],
)
def test_info_bad_inputs_give_one_line(capsys, tmp_material, tmp_path, case):
    mat = tmp_material("generic")
    folder = mat.path
    target: Path = folder
    if case == "zero-byte":
        bad = folder / "albedo.png"
        bad.write_bytes(b"")
    elif case == "truncated-png":
        bad = folder / "normal.png"
        _truncate(bad)
    elif case == "truncated-jpg":
        (folder / "albedo.png").unlink()
        bad = folder / "albedo.jpg"
        Image.fromarray(mat.arrays["color"]).save(bad, quality=90)
        _truncate(bad)
    elif case == "text-as-png":
        bad = folder / "roughness.png"
        bad.write_text("this is not an image")
    elif case == "wrong-channels":
        (folder / "roughness.png").unlink()
        bad = folder / "roughness.tif"
        tifffile.imwrite(
            bad, np.zeros((24, 32, 6), np.uint8), photometric="minisblack", planarconfig="contig"
        )
    elif case == "no-colour-map":
        (folder / "albedo.png").unlink()
        bad = folder
    elif case == "two-candidates":
        shutil.copy(folder / "albedo.png", folder / "basecolor.png")
        bad = folder / "basecolor.png"
    elif case == "nan-tiff":
        (folder / "roughness.png").unlink()
        bad = folder / "roughness.tif"
        f = np.full((24, 32), 0.5, np.float32)
        f[0, 0] = np.inf
        tifffile.imwrite(bad, f)
    elif case == "bomb":
        bad = _png_header_only(tmp_path / "bomb.png", MAX_SIDE * 2, 8)
        target = bad
    else:
        bad = tmp_path / "no_such_material"
        target = bad
    rc, out, err = _run(capsys, "info", target)
    _assert_one_line_error(rc, err, bad.name)


def test_render_refuses_existing_output(capsys, tmp_material, tmp_path):
    mat = tmp_material("generic")
    out_png = tmp_path / "r.png"
    rc, out, err = _run(capsys, "render", mat.path, "-o", out_png)
    assert rc == 0, err
    assert Image.open(out_png).size == (32, 24)
    before = out_png.read_bytes()
    rc, out, err = _run(capsys, "render", mat.path, "-o", out_png, "--seed", "1")
    _assert_one_line_error(rc, err, "r.png")
    assert out_png.read_bytes() == before
    # Missing parent folders are created (mkdir -p); a file in the way is refused.
    rc, out, err = _run(capsys, "render", mat.path, "-o", tmp_path / "missing" / "r.png")
    assert rc == 0, err
    assert (tmp_path / "missing" / "r.png").is_file()
    rc, out, err = _run(capsys, "render", mat.path, "-o", out_png / "r.png")
    _assert_one_line_error(rc, err, "r.png")
    assert "is not a folder" in err


# ---------------------------------------------------------------------- documents, archives, conventions
def test_info_reads_documents_and_archives(capsys, tmp_path, tmp_material):
    pytest.importorskip("pygltflib")
    import zipfile

    from swatch.export import export_material
    from swatch.readers import load_material

    mat = tmp_material("ambientcg")
    glb = export_material(load_material(mat.path), tmp_path / "m.glb", "gltf", name="m")
    rc, out, err = _run(capsys, "info", glb)
    assert rc == 0, err
    rows = _table(out)
    assert "layout: glTF" in out and rows["normal"][0] == "m.glb#normal"
    assert "OpenGL" in rows["normal"] and "score" in " ".join(rows["normal"])
    archive = tmp_path / "Test_1K-PNG.zip"
    with zipfile.ZipFile(archive, "w") as z:
        for f in mat.path.iterdir():
            z.write(f, f"Test_1K-PNG/{f.name}")
    rc, out, err = _run(capsys, "info", archive, "--size", "16")
    assert rc == 0, err
    assert "from a zip archive" in out and _table(out)["basecolor"][0] == mat.files["color"]


def test_info_normal_convention_option_and_hint(capsys, tmp_material):
    mat = tmp_material("generic")  # normal.png: no GL/DX token, a 2D relief
    rc, out, err = _run(capsys, "info", mat.path)
    assert rc == 0, err
    assert "(detected, score +" in out
    rc, out, err = _run(capsys, "info", mat.path, "--normal-convention", "dx")
    assert rc == 0, err
    row = " ".join(_table(out)["normal"])
    assert "DirectX (green flipped; as asked" in row
    assert "hint: pass --normal-convention" not in out
    # A map that varies along one axis only cannot say: a warning and the hint.
    grooves = np.zeros((24, 32, 3), np.uint8)
    grooves[..., 0] = (128 + 60 * np.sin(np.arange(32) / 3))[None, :]
    grooves[..., 1] = 128
    grooves[..., 2] = 230
    Image.fromarray(grooves).save(mat.path / "normal.png")
    rc, out, err = _run(capsys, "info", mat.path)
    assert rc == 0, err
    assert "normal convention unclear" in out and "hint: pass --normal-convention gl or dx" in out


def test_bad_normal_convention_and_unknown_files_are_one_line(capsys, tmp_path, tmp_material):
    mat = tmp_material("generic")
    rc, _, err = _run(capsys, "info", mat.path, "--normal-convention", "opengl")
    _assert_one_line_error(rc, err, "--normal-convention")
    blend = tmp_path / "wall_1k.blend"
    blend.write_bytes(b"BLENDER-v300")
    rc, _, err = _run(capsys, "info", blend)
    _assert_one_line_error(rc, err, "wall_1k.blend")
    assert "a Blender file, which swatch does not read" in err and ".zip" in err
    rc, _, err = _run(
        capsys, "transfer", tmp_path / "p.jpg", "-e", mat.path, "-o", tmp_path / "o",
        "--normal-convention", "up",
    )  # fmt: skip
    _assert_one_line_error(rc, err, "--normal-convention")
