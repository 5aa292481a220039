"""MaterialX export: validates against the standard libraries, generates a GLSL shader, and the
textures it references load back to the material's maps."""

from __future__ import annotations

import json

import pytest
import torch

from swatch.color import linear_to_srgb
from swatch.errors import SwatchError
from swatch.export import export_material
from swatch.export.mtlx import read_mtlx_textures, standard_libraries, validate_document
from swatch.maps import metal_rough_to_diffuse_specular
from swatch.readers.decode import read_texture
from swatch.readers.export_folder import read_export

pytestmark = pytest.mark.usefixtures("single_thread")
mx = pytest.importorskip("MaterialX")

SRGB_TOL = 1.01 / 255


def _load(path):
    doc = mx.createDocument()
    mx.readFromXmlFile(doc, str(path))
    return doc


def _validated(doc):
    doc.importLibrary(standard_libraries())
    ok, message = doc.validate()
    assert ok, message
    return doc


def test_metal_rough_document_validates_and_round_trips(tmp_path, material):
    out = export_material(material, tmp_path / "mx", "mtlx", name="pattern")
    doc = _validated(_load(out / "pattern.mtlx"))
    shader = doc.getNode("SR_pattern")
    assert shader.getCategory() == "standard_surface"
    tex = read_mtlx_textures(out / "pattern.mtlx")
    assert set(tex) == {"base_color", "metalness", "specular_roughness", "normal", "displacement"}
    assert tex["base_color"]["colorspace"] == "srgb_texture"
    base = read_texture(out / tex["base_color"]["file"], "srgb")
    metal = read_texture(out / tex["metalness"]["file"])
    rough = read_texture(out / tex["specular_roughness"]["file"])
    d, s = metal_rough_to_diffuse_specular(base, metal)
    assert float((linear_to_srgb(d) - linear_to_srgb(material.diffuse)).abs().max()) < 2 * SRGB_TOL
    assert float((s - material.specular).abs().max()) < 2 * SRGB_TOL
    assert float((rough - material.roughness).abs().max()) <= 0.51 / 255
    # The manifest reader agrees with what the document references.
    maps = read_export(out)
    assert torch.equal(maps["basecolor"], base)
    disp = doc.getNode("DS_pattern")
    assert disp.getInputValue("scale") == pytest.approx(
        json.loads((out / "export.json").read_text())["height"]["scale_uv"], rel=1e-5
    )


def test_coloured_specular_goes_through_an_ior_graph(tmp_path, coloured_specular):
    out = export_material(coloured_specular, tmp_path / "mx", "mtlx", name="spec")
    doc = _validated(_load(out / "spec.mtlx"))
    tex = read_mtlx_textures(out / "spec.mtlx")
    assert "specular_color" in tex and "metalness" not in tex
    shader = doc.getNode("SR_spec")
    assert shader.getInput("specular_IOR").getConnectedOutput() is not None
    # Evaluate the graph's formula on the stored texture: F0 of the IOR times the tint is ρs.
    spec = read_texture(out / tex["specular_color"]["file"], "srgb")
    mean = spec.mean(1, keepdim=True).clamp_min(1e-4)
    ior = (1 + mean.sqrt()) / (1 - mean.sqrt())
    f0 = ((ior - 1) / (ior + 1)) ** 2 * (spec / mean)
    assert float((f0 - coloured_specular.specular).abs().max()) < 2 * SRGB_TOL


def test_documents_generate_a_glsl_shader(tmp_path, make_material):
    gen_glsl = pytest.importorskip("MaterialX.PyMaterialXGenGlsl")
    gen_shader = pytest.importorskip("MaterialX.PyMaterialXGenShader")
    for fits, normal in ((True, "gl"), (False, "dx")):
        out = export_material(
            make_material(fits=fits), tmp_path / f"mx{fits}", "mtlx", name="g", normal=normal
        )
        doc = _validated(_load(out / "g.mtlx"))
        gen = gen_glsl.GlslShaderGenerator.create()
        ctx = gen_shader.GenContext(gen)
        ctx.registerSourceCodeSearchPath(mx.getDefaultDataSearchPath())
        shader = gen.generate("swatch_test", doc.getChild("M_g"), ctx)
        source = shader.getSourceCode(gen_shader.PIXEL_STAGE)
        assert "normal_map" in source
        assert ("normal_dx_to_gl" in source) == (normal == "dx")


def test_directx_normals_are_flipped_back_in_the_graph(tmp_path, material):
    out = export_material(material, tmp_path / "mx", "mtlx", name="dx", normal="dx")
    doc = _validated(_load(out / "dx.mtlx"))
    flip = doc.getNodeGraph("NG_dx").getNode("normal_flip_y")
    assert list(flip.getInputValue("in2")) == [1, -1, 1]
    back = read_export(out)  # the manifest says directx, so the reader flips it back
    cos = (back["normal"] * material.normal).sum(1)
    assert float(cos.min()) > 0.9998


def test_invalid_documents_are_rejected(material):
    doc = mx.createDocument()
    node = doc.addNode("standard_surface", "SR_bad", "surfaceshader")
    node.setInputValue("base_color", 0.5)  # a float on a color3 input
    with pytest.raises(SwatchError, match="does not validate|no definition"):
        validate_document(doc)
    doc2 = mx.createDocument()
    doc2.addNode("no_such_node", "x", "float")
    with pytest.raises(SwatchError):
        validate_document(doc2)


def test_folder_target_is_required(tmp_path, material):
    with pytest.raises(SwatchError, match="folder"):
        export_material(material, tmp_path / "m.mtlx", "mtlx")


@pytest.mark.parametrize("texture_format", ["png", "jpg", "exr"])
@pytest.mark.parametrize("fits", [True, False])
def test_colour_space_follows_the_texture_format(tmp_path, make_material, texture_format, fits):
    """EXR stores colour linear, so its colour inputs must say lin_rec709, PNG/JPEG sRGB."""
    if texture_format == "exr":
        pytest.importorskip("OpenEXR")
    out = export_material(
        make_material(fits=fits), tmp_path / "mx", "mtlx", name="m", texture_format=texture_format
    )
    tex = read_mtlx_textures(out / "m.mtlx")
    expected = "lin_rec709" if texture_format == "exr" else "srgb_texture"
    assert tex["base_color"]["colorspace"] == expected
    if not fits:
        assert tex["specular_color"]["colorspace"] == expected
    assert tex["base_color"]["file"] == f"m_{'BaseColor' if fits else 'Diffuse'}.{texture_format}"
