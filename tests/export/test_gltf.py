"""glTF export: structure (pygltflib), the Khronos validator, and the round trip of the maps."""

from __future__ import annotations

import json
import subprocess

import pytest
import torch

from swatch.color import linear_to_srgb
from swatch.errors import SwatchError
from swatch.export import export_material
from swatch.export.gltf import SPECULAR_EXTENSION, plane_geometry, read_glb

pytestmark = pytest.mark.usefixtures("single_thread")
pygltflib = pytest.importorskip("pygltflib")

# 8-bit storage: one sRGB level is ≤ 1/255 in the encoded domain; normals within 1°.
SRGB_TOL = 1.01 / 255
LINEAR_TOL = 0.51 / 255


def _srgb_err(a: torch.Tensor, b: torch.Tensor) -> float:
    return float((linear_to_srgb(a) - linear_to_srgb(b)).abs().max())


def _normal_err_deg(a: torch.Tensor, b: torch.Tensor) -> float:
    return float(torch.rad2deg(torch.acos((a * b).sum(1).clamp(-1, 1))).max())


def _clean_reports(gltf_validator, files) -> list[dict]:
    """The Khronos validator's report of each file, asserted free of errors and warnings."""
    proc = subprocess.run(
        [*gltf_validator, *map(str, files)], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0, proc.stderr
    reports = [json.loads(line) for line in proc.stdout.splitlines()]
    assert len(reports) == len(files)
    for report in reports:
        issues = report["issues"]
        assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, issues["messages"]
    return reports


def test_metal_rough_material_round_trips(tmp_path, material):
    path = export_material(material, tmp_path / "m.glb", "gltf", name="pattern")
    back = read_glb(path)
    assert SPECULAR_EXTENSION not in json.dumps(
        pygltflib.GLTF2.load_binary(path).materials[0].extensions
    )
    assert _srgb_err(back["diffuse"], material.diffuse) < 2 * SRGB_TOL
    assert (back["specular"] - material.specular).abs().max() < 2 * SRGB_TOL
    assert (back["roughness"] - material.roughness).abs().max() <= LINEAR_TOL
    assert _normal_err_deg(back["normal"], material.normal) < 1.0
    assert torch.equal(back["metallic"].round(), back["metallic"])  # the metal half stays binary


def test_coloured_specular_uses_the_extension(tmp_path, coloured_specular):
    path = export_material(coloured_specular, tmp_path / "m.glb", "gltf")
    doc = pygltflib.GLTF2.load_binary(path)
    assert doc.extensionsUsed == [SPECULAR_EXTENSION]
    ext = doc.materials[0].extensions[SPECULAR_EXTENSION]
    assert ext["specularColorFactor"] == pytest.approx([25.0] * 3)
    back = read_glb(path)
    # Base colour is ρd and F0 = min(0.04 · 25 · texture, 1) = ρs.
    assert _srgb_err(back["basecolor"], coloured_specular.diffuse) <= SRGB_TOL
    assert _srgb_err(back["specular"], coloured_specular.specular) <= SRGB_TOL
    assert float(back["metallic"].max()) == 0.0


def test_structure(tmp_path, material):
    path = export_material(material, tmp_path / "m.glb", "gltf", ao=True)
    doc = pygltflib.GLTF2.load_binary(path)
    assert doc.asset.version == "2.0"
    prim = doc.meshes[0].primitives[0]
    for attr in ("POSITION", "NORMAL", "TANGENT", "TEXCOORD_0"):
        assert getattr(prim.attributes, attr) is not None
    mat = doc.materials[0]
    assert mat.occlusionTexture.index == mat.pbrMetallicRoughness.metallicRoughnessTexture.index
    assert len(doc.images) == 3 and all(i.mimeType == "image/png" for i in doc.images)
    # The buffer is fully used and every view lies inside it.
    blob = doc.binary_blob()
    assert doc.buffers[0].byteLength == len(blob)
    for v in doc.bufferViews:
        assert v.byteOffset + v.byteLength <= len(blob)
    assert read_glb(path)["ao"].shape == (1, 1, 48, 64)


def test_geometry_matches_the_renderer_frame():
    geo = plane_geometry(64, 32)
    pos, uv = geo["POSITION"], geo["TEXCOORD_0"]
    assert pos[:, 0].min() == -1 and pos[:, 0].max() == 1 and pos[:, 1].max() == 0.5
    top = pos[:, 1] > 0
    assert (uv[top, 1] == 0).all()  # glTF image origin is top-left: the top edge has v = 0
    a, b, c = (pos[i] for i in geo["index"][:3])
    assert (
        float((b - a)[0] * (c - a)[1] - (b - a)[1] * (c - a)[0]) > 0
    )  # counter-clockwise seen from +Z


@pytest.mark.parametrize("fits", [True, False])
def test_khronos_validator_reports_no_errors_or_warnings(
    tmp_path, make_material, gltf_validator, fits
):
    m = make_material(fits=fits)
    files = [
        export_material(m, tmp_path / f"m{fits}.glb", "gltf", ao=True),
        export_material(m, tmp_path / f"j{fits}.glb", "gltf", texture_format="jpg"),
        export_material(m, tmp_path / f"s{fits}.glb", "gltf", bits=16, tileable=True),
    ]
    for report in _clean_reports(gltf_validator, files):
        assert report["info"]["materialCount"] == 1
        assert report["info"]["hasTextures"]


def test_validator_catches_a_broken_file(tmp_path, material, gltf_validator):
    # The harness must be able to fail: point the normal texture at a texture that does not exist.
    doc = pygltflib.GLTF2.load_binary(export_material(material, tmp_path / "m.glb", "gltf"))
    doc.materials[0].normalTexture.index = 7
    broken = tmp_path / "broken.glb"
    broken.write_bytes(b"".join(doc.save_to_bytes()))
    proc = subprocess.run(
        [*gltf_validator, str(broken)], capture_output=True, text=True, timeout=60
    )
    assert json.loads(proc.stdout)["issues"]["numErrors"] > 0


def test_errors(tmp_path, material):
    with pytest.raises(SwatchError, match="OpenGL"):
        export_material(material, tmp_path / "m.glb", "gltf", normal="dx")
    with pytest.raises(SwatchError, match="exr"):
        export_material(material, tmp_path / "m.glb", "gltf", texture_format="exr")
    export_material(material, tmp_path / "m.glb", "gltf")
    with pytest.raises(SwatchError, match="--force"):
        export_material(material, tmp_path / "m.glb", "gltf")
    export_material(material, tmp_path / "m.glb", "gltf", force=True)
    # A folder gets <name>.glb inside.
    assert export_material(material, tmp_path / "dir", "gltf", name="wall 01").name == "wall_01.glb"


@pytest.mark.parametrize("fits", [True, False])
def test_gltf_writes_json_with_separate_textures(tmp_path, make_material, fits):
    from swatch.readers import load_material_with_report

    m = make_material(fits=fits)
    out = export_material(m, tmp_path / "scene" / "wall.gltf", "gltf", name="Wall")
    assert out == tmp_path / "scene" / "wall.gltf"
    names = sorted(p.name for p in out.parent.iterdir())
    textures = ["Wall_BaseColor.png", "Wall_Normal.png", "Wall_ORM.png"]
    if not fits:
        textures.append("Wall_Specular.png")
    assert names == sorted([*textures, "wall.bin", "wall.gltf"])
    doc = json.loads(out.read_text())  # plain JSON, no binary chunk
    assert sorted(i["uri"] for i in doc["images"]) == sorted(textures)
    assert doc["buffers"][0]["uri"] == "wall.bin"
    assert doc["buffers"][0]["byteLength"] == (out.parent / "wall.bin").stat().st_size
    # swatch's glTF reader finds the files beside the document.
    read, report = load_material_with_report(out)
    assert report.layout == "glTF"
    srgb = linear_to_srgb
    assert float((srgb(read.diffuse) - srgb(m.diffuse)).abs().max()) < 2 * SRGB_TOL
    assert float((read.specular - m.specular).abs().max()) < 2 * SRGB_TOL
    assert float((read.roughness - m.roughness).abs().max()) <= LINEAR_TOL
    assert _normal_err_deg(read.normal, m.normal) < 1.0
    # .glb stays one file.
    glb = export_material(m, tmp_path / "one" / "wall.glb", "gltf")
    assert [p.name for p in glb.parent.iterdir()] == ["wall.glb"]


def test_gltf_refuses_to_overwrite_any_of_its_files(tmp_path, material):
    out = export_material(material, tmp_path / "wall.gltf", "gltf", name="Wall")
    (tmp_path / "wall.gltf").unlink()
    before = (tmp_path / "Wall_ORM.png").read_bytes()
    with pytest.raises(SwatchError, match="already exists"):
        export_material(material, out, "gltf", name="Wall")
    assert not (tmp_path / "wall.gltf").exists()  # nothing written when one file is in the way
    assert (tmp_path / "Wall_ORM.png").read_bytes() == before
    export_material(material, out, "gltf", name="Wall", force=True)
    assert out.is_file()


def test_khronos_validator_accepts_a_gltf_with_files(tmp_path, make_material, gltf_validator):
    from swatch.readers.vendor import VendorMaps

    files = [
        export_material(make_material(fits=fits), tmp_path / f"f{fits}" / "m.gltf", "gltf")
        for fits in (True, False)
    ]
    m = make_material()
    x = torch.linspace(0, 1, m.width).view(1, 1, 1, -1).expand(1, 1, m.height, -1)
    for mode, alpha in (("mask", (x > 0.5).float()), ("blend", 0.2 + 0.8 * x)):
        vendor = VendorMaps(opacity=alpha.contiguous())
        files.append(export_material(m, tmp_path / f"{mode}.glb", "gltf", vendor=vendor))
        files.append(export_material(m, tmp_path / mode / "m.gltf", "gltf", vendor=vendor))
    _clean_reports(gltf_validator, files)
    # The harness reads the files beside a .gltf: without one of them it must fail.
    (files[0].parent / "material_Normal.png").unlink()
    proc = subprocess.run(
        [*gltf_validator, str(files[0])], capture_output=True, text=True, timeout=60
    )
    assert json.loads(proc.stdout)["issues"]["numErrors"] > 0


def test_opacity_goes_into_base_colour_alpha(tmp_path, material):
    from swatch.readers.decode import read_texture
    from swatch.readers.vendor import VendorMaps

    x = torch.linspace(0, 1, material.width).view(1, 1, 1, -1).expand(1, 1, material.height, -1)
    for alpha, mode in (((x > 0.5).float(), "MASK"), (0.2 + 0.8 * x, "BLEND")):
        vendor = VendorMaps(opacity=alpha.contiguous())
        path = export_material(
            material,
            tmp_path / f"{mode}.gltf",
            "gltf",
            name=mode,
            vendor=vendor,
            texture_format="jpg",
        )
        doc = json.loads(path.read_text())
        mat = doc["materials"][0]
        assert mat["alphaMode"] == mode and ("alphaCutoff" in mat) == (mode == "MASK")
        base = doc["images"][
            doc["textures"][mat["pbrMetallicRoughness"]["baseColorTexture"]["index"]]["source"]
        ]
        assert base["uri"].endswith(".png")  # JPEG has no alpha: the base colour stays PNG
        rgba = read_texture(path.parent / base["uri"])
        assert float((rgba[:, 3:4] - alpha).abs().max()) <= LINEAR_TOL
