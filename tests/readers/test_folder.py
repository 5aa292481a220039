"""The plain-folder reader: vendor layouts, ambiguity rules, defaults, bad files."""

from __future__ import annotations

import logging
import shutil

import numpy as np
import pytest
import tifffile
import torch
from PIL import Image

from swatch.color import srgb_to_linear
from swatch.errors import SwatchError
from swatch.images.decode import read_image
from swatch.images.png import encode_png16
from swatch.maps import (
    DIELECTRIC_F0,
    decode_normal,
    metal_rough_to_diffuse_specular,
)
from swatch.readers import load_material, load_material_with_report
from swatch.readers.names import classify

pytestmark = pytest.mark.usefixtures("single_thread")


def _relief_normal(h: int = 48, w: int = 64, directx: bool = False) -> np.ndarray:
    """8-bit stored normals of a relief that varies along both axes (measurable convention)."""
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    height = 3 * np.sin(x / 4) * np.sin(y / 6)
    d_row, d_col = np.gradient(height)
    n = np.stack([-d_col, -d_row if directx else d_row, np.ones_like(d_col)], -1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    return np.round((n + 1) / 2 * 255).astype(np.uint8)


def test_hdrp_mask_map_is_read_as_packed(tmp_path):
    h, w = 8, 12
    rng = np.random.default_rng(0)
    rough = rng.integers(0, 256, (h, w), dtype=np.uint8)
    metal = (rng.random((h, w)) > 0.5).astype(np.uint8) * 255
    mask = np.stack([metal, np.full_like(metal, 200), np.full_like(metal, 255), 255 - rough], -1)
    Image.fromarray(mask, "RGBA").save(tmp_path / "Wall_MaskMap.png")
    Image.fromarray(np.full((h, w, 3), 128, np.uint8)).save(tmp_path / "Wall_BaseColor.png")
    m, report = load_material_with_report(tmp_path)
    assert report.layout == "Unity HDRP"
    assert report.map("roughness").channels == "1 − A"
    assert torch.allclose(m.roughness[0, 0], torch.from_numpy(rough / 255).float(), atol=1e-6)
    Image.fromarray(mask[..., :3]).save(tmp_path / "Wall_MaskMap.png")
    with pytest.raises(SwatchError, match="HDRP mask map holds smoothness in its alpha"):
        load_material_with_report(tmp_path)


def test_expected_table_covers_every_shared_folder(shared_material_folders, expected_maps):
    assert set(shared_material_folders) == set(expected_maps)


def test_shared_material_loads_with_the_right_files(
    shared_data, expected_folder, expected_maps, check_material
):
    folder = expected_folder
    path = shared_data / folder
    if not path.is_dir():
        pytest.skip(
            f"{folder} not in shared data — put the sample materials at ../shared/data beside the repository (or set SWATCH_TEST_DATA)"
        )
    m, report = load_material_with_report(path, size=256)
    check_material(m)
    assert max(m.height, m.width) == 256
    for name, (fname, channels) in expected_maps[folder].items():
        src = report.map(name)
        assert src is not None, name
        assert (src.file.name if src.file else None) == fname, (folder, name)
        if channels is not None:
            assert src.channels == channels, (folder, name)
    assert report.map("basecolor").colorspace == "sRGB"
    assert report.map("normal").colorspace == "linear"
    assert report.map("roughness").colorspace == "linear"
    assert report.model == "metal-rough"


def test_bricks102_prefers_gl_and_ignores_preview(shared_data):
    path = shared_data / "ambientcg_via_renderer_rs/Bricks102_1K-JPG"
    if not path.is_dir():
        pytest.skip(
            "Bricks102 not in shared data — put the sample materials at ../shared/data beside the repository (or set SWATCH_TEST_DATA)"
        )
    m, report = load_material_with_report(path, size=128)
    assert (m.width, m.height) == (128, 64)  # the 2:1 aspect is kept
    ignored = dict(report.ignored)
    assert "Bricks102.png" in ignored
    assert "OpenGL" in ignored["Bricks102_1K-JPG_NormalDX.jpg"]
    assert any("NormalGL" in c for c in report.choices)


def test_rosewood_quirks(shared_data, u8):
    folder = shared_data / "polyhaven_via_robotlocomotion_models/rosewood_veneer1"
    if not folder.is_dir():
        pytest.skip(
            "rosewood not in shared data — put the sample materials at ../shared/data beside the repository (or set SWATCH_TEST_DATA)"
        )
    m, report = load_material_with_report(folder)  # full size: check exact values
    rough_file = folder / "rosewood_veneer1_rough_1k.png"
    expected = u8(rough_file)[:, 1:2]  # the G channel
    torch.testing.assert_close(m.roughness, expected, rtol=0, atol=1e-6)
    assert any("rosewood_veneer1_rough_1k.png" in w and "G" in w for w in report.warnings)
    assert report.map("normal").bits == 16
    # 16-bit precision survives into the loaded normals: compare with an 8-bit decoding.
    normal16 = read_image(folder / "rosewood_veneer1_nor_gl_1k.png")
    levels = normal16 * 255
    assert not np.allclose(levels, np.round(levels), atol=1e-3)
    crop = (..., slice(0, 256), slice(0, 256))  # a corner is enough, and decode_normal is slow
    from_8bit = decode_normal(u8(folder / "rosewood_veneer1_nor_gl_1k.png")[crop])
    from_16bit = decode_normal(torch.from_numpy(normal16).permute(2, 0, 1).unsqueeze(0)[crop])
    torch.testing.assert_close(m.normal[crop], from_16bit, rtol=0, atol=1e-5)
    assert float((m.normal[crop] - from_8bit).abs().max()) > 1e-3


def test_shared_diffuse_is_srgb_decoded(shared_data, u8):
    folder = shared_data / "ambientcg_via_simonwadsack/bark"
    if not folder.is_dir():
        pytest.skip(
            "bark not in shared data — put the sample materials at ../shared/data beside the repository (or set SWATCH_TEST_DATA)"
        )
    m = load_material(folder)
    expected = srgb_to_linear(u8(folder / "albedo.jpg"))  # no metal map: diffuse = base
    torch.testing.assert_close(m.diffuse, expected, rtol=0, atol=1e-6)
    torch.testing.assert_close(m.specular, torch.full_like(m.specular, DIELECTRIC_F0))
    torch.testing.assert_close(m.roughness, u8(folder / "roughness.jpg"), rtol=0, atol=1e-6)


@pytest.mark.parametrize("layout", ["ambientcg", "polyhaven", "generic", "gltf"])
def test_metal_rough_layouts_values(tmp_material, layout, check_material):
    mat = tmp_material(layout)
    m, report = load_material_with_report(mat.path)
    check_material(m)
    a = mat.arrays
    base = srgb_to_linear(
        torch.from_numpy(a["color"].astype(np.float32) / 255).permute(2, 0, 1)[None]
    )
    packed = a.get("arm", a.get("metal_rough"))
    rough = (packed[..., 1:2] if "roughness" not in a else a["roughness"]).astype(np.float32) / 255
    metal = (packed[..., 2:3] if "metallic" not in a else a["metallic"]).astype(np.float32) / 255
    metal_t = torch.from_numpy(metal).permute(2, 0, 1)[None]
    d, s = metal_rough_to_diffuse_specular(base, metal_t)
    torch.testing.assert_close(m.diffuse, d, rtol=0, atol=1e-6)
    torch.testing.assert_close(m.specular, s, rtol=0, atol=1e-6)
    torch.testing.assert_close(
        m.roughness, torch.from_numpy(rough).permute(2, 0, 1)[None], rtol=0, atol=1e-6
    )
    normal = decode_normal(
        torch.from_numpy(a["normal"].astype(np.float32) / 255).permute(2, 0, 1)[None]
    )
    torch.testing.assert_close(m.normal, normal, rtol=0, atol=1e-5)
    assert report.map("basecolor").file.name == mat.files["color"]
    expected_layout = {
        "ambientcg": "ambientCG",
        "polyhaven": "Poly Haven",
        "generic": "generic",
        "gltf": "glTF",
    }
    assert report.layout == expected_layout[layout]
    ignored = dict(report.ignored)
    assert ignored["README.txt"] == "not an image"
    for role in ("ao", "preview", "disp"):
        if role in mat.files:
            assert mat.files[role] in ignored


def test_swatch_layout_uses_diffuse_specular(tmp_material):
    mat = tmp_material("swatch")
    m, report = load_material_with_report(mat.path)
    assert report.model == "diffuse-specular" and report.layout == "swatch"
    d = srgb_to_linear(
        torch.from_numpy(mat.arrays["diffuse"].astype(np.float32) / 255).permute(2, 0, 1)[None]
    )
    s = srgb_to_linear(
        torch.from_numpy(mat.arrays["specular"].astype(np.float32) / 255).permute(2, 0, 1)[None]
    )
    torch.testing.assert_close(m.diffuse, d, rtol=0, atol=1e-6)
    torch.testing.assert_close(m.specular, s, rtol=0, atol=1e-6)


def test_directx_normal_is_flipped(tmp_material):
    gl = tmp_material("polyhaven")
    dx = tmp_material("polyhaven")
    a = gl.arrays["normal"].copy()
    a[..., 1] = 255 - a[..., 1]
    (dx.path / dx.files["normal"]).unlink()
    Image.fromarray(a).save(dx.path / "Test_nor_dx_1k.png")
    m_gl = load_material(gl.path)
    m_dx, report = load_material_with_report(dx.path)
    assert report.map("normal").convention.startswith("DirectX")
    torch.testing.assert_close(m_dx.normal, m_gl.normal, rtol=0, atol=2 / 255)
    # Both present: OpenGL wins, by the stated rule.
    Image.fromarray(gl.arrays["normal"]).save(dx.path / "Test_nor_gl_1k.png")
    m_both, report = load_material_with_report(dx.path)
    assert report.map("normal").file.name == "Test_nor_gl_1k.png"
    torch.testing.assert_close(m_both.normal, m_gl.normal)


@pytest.mark.parametrize(
    "names",
    [
        ("Wall_BaseColor.jpg", "Wall_Normal.jpg"),  # Substance texture-set style
        ("tjmobdkf_2K_Albedo.jpg", "tjmobdkf_2K_Normal.jpg"),  # Megascans style
    ],
)
def test_unnamed_normal_convention_is_measured(tmp_path, names):
    """No GL/DX token in the name: the map decides, and the report shows the score."""
    colour, normal = names
    folders = {}
    for conv in ("gl", "dx"):
        folder = tmp_path / conv
        folder.mkdir()
        Image.fromarray(np.full((48, 64, 3), 128, np.uint8)).save(folder / colour, quality=95)
        Image.fromarray(_relief_normal(directx=conv == "dx")).save(
            folder / normal, quality=100, subsampling=0
        )
        folders[conv] = folder
    m_gl, r_gl = load_material_with_report(folders["gl"])
    m_dx, r_dx = load_material_with_report(folders["dx"])
    assert r_gl.map("normal").convention.startswith("OpenGL (detected, score +")
    assert r_dx.map("normal").convention.startswith("DirectX (green flipped; detected, score -")
    assert r_dx.map("normal").convention_score < -0.5 < 0.5 < r_gl.map("normal").convention_score
    assert not any("normal" in w for w in r_gl.warnings + r_dx.warnings)
    # JPEG noise differs between the two files (up to ~0.03); a wrong green sign would be ~0.9.
    torch.testing.assert_close(m_dx.normal, m_gl.normal, atol=0.05, rtol=0)
    assert float((m_gl.normal[:, 1]).abs().max()) > 0.4
    # The override reads the file the other way, and says so.
    m_forced, r_forced = load_material_with_report(folders["dx"], normal_convention="gl")
    assert r_forced.map("normal").convention.startswith("OpenGL (as asked")
    assert any("as asked, but the map measures DirectX" in w for w in r_forced.warnings)
    torch.testing.assert_close(m_forced.normal[:, 1], -m_dx.normal[:, 1])
    with pytest.raises(SwatchError, match="normal_convention must be"):
        load_material_with_report(folders["dx"], normal_convention="directx")


def test_name_contradicted_by_the_map_is_warned(tmp_path, tmp_material):
    mat = tmp_material("polyhaven")
    Image.fromarray(_relief_normal(32, 24, directx=True)[:24, :32]).save(
        mat.path / mat.files["normal"]
    )
    _, report = load_material_with_report(mat.path)
    assert report.map("normal").convention.startswith("OpenGL (file name")
    assert any("file name says OpenGL but the map measures DirectX" in w for w in report.warnings)


def test_unity_metallic_smoothness_folder(tmp_path):
    rng = np.random.default_rng(3)
    metal = (rng.random((24, 32)) > 0.5).astype(np.uint8) * 255
    smooth = rng.integers(0, 256, (24, 32), dtype=np.uint8)
    ms = np.stack([metal, metal, metal, smooth], -1)
    Image.fromarray(np.full((24, 32, 3), 180, np.uint8)).save(tmp_path / "Wall_Albedo.png")
    Image.fromarray(ms).save(tmp_path / "Wall_MetallicSmoothness.png")
    m, report = load_material_with_report(tmp_path)
    assert report.layout == "Unity"
    assert report.map("roughness").channels == "1 − A" and report.map("metallic").channels == "R"
    torch.testing.assert_close(m.roughness[0, 0], torch.from_numpy(1 - smooth / 255).float())
    assert classify("Wall_MetallicSmoothness.png")[0] == "metal_smooth"
    assert classify("Wall_Smoothness.png")[0] == "gloss"
    Image.fromarray(ms[..., :3]).save(tmp_path / "Wall_MetallicSmoothness.png")
    with pytest.raises(SwatchError, match="smoothness in its alpha channel.*export it as RGBA"):
        load_material_with_report(tmp_path)


def test_defaults_and_warnings(tmp_material, caplog):
    mat = tmp_material("generic", omit=("roughness", "metallic", "normal"))
    with caplog.at_level(logging.WARNING, logger="swatch"):
        m, report = load_material_with_report(mat.path)
    assert torch.all(m.roughness == 0.5)
    torch.testing.assert_close(m.specular, torch.full_like(m.specular, DIELECTRIC_F0))
    assert torch.all(m.normal[:, 2] == 1)
    assert report.map("roughness").file is None and report.map("normal").file is None
    assert any("roughness" in w for w in report.warnings)
    assert any("normal" in w for w in report.warnings)
    assert "no roughness map" in caplog.text


def test_no_colour_map_names_folder_and_expected_files(tmp_material):
    mat = tmp_material("generic", omit=("color",))
    with pytest.raises(SwatchError, match="no colour map") as e:
        load_material(mat.path)
    text = str(e.value)
    assert "\n" not in text and mat.path.name in text
    assert "albedo" in text and "basecolor" in text and "_Color" in text


def test_two_candidates_is_an_error(tmp_material):
    mat = tmp_material("generic")
    Image.fromarray(mat.arrays["color"]).save(mat.path / "albedo.jpg")
    with pytest.raises(SwatchError, match="two candidate files") as e:
        load_material(mat.path)
    text = str(e.value)
    assert "albedo.jpg" in text and "albedo.png" in text and "remove" in text and "\n" not in text

    ph = tmp_material("polyhaven")
    shutil.copy(ph.path / ph.files["color"], ph.path / "Test_diff_2k.png")
    with pytest.raises(SwatchError, match="Test_diff_1k.png and Test_diff_2k.png"):
        load_material(ph.path)


def test_unequal_sizes_are_resampled(tmp_material):
    mat = tmp_material("generic", size=(32, 24))
    big = np.asarray(
        Image.fromarray(mat.arrays["roughness"][..., 0]).resize((64, 48), Image.Resampling.NEAREST)
    )
    Image.fromarray(big).save(mat.path / "roughness.png")
    m, report = load_material_with_report(mat.path)
    assert (m.width, m.height) == (32, 24)
    assert any("resampled" in w and "roughness.png" in w for w in report.warnings)
    torch.testing.assert_close(
        m.roughness,
        torch.from_numpy(mat.arrays["roughness"].astype(np.float32) / 255).permute(2, 0, 1)[None],
    )


def test_size_resamples_long_side(tmp_material, check_material):
    mat = tmp_material("generic", size=(40, 20))
    m = load_material(mat.path, size=16)
    assert (m.width, m.height) == (16, 8)
    check_material(m)
    m = load_material(mat.path, size=80)
    assert (m.width, m.height) == (80, 40)
    check_material(m)


def test_rgb_roughness_mean_and_repacked_green(tmp_material):
    mat = tmp_material("generic")
    h, w = mat.arrays["roughness"].shape[:2]
    g = mat.arrays["roughness"][..., 0]
    repacked = np.stack([np.full_like(g, 255), g, np.full_like(g, 255)], -1)
    Image.fromarray(repacked).save(mat.path / "roughness.png")
    m, report = load_material_with_report(mat.path)
    assert report.map("roughness").channels == "G"
    torch.testing.assert_close(
        m.roughness, torch.from_numpy(g.astype(np.float32) / 255)[None, None]
    )
    colourful = np.random.default_rng(0).integers(0, 256, (h, w, 3), dtype=np.uint8)
    Image.fromarray(colourful).save(mat.path / "roughness.png")
    m, report = load_material_with_report(mat.path)
    assert report.map("roughness").channels == "mean of RGB"
    assert any("mean of RGB" in x for x in report.warnings)
    expected = torch.from_numpy(colourful.astype(np.float32).mean(2) / 255)[None, None]
    torch.testing.assert_close(m.roughness, expected)


def test_rgba_and_16bit_maps(tmp_material):
    mat = tmp_material("generic")
    h, w = mat.arrays["color"].shape[:2]
    rgba = np.concatenate([mat.arrays["color"], np.full((h, w, 1), 255, np.uint8)], -1)
    Image.fromarray(rgba).save(mat.path / "albedo.png")
    r16 = np.random.default_rng(1).integers(0, 65536, (h, w, 1), dtype=np.uint16)
    (mat.path / "roughness.png").write_bytes(encode_png16(r16))
    m, report = load_material_with_report(mat.path)
    assert any("alpha" in x and "albedo.png" in x for x in report.warnings)
    assert report.map("roughness").bits == 16
    torch.testing.assert_close(
        m.roughness,
        torch.from_numpy(r16.astype(np.float32) / 65535).permute(2, 0, 1)[None],
        rtol=0,
        atol=1e-7,
    )


@pytest.mark.parametrize(
    "damage",
    [
        "zero-byte",
        "text",
        "truncated-png",
        "truncated-jpg",
        "five-channels",
        "nan-tiff",
        "gray-normal",
    ],
)
def test_bad_map_files_name_the_file(tmp_material, damage):
    mat = tmp_material("generic")
    folder = mat.path
    if damage == "zero-byte":
        bad = folder / "albedo.png"
        bad.write_bytes(b"")
    elif damage == "text":
        bad = folder / "normal.png"
        bad.write_text("not a normal map")
    elif damage == "truncated-png":
        bad = folder / "roughness.png"
        data = bad.read_bytes()
        bad.write_bytes(data[: len(data) // 2])
    elif damage == "truncated-jpg":
        (folder / "albedo.png").unlink()
        bad = folder / "albedo.jpg"
        Image.fromarray(mat.arrays["color"]).save(bad, quality=90)
        data = bad.read_bytes()
        bad.write_bytes(data[: len(data) // 2])
    elif damage == "five-channels":
        (folder / "roughness.png").unlink()
        bad = folder / "roughness.tif"
        tifffile.imwrite(
            bad, np.zeros((24, 32, 5), np.uint8), photometric="minisblack", planarconfig="contig"
        )
    elif damage == "nan-tiff":
        (folder / "roughness.png").unlink()
        bad = folder / "roughness.tif"
        f = np.full((24, 32), 0.5, np.float32)
        f[3, 4] = np.nan
        tifffile.imwrite(bad, f)
    else:
        bad = folder / "normal.png"
        Image.fromarray(mat.arrays["roughness"][..., 0]).save(bad)
    with pytest.raises(SwatchError) as e:
        load_material(folder)
    text = str(e.value)
    assert "\n" not in text and bad.name in text
