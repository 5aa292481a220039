"""Blender (``.blend``) export: the Blender texture set plus a file with the material wired up.

Needs ``bpy``, Blender as a Python module (``pip install 'swatch[blender]'``; bpy 5.0.1 runs on
Python 3.11). ``bpy`` is imported only here and only when a ``.blend`` is written.

The folder holds the same textures, ``BLENDER.md`` and ``export.json`` as the ``blender``
target, and ``<name>.blend`` with:

* a mesh plane ``<name>`` in the XY plane facing +Z (Blender is Z up), 2 units across its longer
  side like Blender's own plane, with UVs from the bottom-left corner (Blender's image origin),
  so the MikkTSpace tangent is +X and the bitangent +Y, as an OpenGL normal map needs; where
  the real-world size is known the plane is that many metres across, its UVs are in metres and
  the Mapping node's scale is 1/size (so the texture keeps its size on any mesh UV-mapped in
  metres);
* a material ``<name>`` (kept with a fake user, so it survives deleting the plane) whose
  Principled BSDF takes *Base Color* (sRGB image), *Roughness* (Non-Color; Blender squares it,
  α = r², as swatch does), *Metallic* (Non-Color) and *Normal* through a Normal Map node
  (tangent space, OpenGL; ``normal="dx"`` files get green inverted in the graph first);
* where the material does not fit metal-rough, F0 = ρs exactly, by the same split as the
  MaterialX export: Base Color = ρd, Metallic = 0, *IOR* = (1 + √s̄)/(1 − √s̄) with s̄ the mean
  of ρs (the IOR whose normal-incidence Fresnel is s̄) and *Specular Tint* = ρs/s̄, computed by
  Math nodes from the specular map; otherwise IOR 1.5, the dielectric F0 = 0.04 of metal-rough;
* an opacity map (where the material has one) into *Alpha*, through a 0.5 threshold for a
  cut-out (``alpha_mode`` ``MASK``), with EEVEE's render method dithered or, for ``BLEND``,
  blended;
* a height map through a Displacement node (Midlevel 0, Scale = the height range times the
  plane's width) into the Material Output's *Displacement*, with the material's displacement
  method set to true displacement (not bump: the normal map already carries the same relief,
  bump would count it twice) and a Simple subdivision modifier (render level 6) to displace.

Images are linked by paths relative to the ``.blend`` (``//<name>_BaseColor.png``), not packed:
the file stays small and the textures stay editable; *File ▸ External Data ▸ Pack Resources* in
Blender makes it self-contained.

Every Image Texture reads its coordinates from one Mapping node (fed by a Texture Coordinate
node's UV), so the texture scale is one value to change.

Building the file replaces bpy's current file (as *File ▸ New* does) and resets it afterwards.
"""

from __future__ import annotations

import contextlib
import importlib.util
import os
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from swatch.errors import SwatchError
from swatch.export.engines import (
    blender_note,
    export_metadata,
    size_note,
    write_blender_textures,
)
from swatch.export.manifest import write_manifest
from swatch.export.prepare import ExportMaps
from swatch.outputs import staged_file, write_bytes

BLENDER_EXTRA = "pip install 'swatch[blender]' (bpy needs Python 3.11)"
# The subdivision modifier's render level under a displaced plane (4^6 = 4096 quads).
DISPLACEMENT_LEVELS = 6
# Keeps the IOR finite and the tint bounded where a texel's specular is black (as in MaterialX).
_MIN_F0 = 1e-4
_UV_MAP = "UVMap"


def require_bpy():
    """Import ``bpy`` or raise a one-line :class:`SwatchError` naming the ``blender`` extra."""
    try:
        import bpy
    except ImportError as e:
        if importlib.util.find_spec("bpy") is None:
            raise SwatchError(
                ".blend files need the Python package 'bpy' (Blender as a module), "
                "which is not installed",
                fix=BLENDER_EXTRA,
            ) from None
        raise SwatchError(
            f"the Python package 'bpy' is installed but cannot be imported ({e})",
            fix=BLENDER_EXTRA,
        ) from None
    return bpy


def blender_colorspace(entry: dict[str, Any]) -> str:
    """The Image Texture colour space for one written texture (a manifest entry).

    Colour maps are sRGB in PNG/JPEG and linear Rec.709 in EXR; data maps are ``Non-Color``.
    """
    if entry["channels"] not in ("basecolor", "diffuse", "specular"):
        return "Non-Color"
    return "sRGB" if entry["colorspace"] == "srgb" else "Linear Rec.709"


def write_blend(
    maps: ExportMaps, folder: Path, fmt: str, bits: int, normal: str = "gl"
) -> list[str]:
    """Write the Blender textures, ``<name>.blend``, ``BLENDER.md`` and ``export.json``.

    Args:
        maps: the prepared maps.
        folder: destination (a staging folder from :func:`~swatch.export.textures.atomic_dir`).
        fmt: texture file type, ``png``, ``jpg`` or ``exr``.
        bits: texture bit depth.
        normal: ``gl`` or ``dx``, the convention of the written normal map.

    Returns:
        The files written, sorted.
    """
    bpy = require_bpy()
    w = write_blender_textures(maps, folder, fmt, bits, normal)
    document = f"{maps.name}.blend"
    bpy.ops.wm.read_factory_settings(use_empty=True)
    try:
        build_scene(bpy, maps, w.entries, folder, normal)
        with staged_file(folder / document, force=True, what="the .blend file") as tmp:
            # Blender writes its own temporary file and renames it; the empty placeholder would
            # otherwise be kept as a "<file>1" backup.
            tmp.unlink()
            with _quiet_stdout():  # Blender prints "Info: Saved as <the hidden temporary name>"
                # The image links are already relative (``//<file>``); remapping them from the
                # unsaved file's base (the working folder) would point them elsewhere.
                bpy.ops.wm.save_as_mainfile(
                    filepath=str(tmp.resolve()), relative_remap=False, compress=True
                )
            if not tmp.is_file():
                raise SwatchError("Blender did not write the .blend file", path=folder / document)
    finally:
        bpy.ops.wm.read_factory_settings(use_empty=True)
    note = (
        blender_note(maps, w.entries, normal)
        + _BLEND_NOTE.format(
            document=document,
            base=w.entries["basecolor"]["file"],
            dx=" The DirectX normal map is turned back to OpenGL there." if normal == "dx" else "",
        )
        + size_note(maps.size_m, "BLENDER.md")
    )
    write_bytes(folder / "BLENDER.md", note.encode(), force=True)
    meta = export_metadata(maps, "blend", normal, document=document)
    write_manifest(folder, meta, w.entries)
    return sorted([document, *(e["file"] for e in w.entries.values())])


_BLEND_NOTE = """
`{document}` has all of this wired up on a plane (Principled BSDF, Normal Map and Displacement
nodes). Its images are linked relative to the file (`//{base}` …): keep the textures
beside it, or pack them into it with *File ▸ External Data ▸ Pack Resources*.{dx}
"""


def build_scene(
    bpy, maps: ExportMaps, entries: dict[str, dict[str, Any]], folder: Path, normal: str = "gl"
):
    """Add the plane and its material to bpy's current (empty) file; returns the object.

    Args:
        bpy: the imported module.
        maps: the prepared maps (size, height range, metal-rough fit).
        entries: the textures written into ``folder`` (manifest entries by key).
        folder: where the textures are, and where the ``.blend`` will be saved.
        normal: the convention of the written normal map.
    """
    hx, hy = maps.plane_half_size()
    mesh = bpy.data.meshes.new(maps.name)
    mesh.from_pydata([(-hx, -hy, 0), (hx, -hy, 0), (hx, hy, 0), (-hx, hy, 0)], [], [(0, 1, 2, 3)])
    uv = mesh.uv_layers.new(name=_UV_MAP)
    # UVs in metres where the real-world size is known (the Mapping node then scales by
    # 1/size), else 0–1 across the plane.
    su, sv = maps.size_m if maps.size_m is not None else (1.0, 1.0)
    for loop, coord in zip(mesh.loops, ((0, 0), (su, 0), (su, sv), (0, sv)), strict=True):
        uv.data[loop.index].uv = coord
    mesh.update()
    obj = bpy.data.objects.new(maps.name, mesh)
    bpy.context.scene.collection.objects.link(obj)

    material = build_material(bpy, maps, entries, folder, normal, width=2 * hx)
    mesh.materials.append(material)
    if "height" in entries:
        sub = obj.modifiers.new("Subdivision", "SUBSURF")
        sub.subdivision_type = "SIMPLE"
        sub.levels = 2
        sub.render_levels = DISPLACEMENT_LEVELS
    return obj


def build_material(
    bpy,
    maps: ExportMaps,
    entries: dict[str, dict[str, Any]],
    folder: Path,
    normal: str = "gl",
    width: float = 2.0,
):
    """The Principled BSDF material of the module docstring; returns the material.

    Args:
        bpy: the imported module.
        maps: the prepared maps.
        entries: the textures written into ``folder`` (manifest entries by key).
        folder: where the textures are.
        normal: the convention of the written normal map.
        width: the width of the object it goes on (the displacement scale is per unit of UV).
    """
    material = bpy.data.materials.new(maps.name)
    material.use_fake_user = True
    if material.node_tree is None:  # Blender < 5 makes node trees only on request
        material.use_nodes = True
    tree = material.node_tree
    nodes, links = tree.nodes, tree.links
    nodes.clear()
    out = nodes.new("ShaderNodeOutputMaterial")
    out.location = (400, 0)
    bsdf = nodes.new("ShaderNodeBsdfPrincipled")
    bsdf.location = (0, 0)
    links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
    extension = "REPEAT" if maps.tileable else "EXTEND"

    coords = nodes.new("ShaderNodeTexCoord")
    coords.location = (-1250, 0)
    mapping = nodes.new("ShaderNodeMapping")
    mapping.name = mapping.label = "Mapping"
    mapping.location = (-1050, 0)
    # One texture per metre-sized UV span of the real-world size (1 where it is unknown): on any
    # mesh with UVs in metres the texture then has its real size.
    su, sv = maps.size_m if maps.size_m is not None else (1.0, 1.0)
    mapping.inputs["Scale"].default_value = (1.0 / su, 1.0 / sv, 1.0)
    links.new(coords.outputs["UV"], mapping.inputs["Vector"])

    def image(key: str, row: int):
        entry = entries[key]
        # An absolute path to load the pixels, then the link relative to the saved file: the
        # textures sit beside the .blend in the same (staging, then final) folder.
        img = bpy.data.images.load(str((folder / entry["file"]).resolve()), check_existing=True)
        img.filepath = f"//{entry['file']}"
        img.colorspace_settings.name = blender_colorspace(entry)
        node = nodes.new("ShaderNodeTexImage")
        node.name = node.label = key
        node.image = img
        node.extension = extension
        node.location = (-700, 300 - 280 * row)
        links.new(mapping.outputs["Vector"], node.inputs["Vector"])
        return node

    def math(op: str, a, b, x: int, y: int, vector: bool = False):
        node = nodes.new("ShaderNodeVectorMath" if vector else "ShaderNodeMath")
        node.operation = op
        node.location = (x, y)
        for i, value in enumerate((a, b)):
            if hasattr(value, "is_linked") or hasattr(value, "links"):
                links.new(value, node.inputs[i])
            else:
                node.inputs[i].default_value = value
        return node.outputs[0]

    links.new(image("roughness", 1).outputs["Color"], bsdf.inputs["Roughness"])
    if maps.fits_metal_rough:
        links.new(image("basecolor", 0).outputs["Color"], bsdf.inputs["Base Color"])
        links.new(image("metallic", 2).outputs["Color"], bsdf.inputs["Metallic"])
        bsdf.inputs["IOR"].default_value = 1.5
    else:
        links.new(image("diffuse", 0).outputs["Color"], bsdf.inputs["Base Color"])
        bsdf.inputs["Metallic"].default_value = 0.0
        spec = image("specular", 2).outputs["Color"]
        mean = math("DOT_PRODUCT", spec, (1 / 3, 1 / 3, 1 / 3), -400, -500, vector=True)
        mean = math("MAXIMUM", mean, _MIN_F0, -250, -500)
        root = math("SQRT", mean, 0.0, -100, -500)
        ior = math(
            "DIVIDE",
            math("ADD", 1.0, root, 50, -450),
            math("SUBTRACT", 1.0, root, 50, -600),
            200,
            -500,
        )
        links.new(ior, bsdf.inputs["IOR"])
        tint = math("DIVIDE", spec, mean, -100, -350, vector=True)
        links.new(tint, bsdf.inputs["Specular Tint"])
    bsdf.inputs["Specular IOR Level"].default_value = 0.5  # 0.5: F0 from the IOR alone

    nrm = image("normal", 3).outputs["Color"]
    if normal == "dx":  # (r, 1 − g, b): undo the DirectX green flip
        split = nodes.new("ShaderNodeSeparateColor")
        split.location = (-400, -800)
        links.new(nrm, split.inputs["Color"])
        join = nodes.new("ShaderNodeCombineColor")
        join.location = (-250, -800)
        links.new(split.outputs["Red"], join.inputs["Red"])
        links.new(math("SUBTRACT", 1.0, split.outputs["Green"], -330, -950), join.inputs["Green"])
        links.new(split.outputs["Blue"], join.inputs["Blue"])
        nrm = join.outputs["Color"]
    nmap = nodes.new("ShaderNodeNormalMap")
    nmap.space = "TANGENT"
    nmap.uv_map = _UV_MAP
    nmap.location = (-200, -650)
    links.new(nrm, nmap.inputs["Color"])
    links.new(nmap.outputs["Normal"], bsdf.inputs["Normal"])

    if "opacity" in entries:
        alpha = image("opacity", 5).outputs["Color"]
        if maps.alpha_mode == "MASK":  # a cut-out at 0.5, as glTF's alphaCutoff
            alpha = math("GREATER_THAN", alpha, 0.5, -400, -1150)
        links.new(alpha, bsdf.inputs["Alpha"])
        _render_method(material, "BLENDED" if maps.alpha_mode == "BLEND" else "DITHERED")

    if "height" in entries:
        disp = nodes.new("ShaderNodeDisplacement")
        disp.location = (200, -400)
        links.new(image("height", 4).outputs["Color"], disp.inputs["Height"])
        disp.inputs["Midlevel"].default_value = 0.0
        disp.inputs["Scale"].default_value = float(maps.height_scale_uv) * width
        links.new(disp.outputs["Displacement"], out.inputs["Displacement"])
        _true_displacement(material)
    return material


@contextlib.contextmanager
def _quiet_stdout() -> Iterator[None]:
    """Send what C code writes to file descriptor 1 to /dev/null for a moment."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 1)
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def _render_method(material, method: str) -> None:
    """EEVEE's transparency: ``DITHERED`` (cut-outs) or ``BLENDED`` (the property of 4.2+)."""
    if hasattr(material, "surface_render_method"):
        material.surface_render_method = method
    else:  # Blender < 4.2
        material.blend_method = "BLEND" if method == "BLENDED" else "HASHED"


def _true_displacement(material) -> None:
    """Displace the surface rather than bump it (the property moved in Blender 4.1)."""
    if hasattr(material, "displacement_method"):
        material.displacement_method = "DISPLACEMENT"
    else:  # Blender < 4.1: a Cycles setting
        material.cycles.displacement_method = "DISPLACEMENT"
