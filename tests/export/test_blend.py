"""The ``.blend`` export (``--format blend``): the saved file is opened again with bpy, its node
tree and colour spaces are checked link by link, and Cycles renders the plane.

Needs ``bpy`` (``pip install 'swatch[blender]'``, Python 3.11); without it these tests skip,
except the one that checks the error message for a missing bpy.
"""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest

from swatch.cli import main
from swatch.errors import SwatchError
from swatch.export import export_material
from swatch.materials import save_material
from swatch.readers import load_material

pytestmark = pytest.mark.usefixtures("single_thread")

SKIP_REASON = (
    "bpy (Blender as a module) is not installed: pip install 'swatch[blender]' (Python 3.11)"
)


@pytest.fixture
def bpy():
    bpy = pytest.importorskip("bpy", reason=SKIP_REASON)
    yield bpy
    bpy.ops.wm.read_factory_settings(use_empty=True)


def _open(bpy, folder):
    """Open ``folder``'s .blend and return (material, its nodes by type, the plane object)."""
    meta = json.loads((folder / "export.json").read_text())
    assert meta["format"] == "blend"
    bpy.ops.wm.open_mainfile(filepath=str(folder / meta["document"]))
    material = bpy.data.materials[meta["name"]]
    return material, bpy.data.objects[meta["name"]]


def _source(socket):
    """The node feeding an input socket (the test fails on an unlinked socket)."""
    assert socket.is_linked, f"{socket.node.name}.{socket.name} is not linked"
    return socket.links[0].from_node


def _image_name(node) -> str:
    assert node.bl_idname == "ShaderNodeTexImage", node.bl_idname
    return node.image.filepath


def _principled(material):
    (bsdf,) = [n for n in material.node_tree.nodes if n.bl_idname == "ShaderNodeBsdfPrincipled"]
    return bsdf


def test_coloured_specular_is_wired_through_ior_and_tint(bpy, tmp_path, coloured_specular):
    out = export_material(coloured_specular, tmp_path / "bl", "blend", name="Wall")
    assert (out / "Wall.blend").is_file()
    assert not list(out.glob("*.blend1")) and not list(out.glob(".*"))
    material, obj = _open(bpy, out)
    assert obj.active_material == material and material.use_fake_user
    bsdf = _principled(material)
    assert _image_name(_source(bsdf.inputs["Base Color"])) == "//Wall_Diffuse.png"
    assert _image_name(_source(bsdf.inputs["Roughness"])) == "//Wall_Roughness.png"
    assert not bsdf.inputs["Metallic"].is_linked
    assert bsdf.inputs["Metallic"].default_value == 0.0
    # F0 = ρs: IOR from the mean of specular.png, Specular Tint = specular / mean.
    ior = _source(bsdf.inputs["IOR"])
    assert (ior.bl_idname, ior.operation) == ("ShaderNodeMath", "DIVIDE")
    tint = _source(bsdf.inputs["Specular Tint"])
    assert (tint.bl_idname, tint.operation) == ("ShaderNodeVectorMath", "DIVIDE")
    assert _image_name(_source(tint.inputs[0])) == "//Wall_Specular.png"
    assert bsdf.inputs["Specular IOR Level"].default_value == pytest.approx(0.5)
    nmap = _source(bsdf.inputs["Normal"])
    assert nmap.bl_idname == "ShaderNodeNormalMap" and nmap.space == "TANGENT"
    assert nmap.uv_map in obj.data.uv_layers
    assert _image_name(_source(nmap.inputs["Color"])) == "//Wall_Normal.png"
    (output,) = [n for n in material.node_tree.nodes if n.bl_idname == "ShaderNodeOutputMaterial"]
    assert _source(output.inputs["Surface"]) == bsdf
    disp = _source(output.inputs["Displacement"])
    assert disp.bl_idname == "ShaderNodeDisplacement"
    assert _image_name(_source(disp.inputs["Height"])) == "//Wall_Height.png"
    assert disp.inputs["Midlevel"].default_value == 0.0
    meta = json.loads((out / "export.json").read_text())
    assert disp.inputs["Scale"].default_value == pytest.approx(meta["height"]["scale_uv"] * 2)
    assert material.displacement_method == "DISPLACEMENT"
    spaces = {img.filepath: img.colorspace_settings.name for img in bpy.data.images}
    assert spaces == {
        "//Wall_Diffuse.png": "sRGB",
        "//Wall_Specular.png": "sRGB",
        "//Wall_Roughness.png": "Non-Color",
        "//Wall_Normal.png": "Non-Color",
        "//Wall_Height.png": "Non-Color",
    }
    for img in bpy.data.images:  # the relative links resolve: the pixels load
        assert tuple(img.size) == (coloured_specular.width, coloured_specular.height)


def test_metal_rough_material_uses_basecolor_and_metallic(bpy, tmp_path, material):
    out = export_material(material, tmp_path / "bl", "blend", height=False, normal="dx")
    mat, obj = _open(bpy, out)
    bsdf = _principled(mat)
    assert _image_name(_source(bsdf.inputs["Base Color"])) == "//material_BaseColor.png"
    assert _image_name(_source(bsdf.inputs["Metallic"])) == "//material_Metallic.png"
    assert not bsdf.inputs["Specular Tint"].is_linked and not bsdf.inputs["IOR"].is_linked
    assert bsdf.inputs["IOR"].default_value == pytest.approx(1.5)
    # DirectX file: green is inverted in the graph before the Normal Map node.
    nmap = _source(bsdf.inputs["Normal"])
    combine = _source(nmap.inputs["Color"])
    assert combine.bl_idname == "ShaderNodeCombineColor"
    flip = _source(combine.inputs["Green"])
    assert (flip.operation, flip.inputs[0].default_value) == ("SUBTRACT", 1.0)
    separate = _source(flip.inputs[1])
    assert _image_name(_source(separate.inputs["Color"])) == "//material_Normal.png"
    (output,) = [n for n in mat.node_tree.nodes if n.bl_idname == "ShaderNodeOutputMaterial"]
    assert not output.inputs["Displacement"].is_linked and not obj.modifiers
    spaces = {img.filepath: img.colorspace_settings.name for img in bpy.data.images}
    assert (
        spaces["//material_BaseColor.png"] == "sRGB"
        and spaces["//material_Metallic.png"] == "Non-Color"
    )
    assert "turned back to OpenGL" in (out / "BLENDER.md").read_text()


@pytest.mark.parametrize(("mode", "method"), [("MASK", "DITHERED"), ("BLEND", "BLENDED")])
def test_opacity_goes_to_alpha(bpy, tmp_path, material, mode, method):
    import torch

    from swatch.readers.vendor import VendorMaps

    x = torch.linspace(0, 1, material.width).expand(1, 1, material.height, -1)
    alpha = (x > 0.5).float() if mode == "MASK" else 0.2 + 0.8 * x
    out = export_material(material, tmp_path / "bl", "blend", vendor=VendorMaps(opacity=alpha))
    assert json.loads((out / "export.json").read_text())["alpha_mode"] == mode
    mat, _ = _open(bpy, out)
    src = _source(_principled(mat).inputs["Alpha"])
    if mode == "MASK":
        assert (src.bl_idname, src.operation) == ("ShaderNodeMath", "GREATER_THAN")
        src = _source(src.inputs[0])
    assert _image_name(src) == "//material_Opacity.png"
    assert src.image.colorspace_settings.name == "Non-Color"
    assert mat.surface_render_method == method


def _render(bpy, png) -> np.ndarray:
    """Render the open file's plane 64×64 (Cycles, CPU, 8 samples) under a sun; RGB in [0, 1]."""
    scene = bpy.context.scene
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    sun.data.energy = 3.0
    sun.rotation_euler = (0.3, 0.2, 0.0)
    camera = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    camera.data.type = "ORTHO"
    camera.data.ortho_scale = 1.4  # inside the plane (2 × 1.5 units): every pixel sees it
    camera.location = (0.0, 0.0, 3.0)
    for o in (sun, camera):
        scene.collection.objects.link(o)
    scene.camera = camera
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = 8
    scene.cycles.use_denoising = False
    scene.render.threads_mode = "FIXED"
    scene.render.threads = 2
    scene.render.resolution_x = scene.render.resolution_y = 64
    scene.render.resolution_percentage = 100
    scene.view_settings.view_transform = "Standard"
    scene.render.image_settings.file_format = "PNG"
    scene.render.filepath = str(png)
    bpy.ops.render.render(write_still=True)
    from PIL import Image

    return np.asarray(Image.open(png).convert("RGB"), dtype=np.float64) / 255


def _assert_textured(img: np.ndarray) -> None:
    """Not blank, not the magenta of missing textures; the diffuse map's red grows with x."""
    assert img.std() > 0.05, f"blank render (std {img.std():.4f})"
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 50
    # A missing texture renders magenta; a plane seen from the back or off camera, the world.
    red_minus_blue = img[..., 0] - img[..., 2]
    left, right = red_minus_blue[:, :20].mean(), red_minus_blue[:, -20:].mean()
    assert right > left + 0.1, (left, right)


def test_cycles_renders_the_textured_plane(bpy, tmp_path, coloured_specular):
    out = export_material(coloured_specular, tmp_path / "bl", "blend")
    _open(bpy, out)
    _assert_textured(_render(bpy, tmp_path / "render.png"))


def test_every_image_reads_one_mapping_node(bpy, tmp_path, coloured_specular):
    out = export_material(coloured_specular, tmp_path / "bl", "blend")
    material, _ = _open(bpy, out)
    images = [n for n in material.node_tree.nodes if n.bl_idname == "ShaderNodeTexImage"]
    assert len(images) == 5  # diffuse, specular, roughness, normal, height
    (mapping,) = {_source(n.inputs["Vector"]) for n in images}
    assert mapping.bl_idname == "ShaderNodeMapping"
    coords = _source(mapping.inputs["Vector"])
    assert coords.bl_idname == "ShaderNodeTexCoord"
    assert mapping.inputs["Vector"].links[0].from_socket.name == "UV"
    assert tuple(mapping.inputs["Scale"].default_value) == (1.0, 1.0, 1.0)


@pytest.mark.parametrize("where", ["relative", "absolute", "parent"])
def test_blend_from_any_output_path_opens_with_its_textures(
    bpy, tmp_path, make_material, monkeypatch, where
):
    """``-o`` relative (the README's form), absolute or through ``..``: the file is reopened
    from another working folder and Cycles renders the textures, not magenta."""
    work = tmp_path / "work"
    work.mkdir()
    src = save_material(make_material(fits=False), tmp_path / "result")
    monkeypatch.chdir(work)
    target = {"relative": "exp_blend", "absolute": str(tmp_path / "abs"), "parent": "../up"}
    assert main(["export", str(src), "--format", "blend", "-o", target[where]]) == 0
    out = (work / target[where]).resolve()
    assert not list(out.parent.glob(".*staging*"))
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    _open(bpy, out)
    for img in bpy.data.images:
        assert img.filepath.startswith("//") and "/" not in img.filepath[2:], img.filepath
        assert tuple(img.size) == (64, 48), img.filepath  # the pixels load
    _assert_textured(_render(bpy, tmp_path / "render.png"))


def test_cli_writes_the_blend_beside_the_textures(bpy, tmp_path, make_material, capsys):
    src = save_material(make_material(h=24, w=32, fits=False), tmp_path / "result")
    out = tmp_path / "out_blend"
    assert main(["export", str(src), "--format", "blend", "-o", str(out), "--name", "Door"]) == 0
    assert "wrote" in capsys.readouterr().out
    names = {p.name for p in out.iterdir()}
    assert {
        "Door.blend",
        "BLENDER.md",
        "export.json",
        "Door_Diffuse.png",
        "Door_Normal.png",
    } <= names
    assert "Door.blend" in (out / "BLENDER.md").read_text()
    back = load_material(out)  # the folder is an exemplar like any export
    assert float((back.diffuse - load_material(src).diffuse).abs().max()) < 0.02


def test_missing_bpy_is_one_clear_error(tmp_path, material, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "bpy", None)  # `import bpy` now fails as if not installed
    with pytest.raises(SwatchError, match=r"bpy.*not installed") as err:
        export_material(material, tmp_path / "bl", "blend")
    assert "swatch[blender]" in str(err.value)
    assert not (tmp_path / "bl").exists()
    src = save_material(material, tmp_path / "result")
    assert main(["export", str(src), "--format", "blend", "-o", str(tmp_path / "o")]) == 2
    err_text = capsys.readouterr().err
    assert err_text.count("\n") == 1 and "pip install 'swatch[blender]'" in err_text


def test_real_world_size_sets_the_plane_and_the_mapping_scale(bpy, tmp_path, coloured_specular):
    out = export_material(coloured_specular, tmp_path / "bl", "blend", size_m=(2.4, 1.2))
    material, obj = _open(bpy, out)
    assert tuple(obj.dimensions)[:2] == pytest.approx((2.4, 1.2))
    (mapping,) = [n for n in material.node_tree.nodes if n.bl_idname == "ShaderNodeMapping"]
    scale = tuple(mapping.inputs["Scale"].default_value)
    assert scale == pytest.approx((1 / 2.4, 1 / 1.2, 1.0))
    # UVs in metres: the size read back from the file is 1 / scale.
    uvs = [tuple(d.uv) for d in obj.data.uv_layers["UVMap"].data]
    assert max(u for u, _ in uvs) == pytest.approx(2.4) and max(v for _, v in uvs) == pytest.approx(
        1.2
    )
    assert json.loads((out / "export.json").read_text())["size_m"] == [2.4, 1.2]
    assert "2.4 × 1.2 m" in (out / "BLENDER.md").read_text()
    _assert_textured(_render(bpy, tmp_path / "render.png"))  # UV × scale = 0–1: still textured
