"""Ship-ready materials: glTF, MaterialX, USD/USDZ and engine (Unreal, Unity, HDRP, Blender)
exports, vendor maps passed through or derived ones (height, AO, seamless tiling), a
relightable WebGL viewer and relighting previews.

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

from dataclasses import replace
from pathlib import Path

from swatch.errors import ParameterError
from swatch.export.height import (
    ambient_occlusion,
    height_from_normals,
    is_tileable,
    make_tileable,
    normals_from_height,
    seam_ratio,
)
from swatch.export.prepare import (
    ExportMaps,
    format_sources,
    map_sources,
    prepare_maps,
    safe_name,
)
from swatch.export.textures import atomic_dir, check_texture_format
from swatch.maps import Svbrdf
from swatch.outputs import check_output_path, write_bytes
from swatch.readers.vendor import VendorMaps

FORMATS = ("gltf", "mtlx", "usd", "usdz", "unreal", "unity", "hdrp", "blender")
# ``--format all`` writes every one of FORMATS into OUT/<format>/.
ALL = "all"
# Targets outside FORMATS, and so outside ``all``: each needs an extra of its own. ``blend`` is
# the ``blender`` folder plus a .blend, built with bpy (``swatch[blender]``), which needs NumPy < 2.
OPTIONAL_FORMATS = ("blend",)
DEFAULT_NORMAL = {
    "gltf": "gl",
    "mtlx": "gl",
    "usd": "gl",
    "usdz": "gl",
    "unreal": "dx",
    "unity": "gl",
    "hdrp": "gl",
    "blender": "gl",
    "blend": "gl",
}
# Targets written as one file (or, for .gltf, a few files) rather than a folder.
_FILE_SUFFIXES = {"gltf": (".glb", ".gltf"), "usdz": (".usdz",)}

__all__ = [
    "ALL",
    "DEFAULT_NORMAL",
    "FORMATS",
    "OPTIONAL_FORMATS",
    "ExportMaps",
    "ambient_occlusion",
    "check_export_options",
    "export_all",
    "export_material",
    "export_sources",
    "format_sources",
    "height_from_normals",
    "is_tileable",
    "make_tileable",
    "map_sources",
    "normals_from_height",
    "prepare_maps",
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
    vendor: VendorMaps | None = None,
    size_m: tuple[float, float] | None = None,
    tile_crop: tuple[int, int, int, int] | None = None,
    force: bool = False,
) -> Path:
    """Export one material.

    Args:
        svbrdf: the material (batch 1).
        output: a folder for every format; for ``gltf`` also a ``.glb`` file name (one file) or
            a ``.gltf`` one (the JSON with its ``.bin`` and textures beside it), for ``usdz`` a
            ``.usdz`` file name (a folder gets ``<name>.glb`` / ``<name>.usdz`` inside); for
            ``all`` the folder that gets one ``<format>/`` folder per target.
        fmt: one of :data:`FORMATS` or :data:`OPTIONAL_FORMATS`, or ``all`` (every one of
            :data:`FORMATS`); ``blend`` is the ``blender`` folder plus ``<name>.blend`` with the
            Principled BSDF wired (needs ``bpy``).
        name: material name used in file and node names (files are ``<name>_<Map>.<ext>``).
        normal: ``gl`` or ``dx``; default per format (:data:`DEFAULT_NORMAL`; glTF is always gl).
        texture_format: ``png``, ``jpg`` or ``exr`` (glTF and USDZ: png or jpg).
        bits: 8 or 16 (PNG), 8 (JPEG), 16 or 32 (EXR); default 8, or 16 for EXR.
        tileable: make the material seamless before exporting.
        height: export a height map, the vendor's or derived (not in glTF, which has no slot).
        ao: derive ambient occlusion from the height where the vendor ships none.
        vendor: the material folder's own AO, height and opacity maps
            (:func:`~swatch.readers.vendor.read_vendor_maps`), used instead of derived ones.
        size_m: the material's real-world ``(width, height)`` in metres, written where each
            format has a place for it (``None``: unknown; :mod:`swatch.realsize`).
        tile_crop: ``(x, y, width, height)``: export only that region of the material; with
            ``tileable`` it is made seamless by a minimum-error cut across an overlap
            (:mod:`swatch.export.tiles`) instead of the offset blend.
        force: replace an existing output.

    Returns:
        The written file (``.glb``, ``.gltf``, ``.usdz``) or folder.

    Example:
        >>> import tempfile, pathlib
        >>> m = Svbrdf.constant(1, 16, 16)
        >>> out = export_material(m, pathlib.Path(tempfile.mkdtemp()) / "m.glb", "gltf")
        >>> out.suffix
        '.glb'
    """
    name = safe_name(name)
    if fmt == ALL:
        export_all(
            svbrdf,
            output,
            name=name,
            normal=normal,
            texture_format=texture_format,
            bits=bits,
            tileable=tileable,
            height=height,
            ao=ao,
            vendor=vendor,
            size_m=size_m,
            tile_crop=tile_crop,
            force=force,
        )
        return Path(output)
    fmt, normal, bits, target = check_export_options(
        fmt, output, name=name, normal=normal, texture_format=texture_format, bits=bits, force=force
    )
    maps = prepare_maps(
        svbrdf,
        name,
        tileable=tileable,
        height=height and fmt != "gltf",
        ao=ao,
        vendor=vendor,
        size_m=size_m,
        crop=tile_crop,
    )
    return _write(maps, fmt, target, texture_format, bits, normal, force)


def export_sources(
    fmt: str, vendor: VendorMaps | None, *, height: bool = True, ao: bool = False
) -> dict[str, str]:
    """Where an export's AO, height and opacity come from (:func:`map_sources`); glTF has no
    height slot, so its height is ``none``."""
    return map_sources(vendor, height=height and fmt != "gltf", ao=ao)


def _write(
    maps: ExportMaps, fmt: str, target: Path, texture_format: str, bits: int, normal: str, force
) -> Path:
    """Write prepared maps as one target (options already checked)."""
    if fmt == "gltf":
        from swatch.export.gltf import build_glb, write_gltf

        if target.suffix.lower() == ".gltf":
            write_gltf(
                maps, target, force=force, texture_format=texture_format, bits=bits, normal=normal
            )
            return target
        data = build_glb(maps, texture_format=texture_format, bits=bits, normal=normal)
        return write_bytes(target, data, force=force)
    if fmt == "usdz":
        import tempfile

        from swatch.export.usd import package_usdz, write_usd

        with tempfile.TemporaryDirectory(prefix="swatch-usdz-") as tmp:
            write_usd(maps, Path(tmp), texture_format, bits, normal)
            return package_usdz(Path(tmp) / f"{maps.name}.usda", target, force=force)
    with atomic_dir(target, force=force) as tmp:
        _write_folder(maps, fmt, tmp, texture_format, bits, normal)
    return target


def _write_folder(
    maps: ExportMaps, fmt: str, folder: Path, texture_format: str, bits: int, normal: str
) -> None:
    if fmt == "mtlx":
        from swatch.export.mtlx import write_mtlx

        write_mtlx(maps, folder, texture_format, bits, normal)
    elif fmt == "usd":
        from swatch.export.usd import write_usd

        write_usd(maps, folder, texture_format, bits, normal)
    elif fmt == "blend":
        from swatch.export.blend import write_blend

        write_blend(maps, folder, texture_format, bits, normal)
    else:
        from swatch.export import engines

        writer = {
            "unreal": engines.write_unreal,
            "unity": engines.write_unity,
            "hdrp": engines.write_hdrp,
            "blender": engines.write_blender,
        }
        writer[fmt](maps, folder, texture_format, bits, normal)


def export_all(
    svbrdf: Svbrdf,
    output: str | Path,
    *,
    name: str = "material",
    normal: str | None = None,
    texture_format: str = "png",
    bits: int | None = None,
    tileable: bool = False,
    height: bool = True,
    ao: bool = False,
    vendor: VendorMaps | None = None,
    size_m: tuple[float, float] | None = None,
    tile_crop: tuple[int, int, int, int] | None = None,
    force: bool = False,
) -> dict[str, Path]:
    """Every target of :data:`FORMATS` into ``output/<format>/``, as one atomic folder.

    ``gltf`` and ``usdz`` become ``output/gltf/<name>.glb`` and ``output/usdz/<name>.usdz``;
    the others are the folders :func:`export_material` writes. The maps are prepared once.
    With ``normal`` unset each target uses its own convention.

    Returns:
        ``{format: written file or folder}`` (paths inside ``output``), in :data:`FORMATS` order.

    Raises:
        SwatchError: as :func:`check_export_options` for any one target (``texture_format``
            must suit glTF and USDZ: png or jpg; ``normal="dx"`` cannot apply to glTF).
    """
    name = safe_name(name)
    output = Path(output)
    check_export_options(
        ALL, output, name=name, normal=normal, texture_format=texture_format, bits=bits, force=force
    )
    checked = {}
    for fmt in FORMATS:
        fmt_normal, fmt_bits = _check_options(fmt, normal, texture_format, bits)[1:]
        sub = output / fmt
        target = sub / f"{name}{_FILE_SUFFIXES[fmt][0]}" if fmt in _FILE_SUFFIXES else sub
        checked[fmt] = (fmt, fmt_normal, fmt_bits, target)
    maps = prepare_maps(
        svbrdf,
        name,
        tileable=tileable,
        height=height,
        ao=ao,
        vendor=vendor,
        size_m=size_m,
        crop=tile_crop,
    )
    written: dict[str, Path] = {}
    with atomic_dir(output, force=force) as tmp:
        for fmt, (_, fmt_normal, fmt_bits, target) in checked.items():
            staged = tmp / target.relative_to(output)
            staged.parent.mkdir(parents=True, exist_ok=True)
            if fmt in _FILE_SUFFIXES:
                glb_maps = maps
                if fmt == "gltf" and maps.height is not None:
                    glb_maps = replace(maps, height=None)
                _write(glb_maps, fmt, staged, texture_format, fmt_bits, fmt_normal, False)
            else:
                staged.mkdir()
                _write_folder(maps, fmt, staged, texture_format, fmt_bits, fmt_normal)
            written[fmt] = target
        from swatch.export.manifest import write_manifest

        write_manifest(
            tmp,
            {
                "format": ALL,
                "name": name,
                "targets": {f: str(p.relative_to(output)) for f, p in written.items()},
            },
            {},
        )
    return written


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
        folder that will be written (for ``all``: the folder, and ``normal`` is ``""``: each
        target's own).

    Raises:
        SwatchError: unknown format or convention, a bit depth the texture format cannot
            store, a missing optional package, or an existing output without ``force``.
    """
    output = Path(output)
    if fmt == ALL:
        if output.suffix.lower() in _DOCUMENT_SUFFIXES:
            raise ParameterError(
                "output",
                f"must be a folder for fmt='all' (one folder per target), got {output}",
            )
        for each in FORMATS:
            _, _, bits_used = _check_options(each, normal, texture_format, bits)
        check_output_path(output, force, what="folder")
        return fmt, normal or "", bits_used, output
    fmt, normal, bits = _check_options(fmt, normal, texture_format, bits)
    if fmt in _FILE_SUFFIXES:
        suffixes = _FILE_SUFFIXES[fmt]
        suffix = output.suffix.lower()
        if suffix in _DOCUMENT_SUFFIXES and suffix not in suffixes:
            raise ParameterError(
                "output",
                f"must be a {' or '.join(suffixes)} file or a folder for {fmt}, got {output}",
            )
        target = output if suffix in suffixes else output / f"{name}{suffixes[0]}"
        check_output_path(target, force)
        return fmt, normal, bits, target
    if output.suffix.lower() in _DOCUMENT_SUFFIXES:
        raise ParameterError(
            "output",
            f"must be a folder: {fmt} exports are folders (textures beside the document), "
            f"got {output}",
        )
    check_output_path(output, force, what="folder")
    return fmt, normal, bits, output


def _check_options(
    fmt: str, normal: str | None, texture_format: str, bits: int | None
) -> tuple[str, str, int]:
    """The checks of :func:`check_export_options` that do not depend on the output path."""
    from swatch.extras import require

    if fmt not in FORMATS and fmt not in OPTIONAL_FORMATS:
        raise ParameterError(
            "fmt",
            f"names an unknown export format {fmt!r}",
            fix=f"use one of {', '.join(FORMATS + OPTIONAL_FORMATS)} or {ALL}",
        )
    normal = normal or DEFAULT_NORMAL[fmt]
    if normal not in ("gl", "dx"):
        raise ParameterError(
            "normal", f"names an unknown normal convention {normal!r}", fix="use gl or dx"
        )
    if bits is None:
        bits = 16 if texture_format == "exr" else 8
    check_texture_format(texture_format, bits)
    package = {"gltf": "pygltflib", "mtlx": "MaterialX", "usd": "pxr", "usdz": "pxr"}
    if fmt in package:
        what = {"gltf": "glTF", "mtlx": "MaterialX", "usd": "USD", "usdz": "USDZ"}[fmt]
        require(package[fmt], "export", f"{what} export")
    elif fmt == "blend":
        from swatch.export.blend import require_bpy

        require_bpy()
    if fmt in _FILE_SUFFIXES:
        what = {"gltf": "glTF", "usdz": "USDZ"}[fmt]
        if texture_format not in ("png", "jpg"):
            raise ParameterError(
                "texture_format",
                f"{texture_format!r} cannot be stored in {what} (PNG or JPEG textures only)",
                fix="use texture_format=png or texture_format=jpg",
            )
        if normal != "gl":
            raise ParameterError(
                "normal",
                f"'dx' cannot apply to {what}, which defines normal maps as OpenGL-style "
                "(green up)",
                fix="leave normal unset or use normal=gl",
            )
    return fmt, normal, bits


_DOCUMENT_SUFFIXES = (".glb", ".gltf", ".mtlx", ".usda", ".usd", ".usdz", ".blend")
