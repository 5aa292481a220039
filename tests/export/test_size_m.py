"""The real-world size (``size_m``) through every export format that has a place for it, read
back from that place: glTF's plane in metres (and its extras), MaterialX ``realworldimagesize``,
USD's plane and custom data, ``export.json`` and the engine notes; and through the CLI, from
``swatch transfer --size-m`` to ``material.json`` to ``swatch export``."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest
import torch

from swatch.cli import main
from swatch.errors import ParameterError
from swatch.export import export_material
from swatch.materials import save_material
from swatch.readers import load_material
from swatch.realsize import read_size_m

pytestmark = pytest.mark.usefixtures("single_thread")

SIZE_M = (2.4, 1.2)


def _positions_extent(path) -> tuple[float, float]:
    pygltflib = pytest.importorskip("pygltflib")
    doc = pygltflib.GLTF2.load(str(path))
    acc = doc.accessors[doc.meshes[0].primitives[0].attributes.POSITION]
    return acc.max[0] - acc.min[0], acc.max[1] - acc.min[1]


def test_glb_plane_is_the_real_size(tmp_path, material, gltf_validator):
    path = export_material(material, tmp_path / "m.glb", "gltf", size_m=SIZE_M)
    assert read_size_m(path) == SIZE_M  # extras.swatch.size_m
    assert _positions_extent(path) == pytest.approx(SIZE_M)
    unknown = export_material(material, tmp_path / "u.glb", "gltf")
    assert read_size_m(unknown) is None
    assert _positions_extent(unknown) == pytest.approx((2.0, 1.5))  # 64×48: 2 units long side
    proc = subprocess.run([*gltf_validator, str(path)], capture_output=True, text=True, timeout=60)
    issues = json.loads(proc.stdout.splitlines()[0])["issues"]
    assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, issues["messages"]


def test_gltf_json_carries_it_too(tmp_path, material):
    path = export_material(material, tmp_path / "m.gltf", "gltf", size_m=SIZE_M)
    assert read_size_m(path) == SIZE_M and _positions_extent(path) == pytest.approx(SIZE_M)


def test_mtlx_realworldimagesize(tmp_path, material):
    mx = pytest.importorskip("MaterialX")
    out = export_material(material, tmp_path / "mtlx", "mtlx", size_m=SIZE_M)  # validated
    doc = mx.createDocument()
    mx.readFromXmlFile(doc, str(out / "material.mtlx"))
    images = [n for n in doc.getNodeGraph("NG_material").getNodes() if n.getInput("file")]
    assert images and all(n.getCategory() == "tiledimage" for n in images)
    for n in images:
        size = n.getInput("realworldimagesize")
        assert list(size.getValue()) == pytest.approx(SIZE_M) and size.getUnit() == "meter"
    assert read_size_m(out / "material.mtlx") == pytest.approx(SIZE_M)
    back = load_material(out / "material.mtlx")  # the swatch reader follows tiledimage
    assert float((back.diffuse - material.diffuse).abs().max()) < 0.02
    plain = export_material(material, tmp_path / "plain", "mtlx")
    assert read_size_m(plain / "material.mtlx") is None
    assert "tiledimage" not in (plain / "material.mtlx").read_text()


def test_usd_plane_and_custom_data(tmp_path, material):
    pytest.importorskip("pxr")
    from pxr import Usd, UsdGeom

    out = export_material(material, tmp_path / "usd", "usd", name="wall", size_m=SIZE_M)
    stage = Usd.Stage.Open(str(out / "wall.usda"))
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    points = np.array(UsdGeom.Mesh(stage.GetPrimAtPath("/wall/Plane")).GetPointsAttr().Get())
    assert np.ptp(points[:, :2], axis=0) == pytest.approx(SIZE_M)
    assert tuple(stage.GetDefaultPrim().GetCustomDataByKey("swatch:size_m")) == SIZE_M
    assert read_size_m(out) == SIZE_M  # export.json


@pytest.mark.parametrize(
    ("fmt", "notes", "text"),
    [
        ("unreal", "UNREAL.md", "240 × 120 units"),
        ("unity", "UNITY.md", "2.4 × 1.2 units"),
        ("hdrp", "HDRP.md", "(1/2.4, 1/1.2)"),
        ("blender", "BLENDER.md", "Scale (1/2.4, 1/1.2, 1)"),
    ],
)
def test_engine_notes_and_manifest(tmp_path, material, fmt, notes, text):
    out = export_material(material, tmp_path / fmt, fmt, size_m=SIZE_M)
    assert json.loads((out / "export.json").read_text())["size_m"] == list(SIZE_M)
    note = (out / notes).read_text()
    assert "2.4 × 1.2 m" in note and text in note
    assert read_size_m(out) == SIZE_M
    unknown = export_material(material, tmp_path / f"{fmt}_u", fmt)
    assert json.loads((unknown / "export.json").read_text())["size_m"] is None
    assert "Real-world size: unknown" in (unknown / notes).read_text()


def test_bad_size_is_a_parameter_error(tmp_path, material):
    with pytest.raises(ParameterError, match="size_m"):
        export_material(material, tmp_path / "x", "unity", size_m=(0, 1))


def test_cli_records_the_size_and_export_reads_it(tmp_path, make_material, capsys):
    from swatch.color import linear_to_srgb
    from swatch.outputs import write_image
    from swatch.render import render_input

    ex = make_material(h=32, w=32)
    exemplar = save_material(ex, tmp_path / "ex")
    photo = write_image(
        linear_to_srgb(render_input(ex, torch.Generator().manual_seed(0))[0]), tmp_path / "p.png"
    )
    out = tmp_path / "result"
    args = ["transfer", str(photo), "-e", str(exemplar), "-o", str(out), "--method", "lookup"]
    assert main([*args, "--size-m", "2.4x1.2"]) == 0
    assert json.loads((out / "material.json").read_text())["metadata"]["size_m"] == [2.4, 1.2]
    capsys.readouterr()
    assert main(["export", str(out), "--format", "gltf", "-o", str(tmp_path / "r.glb")]) == 0
    assert "2.4x1.2 m" in capsys.readouterr().out
    assert read_size_m(tmp_path / "r.glb") == SIZE_M
    # --size-m on export overrides what the folder records.
    dest = tmp_path / "o.glb"
    assert main(["export", str(out), "--format", "gltf", "-o", str(dest), "--size-m", "1x1"]) == 0
    assert read_size_m(dest) == (1.0, 1.0)
    capsys.readouterr()
    assert main([*args, "--size-m", "2.4", "--force"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--size-m" in err and "WIDTHxHEIGHT" in err


def test_job_file_key(tmp_path):
    from swatch.errors import SwatchError
    from swatch.jobs import load_jobs

    base = '[[jobs]]\nphotos = ["p.png"]\nexemplars = ["ex"]\noutput = "out"\n'
    path = tmp_path / "jobs.toml"
    path.write_text(base + 'size_m = "2.4x1.2"\n')
    assert load_jobs(path)[0].size_m == SIZE_M
    path.write_text(base + "size_m = [3, 1.5]\n")
    assert load_jobs(path)[0].size_m == (3.0, 1.5)
    path.write_text(base)
    assert load_jobs(path)[0].size_m is None
    path.write_text(base + 'size_m = "big"\n')
    with pytest.raises(SwatchError, match=r"jobs\[1\]\.size_m: must be WIDTHxHEIGHT"):
        load_jobs(path)
