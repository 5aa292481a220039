"""Engine presets: file layout, channel packing and conventions, and the round trip of the maps."""

from __future__ import annotations

import json

import pytest
import torch

from swatch.color import linear_to_srgb
from swatch.errors import SwatchError
from swatch.export import export_material
from swatch.export.prepare import prepare_maps
from swatch.maps import decode_normal, metal_rough_to_diffuse_specular
from swatch.readers.decode import read_texture
from swatch.readers.export_folder import read_export

pytestmark = pytest.mark.usefixtures("single_thread")

SRGB_TOL = 1.01 / 255
LINEAR_TOL = 0.51 / 255


def _check_round_trip(maps: dict, m, srgb_tol=2 * SRGB_TOL) -> None:
    d, s = metal_rough_to_diffuse_specular(maps["basecolor"], maps["metallic"])
    assert float((linear_to_srgb(d) - linear_to_srgb(m.diffuse)).abs().max()) < srgb_tol
    assert float((s - m.specular).abs().max()) < srgb_tol
    assert float((maps["roughness"] - m.roughness).abs().max()) <= LINEAR_TOL
    assert float((maps["normal"] * m.normal).sum(1).min()) > 0.9998


def test_unreal_packs_orm_and_uses_directx_normals(tmp_path, material):
    out = export_material(material, tmp_path / "ue", "unreal", name="Wall", ao=True)
    names = sorted(p.name for p in out.iterdir())
    assert names == [
        "T_Wall_BaseColor.png",
        "T_Wall_Height.png",
        "T_Wall_Normal.png",
        "T_Wall_ORM.png",
        "UNREAL.md",
        "export.json",
    ]
    orm = read_texture(out / "T_Wall_ORM.png")
    ref = prepare_maps(material, "Wall", ao=True)
    assert float((orm[:, 0:1] - ref.ao).abs().max()) <= LINEAR_TOL
    assert float((orm[:, 1:2] - material.roughness).abs().max()) <= LINEAR_TOL
    assert float((orm[:, 2:3] - ref.metallic).abs().max()) <= LINEAR_TOL
    stored = decode_normal(read_texture(out / "T_Wall_Normal.png"))
    assert float((stored[:, 1] + material.normal[:, 1]).abs().max()) < 0.01  # green points down
    meta = json.loads((out / "export.json").read_text())
    assert meta["normal_convention"] == "directx" and meta["metal_rough_fits"]
    assert meta["height"]["range_px"] > 0
    _check_round_trip(read_export(out), material)
    assert "ORM" in (out / "UNREAL.md").read_text()


def test_unity_puts_smoothness_in_alpha(tmp_path, material):
    out = export_material(material, tmp_path / "unity", "unity", name="Wall", texture_format="jpg")
    ms = read_texture(
        out / "Wall_MetallicSmoothness.png"
    )  # alpha forces PNG even for --texture-format jpg
    assert ms.shape[1] == 4
    assert float((ms[:, 3:4] - (1 - material.roughness)).abs().max()) <= LINEAR_TOL
    assert (out / "Wall_Albedo.jpg").is_file() and (out / "Wall_Normal.jpg").is_file()
    stored = decode_normal(read_texture(out / "Wall_Normal.jpg"))
    assert float((stored * material.normal).sum(1).mean()) > 0.99  # OpenGL, as stored
    _check_round_trip_jpeg = read_export(out)
    assert (
        float((_check_round_trip_jpeg["roughness"] - material.roughness).abs().max()) <= LINEAR_TOL
    )


@pytest.mark.parametrize("bits", [8, 16])
def test_unity_round_trip(tmp_path, material, bits):
    out = export_material(material, tmp_path / "unity", "unity", bits=bits)
    maps = read_export(out)
    _check_round_trip(maps, material)
    if bits == 16:
        assert float((maps["roughness"] - material.roughness).abs().max()) < 1e-4


def test_blender_note_names_every_file_and_colour_space(tmp_path, coloured_specular):
    out = export_material(coloured_specular, tmp_path / "bl", "blender", ao=True)
    note = (out / "BLENDER.md").read_text()
    meta = json.loads((out / "export.json").read_text())
    for entry in meta["textures"].values():
        assert entry["file"] in (p.name for p in out.iterdir())
    for f in (
        "material_BaseColor.png",
        "material_Metallic.png",
        "material_Roughness.png",
        "material_Normal.png",
        "material_Height.png",
        "material_AO.png",
    ):
        assert f"`{f}`" in note
    assert "| sRGB |" in note and "Non-Color" in note
    # Not metal-rough: the exact diffuse/specular maps are shipped too, and said so.
    assert not meta["metal_rough_fits"]
    maps = read_export(out)
    assert (
        float(
            (linear_to_srgb(maps["specular"]) - linear_to_srgb(coloured_specular.specular))
            .abs()
            .max()
        )
        <= SRGB_TOL
    )
    assert "does not fit metal-rough" in note


def test_exr_preset_stores_linear_colour(tmp_path, material):
    pytest.importorskip("OpenEXR")
    out = export_material(material, tmp_path / "bl", "blender", texture_format="exr", bits=32)
    meta = json.loads((out / "export.json").read_text())
    assert meta["textures"]["basecolor"]["colorspace"] == "linear"
    assert meta["textures"]["height"]["file"] == "material_Height.exr"
    maps = read_export(out)
    ref = prepare_maps(material)
    assert float((maps["basecolor"] - ref.basecolor).abs().max()) < 1e-6
    assert float((maps["height"] - ref.height).abs().max()) < 1e-6


def test_options_are_checked_before_anything_is_written(tmp_path, material):
    with pytest.raises(SwatchError, match="normal"):
        export_material(material, tmp_path / "x", "unreal", normal="up")
    with pytest.raises(SwatchError, match="16-bit"):
        export_material(material, tmp_path / "x", "unity", texture_format="jpg", bits=16)
    with pytest.raises(SwatchError, match="unknown export format"):
        export_material(material, tmp_path / "x", "maya")
    assert not (tmp_path / "x").exists()
    with pytest.raises(SwatchError, match="batch"):
        export_material(material.map(lambda t: t.expand(2, -1, -1, -1)), tmp_path / "x", "unreal")
    assert list(tmp_path.iterdir()) == []


def test_tileable_export_wraps_and_is_marked(tmp_path, make_material):
    m = make_material(h=40, w=56, fits=False)  # smooth maps: no hard metal edge mid-way
    m.diffuse = m.diffuse * torch.linspace(0.3, 1, 56).view(1, 1, 1, 56)  # a ramp: not tileable
    plain = json.loads((export_material(m, tmp_path / "a", "unreal") / "export.json").read_text())
    tiled = export_material(m, tmp_path / "b", "unreal", tileable=True)
    assert not plain["tileable"]
    assert json.loads((tiled / "export.json").read_text())["tileable"]
    from swatch.export.height import seam_ratio

    base = read_texture(next(tiled.glob("*_BaseColor.png")), "srgb")
    assert seam_ratio(base) < 1.5 < seam_ratio(m.diffuse)


def test_hdrp_mask_map_channels(tmp_path, material):
    out = export_material(material, tmp_path / "hdrp", "hdrp", name="Wall")
    assert sorted(p.name for p in out.iterdir()) == [
        "HDRP.md",
        "Wall_BaseColor.png",
        "Wall_Height.png",
        "Wall_MaskMap.png",
        "Wall_Normal.png",
        "export.json",
    ]
    mask = read_texture(out / "Wall_MaskMap.png")
    ref = prepare_maps(material, "Wall")
    assert mask.shape[1] == 4
    assert float((mask[:, 0:1] - ref.metallic).abs().max()) <= LINEAR_TOL  # R metallic
    assert float(mask[:, 1].min()) == 1.0  # G: no AO asked for or shipped → unoccluded
    assert float(mask[:, 2].min()) == 1.0  # B: detail mask, white as Unity's default
    # A: smoothness = 1 − perceptual roughness (HDRP squares 1 − smoothness to GGX α).
    assert float((mask[:, 3:4] - (1 - material.roughness)).abs().max()) <= LINEAR_TOL
    stored = decode_normal(read_texture(out / "Wall_Normal.png"))
    assert float((stored * material.normal).sum(1).min()) > 0.9998  # OpenGL, as stored
    meta = json.loads((out / "export.json").read_text())
    assert meta["format"] == "hdrp" and meta["normal_convention"] == "opengl"
    assert meta["textures"]["mask"]["channels"] == {
        "R": "metallic",
        "G": "ao",
        "B": "detail_mask",
        "A": "smoothness",
    }
    note = (out / "HDRP.md").read_text()
    assert "Wall_MaskMap.png" in note and "1 (no ambient occlusion)" in note
    _check_round_trip(read_export(out), material)


def test_hdrp_mask_map_carries_ao(tmp_path, material):
    out = export_material(material, tmp_path / "hdrp", "hdrp", name="Wall", ao=True)
    mask = read_texture(out / "Wall_MaskMap.png")
    ref = prepare_maps(material, "Wall", ao=True)
    assert float(ref.ao.min()) < 0.9  # the relief occludes: G must follow it
    assert float((mask[:, 1:2] - ref.ao).abs().max()) <= LINEAR_TOL
    assert float((read_export(out)["ao"] - ref.ao).abs().max()) <= LINEAR_TOL
    assert "G ambient occlusion" in (out / "HDRP.md").read_text()


def test_hdrp_folder_reads_back_without_its_manifest(tmp_path, material):
    from swatch.readers import load_material_with_report

    out = export_material(material, tmp_path / "hdrp", "hdrp", name="Wall")
    (out / "export.json").unlink()
    read, report = load_material_with_report(out)
    assert report.map("roughness").channels == "1 − A"
    assert report.map("metallic").file.name == "Wall_MaskMap.png"
    assert float((read.roughness - material.roughness).abs().max()) <= 1.01 / 255


_NOTE = {"unreal": "UNREAL.md", "unity": "UNITY.md", "hdrp": "HDRP.md", "blender": "BLENDER.md"}


@pytest.mark.parametrize("texture_format", ["png", "jpg", "exr"])
@pytest.mark.parametrize("fmt", ["unreal", "unity", "hdrp", "blender"])
def test_notes_give_the_colour_space_of_the_texture_format(tmp_path, material, fmt, texture_format):
    if texture_format == "exr":
        pytest.importorskip("OpenEXR")
    out = export_material(material, tmp_path / fmt, fmt, texture_format=texture_format)
    note = (out / _NOTE[fmt]).read_text()
    base = json.loads((out / "export.json").read_text())["textures"]["basecolor"]["file"]
    row = next(line for line in note.splitlines() if f"`{base}`" in line)
    linear = texture_format == "exr"
    if fmt == "blender":
        assert ("| Linear Rec.709 (Blender 3.x: Linear) |" in row) == linear, row
        assert ("| sRGB |" in row) == (not linear), row
    else:
        assert ("| off (linear EXR) |" in row) == linear, row
        assert ("| on |" in row) == (not linear), row
