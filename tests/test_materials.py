"""Tests for swatch.materials: vendor layouts, strips, ambiguity rules, save/load round trips."""

from __future__ import annotations

import errno
import json
import logging
import shutil
from pathlib import Path

import numpy as np
import pytest
import tifffile
import torch
from PIL import Image

import swatch.materials as materials
from swatch.color import linear_to_srgb, quantize, srgb_to_linear
from swatch.errors import SwatchError
from swatch.images import encode_png16, read_image
from swatch.maps import (
    DIELECTRIC_F0,
    Svbrdf,
    decode_normal,
    diffuse_specular_to_metal_rough,
    encode_normal,
    metal_rough_to_diffuse_specular,
)
from swatch.materials import (
    classify,
    load_exemplars,
    load_material,
    load_material_with_report,
    load_strip,
    load_strip_with_report,
    save_material,
    strip_layout,
)

pytestmark = pytest.mark.usefixtures("single_thread")


def _u8(path: Path) -> torch.Tensor:
    """An 8-bit image as a ``[1, C, H, W]`` float tensor of value/255, read with Pillow."""
    with Image.open(path) as im:
        a = np.asarray(im).astype(np.float32) / 255
    if a.ndim == 2:
        a = a[..., None]
    return torch.from_numpy(a).permute(2, 0, 1).unsqueeze(0)


def _check_material(m: Svbrdf) -> None:
    assert m.batch == 1 and m.dtype == torch.float32
    length = (m.normal * m.normal).sum(1).sqrt()  # Tensor.norm(dim=1) is very slow on CPU
    assert float((length - 1).abs().max()) < 1e-4
    assert float(m.normal[:, 2].min()) >= 0
    for name in ("diffuse", "roughness", "specular"):
        t = getattr(m, name)
        assert float(t.min()) >= 0 and float(t.max()) <= 1, name


def _random_material(h: int = 24, w: int = 20, seed: int = 0) -> Svbrdf:
    g = torch.Generator().manual_seed(seed)
    n = torch.randn(1, 3, h, w, generator=g) * 0.4
    n[:, 2] = n[:, 2].abs() + 0.5
    n = n / n.norm(dim=1, keepdim=True)
    base = torch.rand(1, 3, h, w, generator=g)
    metal = (torch.rand(1, 1, h, w, generator=g) > 0.5).float()
    d, s = metal_rough_to_diffuse_specular(base, metal)
    return Svbrdf(n, d, torch.rand(1, 1, h, w, generator=g), s)


# ---------------------------------------------------------------------- file-name rules
@pytest.mark.parametrize(
    ("name", "role"),
    [
        ("Bricks102_1K-JPG_Color.jpg", "basecolor"),
        ("Bricks102_1K-JPG_NormalGL.jpg", "normal_gl"),
        ("Bricks102_1K-JPG_NormalDX.jpg", "normal_dx"),
        ("Metal049A_1K-JPG_Metalness.jpg", "metallic"),
        ("Bricks102_1K-JPG_AmbientOcclusion.jpg", None),
        ("Bricks102_1K-JPG_Displacement.jpg", None),
        ("Bricks102.png", None),
        ("rusty_metal_05_diff_1k.jpg", "diffuse"),
        ("rusty_metal_05_nor_gl_1k.jpg", "normal_gl"),
        ("metal_plate_02_rough_1k.jpg", "roughness"),
        ("fabric_pattern_07_col_1_1k.jpg", "basecolor"),
        ("cliff_side_arm_2k.jpg", "arm"),
        ("wood_metal_1k.png", "metallic"),
        ("wood_nor_dx_1k.png", "normal_dx"),
        ("wood_disp_1k.png", None),
        ("albedo.jpg", "basecolor"),
        ("Base_Color.png", "basecolor"),
        ("diffuse.png", "diffuse"),
        ("metalness.png", "metallic"),
        ("specular.png", "specular"),
        ("Helmet_metallicRoughness.png", "metal_rough"),
        ("crate_ORM.png", "arm"),
        ("ao.jpg", None),
        ("preview.png", None),
        ("Wall_MaskMap.png", "hdrp_mask"),
        ("Wall_BaseColor.png", "basecolor"),
        ("metal_plate_Roughness.png", "roughness"),
    ],
)
def test_classify(name, role):
    assert classify(name)[0] == role


@pytest.mark.parametrize(
    ("name", "role"),
    [
        ("Bricks102_1K-JPG_AmbientOcclusion.jpg", "ao"),
        ("Wall_Ambient_Occlusion.png", "ao"),
        ("ao.jpg", "ao"),
        ("Bricks102_1K-JPG_Displacement.jpg", "height"),
        ("wood_disp_1k.png", "height"),
        ("Wall_Height.png", "height"),
        ("leaf_Opacity.png", "opacity"),
        ("Bricks102_1K-JPG_Color.jpg", None),
        ("Bricks102.png", None),
        ("ao_preview.png", None),  # the last token wins: a preview render
    ],
)
def test_classify_extra(name, role):
    assert materials.classify_extra(name) == role


def test_hdrp_mask_map_is_read_as_packed(tmp_path):
    h, w = 8, 12
    rng = np.random.default_rng(0)
    rough = rng.integers(0, 256, (h, w), dtype=np.uint8)
    metal = (rng.random((h, w)) > 0.5).astype(np.uint8) * 255
    mask = np.stack([metal, np.full_like(metal, 200), np.full_like(metal, 255), 255 - rough], -1)
    Image.fromarray(mask, "RGBA").save(tmp_path / "Wall_MaskMap.png")
    Image.fromarray(np.full((h, w, 3), 128, np.uint8)).save(tmp_path / "Wall_BaseColor.png")
    m, report = materials.load_material_with_report(tmp_path)
    assert report.layout == "Unity HDRP"
    assert report.map("roughness").channels == "1 − A"
    assert torch.allclose(m.roughness[0, 0], torch.from_numpy(rough / 255).float(), atol=1e-6)
    Image.fromarray(mask[..., :3]).save(tmp_path / "Wall_MaskMap.png")
    with pytest.raises(SwatchError, match="HDRP mask map holds smoothness in its alpha"):
        materials.load_material_with_report(tmp_path)


def test_strip_layout():
    assert strip_layout(1024, 512) == ("Deschaintre strip", 256, 2, 0)
    assert strip_layout(1024, 256) == ("Deschaintre strip", 256, 1, 0)
    assert strip_layout(3584, 256) == ("Deschaintre 2019", 256, 1, 10)
    assert strip_layout(1000, 300) is None


# ---------------------------------------------------------------------- real shared materials
def test_expected_table_covers_every_shared_folder(shared_material_folders, expected_maps):
    assert set(shared_material_folders) == set(expected_maps)


def test_shared_material_loads_with_the_right_files(shared_data, expected_folder, expected_maps):
    folder = expected_folder
    path = shared_data / folder
    if not path.is_dir():
        pytest.skip(
            f"{folder} not in shared data — put the sample materials at ../shared/data beside the repository (or set SWATCH_TEST_DATA)"
        )
    m, report = load_material_with_report(path, size=256)
    _check_material(m)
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


def test_rosewood_quirks(shared_data):
    folder = shared_data / "polyhaven_via_robotlocomotion_models/rosewood_veneer1"
    if not folder.is_dir():
        pytest.skip(
            "rosewood not in shared data — put the sample materials at ../shared/data beside the repository (or set SWATCH_TEST_DATA)"
        )
    m, report = load_material_with_report(folder)  # full size: check exact values
    rough_file = folder / "rosewood_veneer1_rough_1k.png"
    expected = _u8(rough_file)[:, 1:2]  # the G channel
    torch.testing.assert_close(m.roughness, expected, rtol=0, atol=1e-6)
    assert any("rosewood_veneer1_rough_1k.png" in w and "G" in w for w in report.warnings)
    assert report.map("normal").bits == 16
    # 16-bit precision survives into the loaded normals: compare with an 8-bit decoding.
    normal16 = read_image(folder / "rosewood_veneer1_nor_gl_1k.png")
    levels = normal16 * 255
    assert not np.allclose(levels, np.round(levels), atol=1e-3)
    crop = (..., slice(0, 256), slice(0, 256))  # a corner is enough, and decode_normal is slow
    from_8bit = decode_normal(_u8(folder / "rosewood_veneer1_nor_gl_1k.png")[crop])
    from_16bit = decode_normal(torch.from_numpy(normal16).permute(2, 0, 1).unsqueeze(0)[crop])
    torch.testing.assert_close(m.normal[crop], from_16bit, rtol=0, atol=1e-5)
    assert float((m.normal[crop] - from_8bit).abs().max()) > 1e-3


def test_shared_diffuse_is_srgb_decoded(shared_data):
    folder = shared_data / "ambientcg_via_simonwadsack/bark"
    if not folder.is_dir():
        pytest.skip(
            "bark not in shared data — put the sample materials at ../shared/data beside the repository (or set SWATCH_TEST_DATA)"
        )
    m = load_material(folder)
    expected = srgb_to_linear(_u8(folder / "albedo.jpg"))  # no metal map: diffuse = base
    torch.testing.assert_close(m.diffuse, expected, rtol=0, atol=1e-6)
    torch.testing.assert_close(m.specular, torch.full_like(m.specular, DIELECTRIC_F0))
    torch.testing.assert_close(m.roughness, _u8(folder / "roughness.jpg"), rtol=0, atol=1e-6)


def test_crane_strip(crane_strip):
    path = crane_strip
    strips, report = load_strip_with_report(path)
    assert len(strips) == 2 and report.count == 2
    raw = _u8(path)
    for k, m in enumerate(strips):
        _check_material(m)
        assert (m.height, m.width) == (256, 256)
        rows = slice(k * 256, (k + 1) * 256)
        # Linear: the tiles' value/255, no sRGB decoding.
        torch.testing.assert_close(m.diffuse, raw[:, :, rows, 256:512], rtol=0, atol=1e-6)
        torch.testing.assert_close(m.specular, raw[:, :, rows, 768:1024], rtol=0, atol=1e-6)
        torch.testing.assert_close(
            m.roughness, raw[:, :, rows, 512:768].mean(1, keepdim=True), rtol=0, atol=1e-6
        )
    assert len(load_exemplars(path, size=64)) == 2
    assert load_exemplars(path, size=64)[0].width == 64


def test_deschaintre2019_layout(shared_data):
    files = sorted((shared_data / "deschaintre2019_multi_image").glob("*/*.png"))
    if not files:
        pytest.skip(
            "no Deschaintre 2019 files in shared data — put the sample materials at ../shared/data beside the repository (or set SWATCH_TEST_DATA)"
        )
    (m,) = load_strip(files[0])
    _check_material(m)
    raw = _u8(files[0])
    torch.testing.assert_close(m.diffuse, raw[..., 11 * 256 : 12 * 256], rtol=0, atol=1e-6)


def test_load_exemplars_folder(shared_data):
    folder = shared_data / "ambientcg_via_simonwadsack/onyx"
    if not folder.is_dir():
        pytest.skip(
            "onyx not in shared data — put the sample materials at ../shared/data beside the repository (or set SWATCH_TEST_DATA)"
        )
    (m,) = load_exemplars(folder, size=64)
    _check_material(m)


# ---------------------------------------------------------------------- synthetic layouts
@pytest.mark.parametrize("layout", ["ambientcg", "polyhaven", "generic", "gltf"])
def test_metal_rough_layouts_values(tmp_material, layout):
    mat = tmp_material(layout)
    m, report = load_material_with_report(mat.path)
    _check_material(m)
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


def _relief_normal(h: int = 48, w: int = 64, directx: bool = False) -> np.ndarray:
    """8-bit stored normals of a relief that varies along both axes (measurable convention)."""
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    height = 3 * np.sin(x / 4) * np.sin(y / 6)
    d_row, d_col = np.gradient(height)
    n = np.stack([-d_col, -d_row if directx else d_row, np.ones_like(d_col)], -1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    return np.round((n + 1) / 2 * 255).astype(np.uint8)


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


def test_size_resamples_long_side(tmp_material):
    mat = tmp_material("generic", size=(40, 20))
    m = load_material(mat.path, size=16)
    assert (m.width, m.height) == (16, 8)
    _check_material(m)
    m = load_material(mat.path, size=80)
    assert (m.width, m.height) == (80, 40)
    _check_material(m)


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


def test_missing_path_and_file_instead_of_folder(tmp_path, tmp_material):
    with pytest.raises(SwatchError, match="no such material folder"):
        load_material(tmp_path / "nope")
    mat = tmp_material("generic")
    with pytest.raises(SwatchError, match="not a material folder"):
        load_material(mat.path / "albedo.png")
    with pytest.raises(SwatchError, match="no such exemplar"):
        load_exemplars(tmp_path / "nope")
    odd = tmp_path / "odd.png"
    Image.fromarray(np.zeros((24, 30, 3), np.uint8)).save(odd)
    with pytest.raises(SwatchError, match="not a Deschaintre strip"):
        load_exemplars(odd)  # 30 px wide: not four square tiles
    # 32x24 fits 3 rows of 8 px tiles, but its "normal" tiles are a colour map: refused.
    with pytest.raises(SwatchError, match="does not look like a normal map") as e:
        load_exemplars(mat.path / "albedo.png")
    assert "albedo.png" in str(e.value)


# ---------------------------------------------------------------------- saving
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
