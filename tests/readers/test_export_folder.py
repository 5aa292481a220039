"""``swatch export`` folders read back to the maps they were written from (via export.json)."""

from __future__ import annotations

import json

import pytest

from swatch.errors import SwatchError
from swatch.export import export_material
from swatch.readers import load_exemplars_with_report, load_material_with_report

pytestmark = pytest.mark.usefixtures("single_thread")


@pytest.mark.parametrize("fmt", ["unreal", "unity", "hdrp", "blender", "mtlx", "usd"])
@pytest.mark.parametrize("fits", [True, False])
def test_every_folder_export_reads_back(
    tmp_path, fmt, fits, make_relief, same_maps, metal_rough_of
):
    m = make_relief(fits=fits)
    out = export_material(m, tmp_path / fmt, fmt, name="wall")
    read, report = load_material_with_report(out)
    assert report.layout == f"swatch export ({fmt})"
    # Unreal, Unity and HDRP hold metal-rough only; the others keep the exact diffuse/specular.
    exact = fmt in ("usd", "mtlx", "blender") or fits
    same_maps(read, m if exact else metal_rough_of(m))
    assert "export.json" in report.map("normal").convention
    assert not report.warnings, report.warnings


def test_unreal_normal_is_read_as_directx(tmp_path, make_relief, same_maps):
    m = make_relief()
    out = export_material(m, tmp_path / "ue", "unreal", name="wall")
    assert json.loads((out / "export.json").read_text())["normal_convention"] == "directx"
    read, report = load_material_with_report(out)
    conv = report.map("normal").convention
    assert conv.startswith("DirectX") and report.map("normal").convention_score < -0.3
    same_maps(read, m)
    # The file itself is DirectX: reading it as OpenGL would turn the relief upside down.
    wrong, _ = load_material_with_report(out, normal_convention="gl")
    assert float((wrong.normal[:, 1] + m.normal[:, 1]).abs().max()) < 2 / 255
    # --normal gl on Unreal writes an OpenGL file, and the manifest says so.
    gl = export_material(m, tmp_path / "ue_gl", "unreal", name="wall", normal="gl")
    read_gl, report_gl = load_material_with_report(gl)
    assert report_gl.map("normal").convention.startswith("OpenGL")
    same_maps(read_gl, m)


def test_unity_metallic_smoothness(tmp_path, make_relief, same_maps):
    m = make_relief()
    out = export_material(m, tmp_path / "unity", "unity", name="wall")
    read, report = load_material_with_report(out)
    rough, metal = report.map("roughness"), report.map("metallic")
    assert rough.file.name == metal.file.name == "wall_MetallicSmoothness.png"
    assert rough.channels == "1 − A" and metal.channels == "R"
    same_maps(read, m)


@pytest.mark.parametrize("fmt", ["unreal", "unity", "hdrp", "mtlx", "usd", "blender"])
def test_sixteen_bit_exports_round_trip_tightly(
    tmp_path, fmt, make_relief, same_maps, metal_rough_of
):
    m = make_relief(fits=True)
    out = export_material(m, tmp_path / fmt, fmt, name="wall", bits=16)
    read, _ = load_material_with_report(out)
    same_maps(
        read, metal_rough_of(m) if fmt in ("unreal", "unity", "hdrp") else m, tol=4 / 65535 + 1e-4
    )


@pytest.mark.parametrize("fmt", ["unreal", "mtlx"])
def test_exr_exports_round_trip(tmp_path, fmt, make_relief, same_maps, metal_rough_of):
    pytest.importorskip("OpenEXR")
    m = make_relief()
    out = export_material(m, tmp_path / fmt, fmt, name="wall", texture_format="exr", bits=32)
    read, report = load_material_with_report(out)
    assert report.map("basecolor").colorspace == "linear"  # EXR colour is linear
    same_maps(read, metal_rough_of(m) if fmt == "unreal" else m, tol=1e-4)


@pytest.mark.parametrize("fmt", ["mtlx", "usd", "unity", "blender"])
def test_directx_exports_of_opengl_targets(tmp_path, fmt, make_relief, same_maps):
    m = make_relief()
    out = export_material(m, tmp_path / fmt, fmt, name="wall", normal="dx")
    read, report = load_material_with_report(out)
    assert report.map("normal").convention.startswith("DirectX")
    same_maps(read, m)


@pytest.mark.parametrize("fmt", ["unreal", "unity", "hdrp", "blender", "mtlx"])
def test_engine_sets_without_manifest_read_by_file_name(
    tmp_path, fmt, make_relief, same_maps, metal_rough_of
):
    """A texture set copied out of an engine project has no export.json: names and the
    measured convention must still give the same material."""
    m = make_relief()
    out = export_material(m, tmp_path / fmt, fmt, name="wall")
    (out / "export.json").unlink()
    read, report = load_material_with_report(out)
    conv = report.map("normal").convention
    assert "detected" in conv and conv.startswith("DirectX" if fmt == "unreal" else "OpenGL")
    same_maps(read, metal_rough_of(m))
    assert report.map("roughness").file is not None


def test_hdrp_mask_map_reads_back_within_one_step(tmp_path, make_relief, same_maps):
    m = make_relief(fits=True)
    out = export_material(m, tmp_path / "hdrp", "hdrp", name="wall", ao=True)
    read, report = load_material_with_report(out)
    assert report.layout == "swatch export (hdrp)"
    assert report.map("roughness").channels == "1 − A" and report.map("metallic").channels == "R"
    ignored = dict(report.ignored)
    assert ignored["wall_MaskMap.png (G)"] == "ambient occlusion is not used"
    assert ignored["wall_MaskMap.png (B)"] == "the HDRP detail mask is not used"
    same_maps(read, m)  # within 1/255 in stored units


def test_export_all_folder_names_its_targets(tmp_path, make_relief):
    out = export_material(make_relief(), tmp_path / "all", "all", name="wall")
    with pytest.raises(SwatchError, match="one export per target"):
        load_material_with_report(out)
    read, _ = load_material_with_report(out / "hdrp")
    assert read.width == 64


def test_exemplar_loader_takes_export_folders(tmp_path, make_relief):
    out = export_material(make_relief(), tmp_path / "ue", "unreal", name="wall")
    mats, report = load_exemplars_with_report(out, size=32)
    assert len(mats) == 1 and max(mats[0].height, mats[0].width) == 32


def test_broken_manifest_is_one_line(tmp_path, make_relief):
    out = export_material(make_relief(), tmp_path / "ue", "unreal", name="wall")
    (out / "export.json").write_text("{not json")
    with pytest.raises(SwatchError, match="export.json is not valid JSON"):
        load_material_with_report(out)
    (out / "export.json").write_text(json.dumps({"textures": {}}))
    with pytest.raises(SwatchError, match="lists no textures"):
        load_material_with_report(out)


def test_missing_texture_names_file_and_fix(tmp_path, make_relief):
    out = export_material(make_relief(), tmp_path / "ue", "unreal", name="wall")
    (out / "T_wall_ORM.png").unlink()
    with pytest.raises(SwatchError, match=r"T_wall_ORM\.png.*missing.*keep the textures"):
        load_material_with_report(out)


@pytest.mark.parametrize(
    "edit,says",
    [
        (lambda e: e.update(file=5), "texture entry it cannot read"),
        (lambda e: e.update(channels={"X": "roughness"}), "texture entry it cannot read"),
        (lambda e: e.update(channels=["basecolor"]), "texture entry it cannot read"),
        (lambda e: e.update(file=""), "empty or invalid path"),
    ],
)
def test_hand_edited_manifest_is_one_line(tmp_path, make_relief, edit, says):
    out = export_material(make_relief(), tmp_path / "ue", "unreal", name="wall")
    doc = json.loads((out / "export.json").read_text())
    edit(next(iter(doc["textures"].values())))
    (out / "export.json").write_text(json.dumps(doc))
    with pytest.raises(SwatchError) as e:
        load_material_with_report(out)
    line = str(e.value)
    assert line.startswith(f"{out / 'export.json'}: ") and says in line, line
    (out / "export.json").write_text("[1, 2]")
    with pytest.raises(SwatchError, match="export.json is not a JSON object"):
        load_material_with_report(out)
