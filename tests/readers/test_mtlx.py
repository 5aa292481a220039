"""MaterialX inputs: swatch's own documents read back; vendor-style graphs; errors."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from PIL import Image

from swatch.color import srgb_to_linear
from swatch.errors import SwatchError
from swatch.export import export_material
from swatch.readers import load_material_with_report

pytest.importorskip("MaterialX")
pytestmark = pytest.mark.usefixtures("single_thread")


@pytest.mark.parametrize("fits", [True, False])
@pytest.mark.parametrize("normal", ["gl", "dx"])
def test_mtlx_document_reads_back(tmp_path, fits, normal, make_relief, same_maps):
    m = make_relief(fits=fits)
    out = export_material(m, tmp_path / "mx", "mtlx", name="wall", normal=normal)
    read, report = load_material_with_report(out / "wall.mtlx")
    assert report.layout == "MaterialX"
    conv = report.map("normal").convention
    assert conv.startswith("OpenGL" if normal == "gl" else "DirectX") and "MaterialX graph" in conv
    same_maps(read, m)
    assert not report.warnings, report.warnings
    if not fits:
        assert any("the texture is F0" in c for c in report.choices)


# The shape of ambientCG's documents: tiledimage nodes at the top level, specular 0 and a coat.
_AMBIENTCG = """<?xml version="1.0"?>
<materialx version="1.38" fileprefix="./">
  <standard_surface name="Rock_StandardSurface" type="surfaceshader">
    <input name="specular" type="float" value="0" />
    <input name="coat" type="float" value="1" />
    <input name="coat_color" type="color3" value="1, 1, 1" />
    <input name="base" type="float" value="1" />
    <input name="base_color" type="color3" nodename="Rock_Color" />
    <input name="normal" type="vector3" nodename="normalmap" />
    <input name="specular_roughness" type="float" nodename="Rock_Roughness" />
    <input name="coat_roughness" type="float" nodename="Rock_Roughness" />
  </standard_surface>
  <surfacematerial name="Rock" type="material">
    <input name="surfaceshader" type="surfaceshader" nodename="Rock_StandardSurface" />
  </surfacematerial>
  <tiledimage name="Rock_Color" type="color3">
    <input name="file" type="filename" value="Rock_Color.png" colorspace="srgb_texture" />
    <input name="uvtiling" type="vector2" value="1.0, 1.0" />
  </tiledimage>
  <tiledimage name="Rock_Roughness" type="float">
    <input name="file" type="filename" value="Rock_Roughness.png" />
    <input name="uvtiling" type="vector2" value="1.0, 1.0" />
  </tiledimage>
  <tiledimage name="Rock_NormalGL" type="vector3">
    <input name="file" type="filename" value="Rock_NormalGL.png" />
    <input name="uvtiling" type="vector2" value="2.0, 2.0" />
  </tiledimage>
  <normalmap name="normalmap" type="vector3">
    <input name="in" type="vector3" nodename="Rock_NormalGL" />
    <input name="scale" type="float" value="1.0" />
  </normalmap>
</materialx>
"""


def test_vendor_style_document(tmp_path, make_relief):
    m = make_relief()
    rng = np.random.default_rng(0)
    colour = rng.integers(0, 256, (48, 64, 3), dtype=np.uint8)
    Image.fromarray(colour).save(tmp_path / "Rock_Color.png")
    Image.fromarray(np.full((48, 64), 128, np.uint8)).save(tmp_path / "Rock_Roughness.png")
    enc = np.round(((m.normal[0].permute(1, 2, 0).numpy() + 1) / 2) * 255).astype(np.uint8)
    Image.fromarray(enc).save(tmp_path / "Rock_NormalGL.png")
    (tmp_path / "Rock.mtlx").write_text(_AMBIENTCG)
    read, report = load_material_with_report(tmp_path / "Rock.mtlx")
    expect = srgb_to_linear(
        torch.from_numpy(colour.astype(np.float32) / 255).permute(2, 0, 1)[None]
    )
    torch.testing.assert_close(read.diffuse, expect, atol=1e-6, rtol=0)
    torch.testing.assert_close(read.specular, torch.full_like(read.specular, 0.04))
    torch.testing.assert_close(read.roughness, torch.full_like(read.roughness, 128 / 255))
    assert float((read.normal - m.normal).abs().max()) < 2 / 255
    assert any("coat is read as the specular layer" in c for c in report.choices)
    assert any("uvtiling 2.0, 2.0 is not applied" in w for w in report.warnings)


def test_errors_name_file_and_fix(tmp_path):
    bad = tmp_path / "bad.mtlx"
    bad.write_text("<materialx><unclosed")
    with pytest.raises(
        SwatchError, match=r"bad\.mtlx: is not a readable MaterialX document.*re-export"
    ):
        load_material_with_report(bad)
    (tmp_path / "Rock.mtlx").write_text(_AMBIENTCG)
    with pytest.raises(SwatchError, match=r"Rock_Color\.png is missing — keep the textures"):
        load_material_with_report(tmp_path / "Rock.mtlx")
    other = tmp_path / "other.mtlx"
    other.write_text(
        '<?xml version="1.0"?><materialx version="1.39">'
        '<surfacematerial name="M" type="material">'
        '<input name="surfaceshader" type="surfaceshader" nodename="S" /></surfacematerial>'
        '<disney_principled name="S" type="surfaceshader" /></materialx>'
    )
    with pytest.raises(SwatchError, match="disney_principled, which swatch does not read"):
        load_material_with_report(other)


def _chain(n: int, cycle: bool) -> str:
    """A graph of ``n`` ``add`` nodes, each fed twice by the next (2^n paths to the end); with
    ``cycle`` the last feeds the first."""
    nodes = []
    for i in range(n):
        nxt = f"n{i + 1}" if i + 1 < n else ("n0" if cycle else None)
        if nxt is None:
            nodes.append(
                f'<image name="n{i}" type="color3">'
                '<input name="file" type="filename" value="c.png" /></image>'
            )
        else:
            nodes.append(
                f'<add name="n{i}" type="color3">'
                f'<input name="in1" type="color3" nodename="{nxt}" />'
                f'<input name="in2" type="color3" nodename="{nxt}" /></add>'
            )
    return (
        '<?xml version="1.0"?>\n<materialx version="1.38">\n'
        '  <standard_surface name="S" type="surfaceshader">\n'
        '    <input name="base_color" type="color3" nodename="n0" />\n'
        "  </standard_surface>\n"
        '  <surfacematerial name="M" type="material">\n'
        '    <input name="surfaceshader" type="surfaceshader" nodename="S" />\n'
        "  </surfacematerial>\n  " + "\n  ".join(nodes) + "\n</materialx>\n"
    )


def test_graph_walk_is_linear_and_refuses_cycles(tmp_path, monkeypatch):
    import swatch.readers.mtlx as mtlx

    real, calls = mtlx._Reader._walk_node, {"n": 0}

    def counted(self, *a, **k):
        calls["n"] += 1
        if calls["n"] > 1000:  # fail fast instead of walking 2^40 paths
            raise AssertionError("the graph walk visits nodes more than once")
        return real(self, *a, **k)

    monkeypatch.setattr(mtlx._Reader, "_walk_node", counted)
    Image.fromarray(np.full((4, 4, 3), 100, np.uint8)).save(tmp_path / "c.png")
    dag = tmp_path / "dag.mtlx"
    dag.write_text(_chain(40, cycle=False))
    _, report = load_material_with_report(dag)
    assert report.map("basecolor").file.name == "c.png"
    assert calls["n"] <= 2 * 40
    cyc = tmp_path / "cycle.mtlx"
    cyc.write_text(_chain(40, cycle=True))
    with pytest.raises(SwatchError, match=r"cycle\.mtlx: node n\d+ feeds back into itself"):
        load_material_with_report(cyc)
