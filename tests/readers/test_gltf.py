"""glTF inputs: swatch's own .glb reads back; .gltf with files, data URIs, factors, extensions."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest
import torch
from PIL import Image

from swatch.color import srgb_to_linear
from swatch.errors import SwatchError
from swatch.export import export_material
from swatch.readers import load_exemplars_with_report, load_material_with_report

pygltflib = pytest.importorskip("pygltflib")
pytestmark = [
    pytest.mark.usefixtures("single_thread"),
    # pygltflib's own image conversion (used to build the .gltf inputs) warns about its views.
    pytest.mark.filterwarnings("ignore:Removing bufferView"),
]


@pytest.mark.parametrize("fits", [True, False])
def test_glb_export_reads_back(tmp_path, fits, make_relief, same_maps):
    m = make_relief(fits=fits)
    glb = export_material(m, tmp_path / "wall.glb", "gltf", name="wall")
    read, report = load_material_with_report(glb)
    assert report.layout == "glTF" and report.model == "metal-rough"
    assert report.map("normal").convention.startswith("OpenGL (glTF spec, score +")
    # Not fitting metal-rough, the export carries F0 in KHR_materials_specular: exact again.
    assert (report.map("specular") is not None) == (not fits)
    same_maps(read, m)
    assert not report.warnings


def _gltf_with_files(tmp_path, glb, fmt):
    doc = pygltflib.GLTF2.load(str(glb))
    folder = tmp_path / f"gltf_{fmt.name}"
    folder.mkdir()
    doc.convert_images(fmt, path=str(folder))
    doc.convert_buffers(pygltflib.BufferFormat.BINFILE)
    doc.save(str(folder / "wall.gltf"))
    return folder / "wall.gltf"


@pytest.mark.parametrize("fmt", ["FILE", "DATAURI"])
def test_gltf_with_external_files_or_data_uris(tmp_path, fmt, make_relief, same_maps):
    m = make_relief()
    glb = export_material(m, tmp_path / "wall.glb", "gltf", name="wall")
    gltf = _gltf_with_files(tmp_path, glb, getattr(pygltflib.ImageFormat, fmt))
    read, report = load_material_with_report(gltf)
    same_maps(read, m)
    if fmt == "FILE":
        # A folder holding only the document (Poly Haven's glTF download) reads it too.
        read2, report2 = load_material_with_report(gltf.parent)
        same_maps(read2, m)
        assert any("read the document wall.gltf" in c for c in report2.choices)


def _write_json(path, doc):
    path.write_text(json.dumps(doc))
    return path


def test_factors_without_textures(tmp_path):
    doc = {
        "asset": {"version": "2.0"},
        "materials": [
            {
                "name": "paint",
                "pbrMetallicRoughness": {
                    "baseColorFactor": [0.5, 0.25, 0.1, 1.0],
                    "metallicFactor": 0.0,
                    "roughnessFactor": 0.7,
                },
            },
            {"name": "other"},
        ],
    }
    m, report = load_material_with_report(_write_json(tmp_path / "paint.gltf", doc), size=16)
    assert (m.height, m.width) == (16, 16)
    torch.testing.assert_close(m.diffuse[0, :, 0, 0], torch.tensor([0.5, 0.25, 0.1]))
    torch.testing.assert_close(m.specular, torch.full_like(m.specular, 0.04))
    torch.testing.assert_close(m.roughness, torch.full_like(m.roughness, 0.7))
    assert torch.all(m.normal[:, 2] == 1)
    assert any("2 materials" in c and "'paint'" in c for c in report.choices)
    assert report.map("roughness").note.startswith("constant 0.7")


def _png(path, arr):
    Image.fromarray(arr).save(path)
    return path.name


def test_texture_transform_and_ior_and_spec_gloss(tmp_path):
    rng = np.random.default_rng(0)
    base = rng.integers(0, 256, (8, 8, 3), dtype=np.uint8)
    doc = {
        "asset": {"version": "2.0"},
        "images": [{"uri": _png(tmp_path / "base.png", base)}],
        "textures": [{"source": 0}],
        "extensionsUsed": ["KHR_texture_transform", "KHR_materials_ior"],
        "materials": [
            {
                "pbrMetallicRoughness": {
                    "baseColorTexture": {
                        "index": 0,
                        "extensions": {"KHR_texture_transform": {"scale": [2, 2]}},
                    },
                    "metallicFactor": 0.0,
                },
                "extensions": {"KHR_materials_ior": {"ior": 2.0}},
            }
        ],
    }
    m, report = load_material_with_report(_write_json(tmp_path / "t.gltf", doc))
    assert any("KHR_texture_transform is not applied" in w for w in report.warnings)
    expect = srgb_to_linear(torch.from_numpy(base.astype(np.float32) / 255).permute(2, 0, 1)[None])
    torch.testing.assert_close(m.diffuse, expect, atol=1e-6, rtol=0)
    torch.testing.assert_close(m.specular, torch.full_like(m.specular, (1 / 3) ** 2))
    # KHR_materials_pbrSpecularGlossiness: diffuse + F0 used directly, roughness = 1 − gloss.
    sg = np.concatenate([base, np.full((8, 8, 1), 204, np.uint8)], axis=2)
    doc = {
        "asset": {"version": "2.0"},
        "images": [{"uri": "base.png"}, {"uri": _png(tmp_path / "sg.png", sg)}],
        "textures": [{"source": 0}, {"source": 1}],
        "materials": [
            {
                "extensions": {
                    "KHR_materials_pbrSpecularGlossiness": {
                        "diffuseTexture": {"index": 0},
                        "specularGlossinessTexture": {"index": 1},
                        "glossinessFactor": 0.5,
                    }
                }
            }
        ],
    }
    m, report = load_material_with_report(_write_json(tmp_path / "sg.gltf", doc))
    assert report.model == "diffuse-specular"
    torch.testing.assert_close(m.specular, expect, atol=1e-6, rtol=0)
    torch.testing.assert_close(m.roughness, torch.full_like(m.roughness, 1 - 0.8 * 0.5))


def test_broken_and_unreadable_files_are_one_line(tmp_path, monkeypatch, make_relief):
    bad = tmp_path / "bad.glb"
    bad.write_bytes(b"glTF\x02\x00\x00\x00garbage")
    with pytest.raises(SwatchError, match=r"bad\.glb: is not a readable glTF file.*re-export") as e:
        load_exemplars_with_report(bad)
    assert "\n" not in str(e.value)
    empty = _write_json(tmp_path / "empty.gltf", {"asset": {"version": "2.0"}})
    with pytest.raises(SwatchError, match="has no material"):
        load_material_with_report(empty)
    glb = export_material(make_relief(), tmp_path / "wall.glb", "gltf", name="wall")
    gltf = _gltf_with_files(tmp_path, glb, pygltflib.ImageFormat.FILE)
    for png in gltf.parent.glob("*.png"):
        png.unlink()
    with pytest.raises(SwatchError, match=r"missing — keep the textures beside the document"):
        load_material_with_report(gltf)
    monkeypatch.setitem(sys.modules, "pygltflib", None)
    with pytest.raises(SwatchError, match=r"pygltflib.*pip install 'swatch\[export\]'"):
        load_material_with_report(glb)


@pytest.mark.parametrize(
    "edit,says",
    [
        (lambda d: d["textures"][0].update(source=99), "refers to image 99, which it lacks"),
        (lambda d: d["images"][0].update(bufferView=7), "refers to buffer view 7"),
        (lambda d: d["bufferViews"][0].update(buffer=-1), "refers to buffer -1"),
        (lambda d: d["bufferViews"][0].update(byteOffset=-5), "has a broken buffer view"),
        (lambda d: d["bufferViews"][0].update(byteLength=10**12), "is truncated"),
        (lambda d: d["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"].update(index=1e9),
         "refers to texture"),
        (lambda d: d["materials"][0]["pbrMetallicRoughness"].update(baseColorFactor="red"),
         "glTF file"),
        (lambda d: d["textures"][0].update(source="zero"), "not a readable glTF file"),
    ],
)  # fmt: skip
def test_out_of_range_and_mistyped_fields_are_one_line(tmp_path, edit, says):
    doc = {
        "asset": {"version": "2.0"},
        "buffers": [{"uri": "data:application/octet-stream;base64,AAAA", "byteLength": 3}],
        "bufferViews": [{"buffer": 0, "byteLength": 3}],
        "images": [{"bufferView": 0, "mimeType": "image/png"}],
        "textures": [{"source": 0}],
        "materials": [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}],
    }
    edit(doc)
    path = _write_json(tmp_path / "hand.gltf", doc)
    with pytest.raises(SwatchError) as e:
        load_material_with_report(path)
    line = str(e.value)
    assert line.startswith(f"{path}: ") and says in line and "\n" not in line, line
