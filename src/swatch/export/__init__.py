"""Ship-ready materials: glTF, MaterialX, USD and engine exports, derived maps (height, AO,
seamless tiling), a relightable WebGL viewer and relighting previews.

One entry point per job, each a thin layer over pure functions:

* :func:`export_material` — ``swatch export``;
* :func:`swatch.export.viewer.write_viewer` — ``swatch view``;
* :func:`swatch.export.previews.write_animation` and :func:`~swatch.export.previews.write_contact_sheet`
  — ``swatch preview``.

The heavy dependencies (``materialx``, ``usd-core``, ``pygltflib``; ``bpy`` for ``.blend``) are
imported only when a format needs them; without them the export raises a
:class:`~swatch.errors.SwatchError` telling the user to ``pip install 'swatch[export]'`` (or
``'swatch[blender]'``).
"""

from __future__ import annotations

from pathlib import Path

from swatch.errors import SwatchError
from swatch.export.height import (
    ambient_occlusion,
    height_from_normals,
    is_tileable,
    make_tileable,
    normals_from_height,
    seam_ratio,
)
from swatch.export.manifest import read_export
from swatch.export.prepare import ExportMaps, prepare_maps, safe_name
from swatch.export.textures import atomic_dir, check_texture_format
from swatch.maps import Svbrdf
from swatch.outputs import check_output_path, write_bytes

FORMATS = ("gltf", "mtlx", "usd", "unreal", "unity", "blender", "blend")
DEFAULT_NORMAL = {
    "gltf": "gl",
    "mtlx": "gl",
    "usd": "gl",
    "unreal": "dx",
    "unity": "gl",
    "blender": "gl",
    "blend": "gl",
}

__all__ = [
    "DEFAULT_NORMAL",
    "FORMATS",
    "ExportMaps",
    "ambient_occlusion",
    "check_export_options",
    "export_material",
    "height_from_normals",
    "is_tileable",
    "make_tileable",
    "normals_from_height",
    "prepare_maps",
    "read_export",
    "seam_ratio",
]


def export_material(
    svbrdf: Svbrdf,
    output: str | Path,
    fmt: str,
    *,
    name: str = "material",
    normal: str | None = None,
    texture_format: str = "png",
    bits: int | None = None,
    tileable: bool = False,
    height: bool = True,
    ao: bool = False,
    force: bool = False,
) -> Path:
    """Export one material.

    Args:
        svbrdf: the material (batch 1).
        output: a folder for every format; for ``gltf`` also a ``.glb`` file name (a folder
            gets ``<name>.glb`` inside).
        fmt: one of :data:`FORMATS`; ``blend`` is the ``blender`` texture set plus a
            ``<name>.blend`` with the Principled BSDF wired (needs ``bpy``).
        name: material name used in file and node names.
        normal: ``gl`` or ``dx``; default per format (:data:`DEFAULT_NORMAL`; glTF is always gl).
        texture_format: ``png``, ``jpg`` or ``exr`` (glTF: png or jpg).
        bits: 8 or 16 (PNG), 8 (JPEG), 16 or 32 (EXR); default 8, or 16 for EXR.
        tileable: make the material seamless before exporting.
        height: derive and export a height map (not embedded in glTF, which has no slot for it).
        ao: derive and export ambient occlusion from the height.
        force: replace an existing output.

    Returns:
        The written file (``.glb``) or folder.

    Example:
        >>> import tempfile, pathlib
        >>> m = Svbrdf.constant(1, 16, 16)
        >>> out = export_material(m, pathlib.Path(tempfile.mkdtemp()) / "m.glb", "gltf")
        >>> out.suffix
        '.glb'
    """
    name = safe_name(name)
    fmt, normal, bits, target = check_export_options(
        fmt, output, name=name, normal=normal, texture_format=texture_format, bits=bits, force=force
    )
    if fmt == "gltf":
        from swatch.export.gltf import build_glb

        maps = prepare_maps(svbrdf, name, tileable=tileable, height=False, ao=ao)
        data = build_glb(maps, texture_format=texture_format, bits=bits, normal=normal)
        return write_bytes(target, data, force=force)
    maps = prepare_maps(svbrdf, name, tileable=tileable, height=height, ao=ao)
    with atomic_dir(target, force=force) as tmp:
        if fmt == "mtlx":
            from swatch.export.mtlx import write_mtlx

            write_mtlx(maps, tmp, texture_format, bits, normal)
        elif fmt == "usd":
            from swatch.export.usd import write_usd

            write_usd(maps, tmp, texture_format, bits, normal)
        elif fmt == "blend":
            from swatch.export.blend import write_blend

            write_blend(maps, tmp, texture_format, bits, normal)
        else:
            from swatch.export import engines

            writer = {
                "unreal": engines.write_unreal,
                "unity": engines.write_unity,
                "blender": engines.write_blender,
            }
            writer[fmt](maps, tmp, texture_format, bits, normal)
    return target


def check_export_options(
    fmt: str,
    output: str | Path,
    *,
    name: str = "material",
    normal: str | None = None,
    texture_format: str = "png",
    bits: int | None = None,
    force: bool = False,
) -> tuple[str, str, int, Path]:
    """Check the options of :func:`export_material` before any work is done.

    Returns:
        ``(fmt, normal, bits, target)`` with the defaults filled in; ``target`` is the file or
        folder that will be written.

    Raises:
        SwatchError: unknown format or convention, a bit depth the texture format cannot
            store, a missing optional package, or an existing output without ``force``.
    """
    from swatch.export.textures import require

    if fmt not in FORMATS:
        raise SwatchError(f"unknown export format {fmt!r}", fix=f"use one of {', '.join(FORMATS)}")
    normal = normal or DEFAULT_NORMAL[fmt]
    if normal not in ("gl", "dx"):
        raise SwatchError(f"unknown normal convention {normal!r}", fix="use --normal gl or dx")
    if bits is None:
        bits = 16 if texture_format == "exr" else 8
    check_texture_format(texture_format, bits)
    output = Path(output)
    if fmt == "gltf":
        require("pygltflib", "glTF export")
        if texture_format not in ("png", "jpg"):
            raise SwatchError(
                f"glTF cannot embed {texture_format} textures",
                fix="use --texture-format png or jpg for glTF",
            )
        if normal != "gl":
            raise SwatchError(
                "glTF defines normal maps as OpenGL-style (green up)",
                fix="drop --normal dx for glTF",
            )
        target = output if output.suffix.lower() == ".glb" else output / f"{name}.glb"
        check_output_path(target, force)
        return fmt, normal, bits, target
    if output.suffix.lower() in (".glb", ".mtlx", ".usda", ".usd", ".usdz", ".blend"):
        raise SwatchError(
            f"{fmt} exports are folders (textures beside the document)",
            path=output,
            fix="give -o a folder name",
        )
    if fmt == "mtlx":
        require("MaterialX", "MaterialX export")
    elif fmt == "usd":
        require("pxr", "USD export")
    elif fmt == "blend":
        from swatch.export.blend import require_bpy

        require_bpy()
    check_output_path(output, force, what="folder")
    return fmt, normal, bits, output
