"""Materials the way artists' tools ship them: glTF, MaterialX, USD, zip archives, swatch exports.

:func:`read_material` is what :func:`swatch.materials.load_material_with_report` hands every
input to that is not a plain folder of maps (:func:`handles` says which):

==================================  ==========================================================
input                               reader
==================================  ==========================================================
``.glb``, ``.gltf``                 :mod:`swatch.readers.gltf` (``pygltflib``)
``.mtlx``                           :mod:`swatch.readers.mtlx` (``materialx``)
``.usd``, ``.usda``, ``.usdc``,     :mod:`swatch.readers.usd` (``usd-core``; a ``.usdz`` is
``.usdz``                           extracted first)
``.zip``                            extracted (:mod:`swatch.readers.archive`), then whatever
                                    its material folder holds
a folder with ``export.json``       :mod:`swatch.readers.export_folder` (``swatch export``)
a folder with a document and no     that document (e.g. an extracted Poly Haven glTF download:
colour map                          ``*.gltf`` + ``textures/``)
==================================  ==========================================================

Each reader describes the material as a :class:`~swatch.readers.assemble.MaterialDesc` and
:func:`~swatch.readers.assemble.assemble` builds the same validated :class:`~swatch.maps.Svbrdf`
and :class:`~swatch.materials.MaterialReport` the folder loader does. The optional packages are
imported only when their format is read; without them the error names
``pip install 'swatch[export]'``. Files of other types (``.blend``, ``.sbsar``, ``.fbx`` ...)
give a one-line error saying what to pass instead.

Documents are files other people author, so every reader keeps to three rules: a document
reads only what it contains (:mod:`swatch.readers.containment`); whatever a third-party parser
raises on a broken file becomes one :class:`~swatch.errors.SwatchError` naming the file as the
user gave it (:func:`read_material`, never a temporary path); and archives, layer stacks and
node graphs have bounds a hostile file cannot push past.

This package's ``__init__`` imports nothing from :mod:`swatch.materials` at module level, so
that :mod:`swatch.materials` can import it.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

from swatch.errors import SwatchError
from swatch.readers.containment import archive_root

if TYPE_CHECKING:
    from swatch.maps import Svbrdf
    from swatch.materials import MaterialReport

DOCUMENTS = {
    ".glb": "glTF",
    ".gltf": "glTF",
    ".mtlx": "MaterialX",
    ".usd": "USD",
    ".usda": "USD",
    ".usdc": "USD",
    ".usdz": "USD",
}
ARCHIVES = (".zip",)
EXPORT_MANIFEST = "export.json"
_FIX_BROKEN = "re-export or re-download it"
# Largest document or archive read (a .glb may embed its textures; the archive guard's size).
MAX_DOCUMENT_BYTES = 2 * 1024**3
# Document kinds in the order a folder holding several is read in.
_PREFERENCE = ("glTF", "MaterialX", "USD")
_NOT_READ = {
    ".blend": "a Blender file",
    ".sbsar": "a Substance archive",
    ".sbs": "a Substance Designer graph",
    ".spp": "a Substance Painter project",
    ".fbx": "an FBX scene",
    ".obj": "an OBJ mesh",
    ".mtl": "an OBJ material library",
    ".max": "a 3ds Max scene",
    ".ma": "a Maya scene",
    ".mb": "a Maya scene",
    ".c4d": "a Cinema 4D scene",
    ".rar": "a RAR archive",
    ".7z": "a 7-Zip archive",
    ".tar": "a tar archive",
    ".gz": "a gzip archive",
}


def _image_suffixes() -> tuple[str, ...]:
    from swatch.images import IMAGE_SUFFIXES

    return IMAGE_SUFFIXES


def _has_colour_map(folder: Path) -> bool:
    from swatch.materials import classify

    images = _image_suffixes()
    for p in folder.iterdir():
        if p.is_file() and not p.name.startswith(".") and p.suffix.lower() in images:
            role = classify(p.name)[0]
            if role in ("basecolor", "diffuse"):
                return True
    return False


def find_document(folder: str | Path) -> Path | None:
    """The document a folder holds (glTF first, then MaterialX, then USD), or None."""
    docs = sorted(
        (
            p
            for p in Path(folder).iterdir()
            if p.is_file() and not p.name.startswith(".") and p.suffix.lower() in DOCUMENTS
        ),
        key=lambda p: (_PREFERENCE.index(DOCUMENTS[p.suffix.lower()]), p.name.lower()),
    )
    return docs[0] if docs else None


def handles(path: str | os.PathLike) -> bool:
    """Whether :func:`read_material` (rather than the folder or strip loader) reads ``path``.

    True for documents, archives and any other non-image file (which then gets a clear
    error), for ``swatch export`` folders, and for folders that hold a document but no colour
    map.
    """
    p = Path(path)
    if p.is_file():
        suffix = p.suffix.lower()
        return suffix != "" and suffix not in _image_suffixes()
    if p.is_dir():
        if (p / EXPORT_MANIFEST).is_file():
            return True
        return find_document(p) is not None and not _has_colour_map(p)
    return False


@contextlib.contextmanager
def _errors_name(tmp: Path, shown: str) -> Iterator[None]:
    """Errors about files in a temporary folder name ``shown`` (the archive) instead."""
    try:
        yield
    except SwatchError as e:
        text = str(e)
        prefix = str(tmp)
        if prefix not in text:
            raise
        text = text.replace(prefix + os.sep, shown).replace(prefix, shown.rstrip("/#"))
        raise SwatchError(text) from None


@contextlib.contextmanager
def _reader_errors(path: Path, kind: str) -> Iterator[None]:
    """Whatever a parser raises on a broken ``kind`` file becomes one line naming ``path``.

    pygltflib, MaterialX, pxr, zipfile, Pillow and imagecodecs raise their own exception types
    (or plain ``IndexError``/``KeyError``/``struct.error`` from deep inside) on files they cannot
    make sense of; a user must get the file's name and what to do, never a traceback.
    """
    try:
        yield
    except SwatchError:
        raise
    except MemoryError:
        raise SwatchError(
            f"is too large to read as a {kind} file", path=path, fix="pass a smaller file"
        ) from None
    except RecursionError:
        raise SwatchError(
            f"is nested too deeply to be a {kind} file", path=path, fix=_FIX_BROKEN
        ) from None
    except Exception as e:
        detail = " ".join(str(e).split())[:120]
        raise SwatchError(
            f"is a broken {kind} file ({type(e).__name__}: {detail})", path=path, fix=_FIX_BROKEN
        ) from None


def _relabel(report: MaterialReport, tmp: Path, archive: Path) -> None:
    """Point the report at the archive rather than the temporary folder it was read from."""
    report.path = archive
    for m in report.maps:
        if m.file is not None:
            with contextlib.suppress(ValueError):
                m.file = archive / m.file.relative_to(tmp)


def read_material(
    path: str | os.PathLike, size: int | None = None, normal_convention: str = "auto"
) -> tuple[Svbrdf, MaterialReport]:
    """Read a document, archive or ``swatch export`` folder (see the module docstring).

    Args:
        path: the file or folder.
        size: resample to this many pixels on the long side; None keeps the colour map's size.
        normal_convention: ``"auto"``, ``"gl"`` or ``"dx"`` (see
            :func:`swatch.convention.choose_convention`).

    Returns:
        ``(svbrdf, report)`` as :func:`swatch.materials.load_material_with_report` gives them.

    Raises:
        SwatchError: unknown file types, broken files, missing textures or packages.
    """
    from swatch.convention import check_convention

    p = Path(path)
    normal_convention = check_convention(normal_convention)
    if not p.exists():
        raise SwatchError("no such file or folder", path=p, fix="check the path")
    if p.is_dir():
        if (p / EXPORT_MANIFEST).is_file():
            from swatch.readers.assemble import assemble
            from swatch.readers.export_folder import describe

            with _reader_errors(p / EXPORT_MANIFEST, "swatch export manifest"):
                return assemble(describe(p), size, normal_convention)
        doc = find_document(p)
        if doc is None:
            raise SwatchError(
                "folder holds neither maps nor a glTF/MaterialX/USD document",
                path=p,
                fix="pass the folder with the texture maps",
            )
        svbrdf, report = read_material(doc, size, normal_convention)
        report.choose(f"no colour map in {p.name}: read the document {doc.name}")
        return svbrdf, report
    suffix = p.suffix.lower()
    if (suffix in ARCHIVES or suffix in DOCUMENTS) and p.stat().st_size > MAX_DOCUMENT_BYTES:
        raise SwatchError(
            f"is larger than the {MAX_DOCUMENT_BYTES // 1024**3} GiB a material document may be",
            path=p,
            fix="pass the folder of its textures instead",
        )
    if suffix in ARCHIVES:
        with _reader_errors(p, "zip"):
            return _read_zip(p, size, normal_convention)
    kind = DOCUMENTS.get(suffix)
    if kind is not None:
        with _reader_errors(p, kind):
            return _read_document(p, kind, size, normal_convention)
    what = _NOT_READ.get(suffix, f"a {suffix} file")
    raise SwatchError(
        f"is {what}, which swatch does not read",
        path=p,
        fix="pass a folder of texture maps, a .zip of one, or a .glb/.gltf/.mtlx/.usd* material",
    )


def _read_document(
    p: Path, kind: str, size: int | None, normal_convention: str
) -> tuple[Svbrdf, MaterialReport]:
    from swatch.readers.assemble import assemble

    suffix = p.suffix.lower()
    if kind == "glTF":
        from swatch.readers import gltf

        with (
            tempfile.TemporaryDirectory(prefix="swatch-gltf-") as tmp,
            _errors_name(Path(tmp), f"{p}#"),
            _reader_errors(p, kind),
        ):
            return assemble(gltf.describe(p, tmp), size, normal_convention)
    if kind == "MaterialX":
        from swatch.readers import mtlx

        return assemble(mtlx.describe(p), size, normal_convention)
    from swatch.readers import usd

    if suffix != ".usdz":
        return assemble(usd.describe(p), size, normal_convention)
    from swatch.readers.archive import extract_zip

    with tempfile.TemporaryDirectory(prefix="swatch-usdz-") as tmp:
        with _errors_name(Path(tmp), f"{p}/"), archive_root(tmp), _reader_errors(p, kind):
            names = extract_zip(p, tmp)
            root = usd.root_layer_of_usdz(Path(tmp), names, archive=p)
            svbrdf, report = assemble(usd.describe(root, label=p), size, normal_convention)
        _relabel(report, Path(tmp), p)
        return svbrdf, report


def _read_zip(
    archive: Path, size: int | None, normal_convention: str
) -> tuple[Svbrdf, MaterialReport]:
    from swatch.materials import load_material_with_report
    from swatch.readers.archive import extract_zip, material_root

    with tempfile.TemporaryDirectory(prefix="swatch-zip-") as tmp_name:
        tmp = Path(tmp_name)
        with _errors_name(tmp, f"{archive}/"), archive_root(tmp):
            extract_zip(archive, tmp)
            root = material_root(tmp, archive)
            if not handles(root) and not _has_colour_map(root):
                # e.g. Poly Haven's Blender download: name.blend beside textures/
                subs = [d for d in root.iterdir() if d.is_dir() and _has_colour_map(d)]
                if len(subs) > 1:
                    names = ", ".join(sorted(d.name for d in subs)[:4])
                    raise SwatchError(
                        f"archive holds several materials ({names})",
                        path=archive,
                        fix="extract it and pass one material folder",
                    )
                if subs:
                    root = subs[0]
            svbrdf, report = load_material_with_report(
                root, size=size, normal_convention=normal_convention
            )
        _relabel(report, tmp, archive)
        report.layout = f"{report.layout}, from a zip archive"
        return svbrdf, report
