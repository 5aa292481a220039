"""The front door: every material input swatch reads, and which reader reads it.

:data:`READERS` is a tuple of :class:`Reader`, each saying whether it handles a path; the first
that does reads it. :func:`load_material`, :func:`load_exemplars` and their ``_with_report``
forms are the entry points (``swatch info`` prints the report):

==================================  ==========================================================
input                               reader
==================================  ==========================================================
a folder with ``export.json``       :mod:`swatch.readers.export_folder` (``swatch export``)
a folder with a document and no     that document (e.g. an extracted Poly Haven glTF download:
colour map                          ``*.gltf`` + ``textures/``)
``.zip``                            extracted (:mod:`swatch.readers.archive`), then whatever
                                    its material folder holds
``.glb``, ``.gltf``                 :mod:`swatch.readers.gltf` (``pygltflib``)
``.mtlx``                           :mod:`swatch.readers.mtlx` (``materialx``)
``.usd``, ``.usda``, ``.usdc``,     :mod:`swatch.readers.usd` (``usd-core``; a ``.usdz`` is
``.usdz``                           extracted first)
any other non-image file            a one-line error saying what to pass instead (``.blend``,
                                    ``.sbsar``, ``.fbx`` ...)
any other folder                    :mod:`swatch.readers.folder` (vendor layouts, by
                                    file-name rules: :mod:`swatch.readers.names`)
any other file                      :mod:`swatch.readers.strip` (K exemplars; only
                                    :func:`load_exemplars` takes it)
==================================  ==========================================================

Every reader gives validated batch-1 :class:`~swatch.maps.Svbrdf` (float32, linear, unit OpenGL
normals) and a :class:`~swatch.readers.report.MaterialReport`. Document readers describe the
material as a :class:`~swatch.readers.assemble.MaterialDesc` and
:func:`~swatch.readers.assemble.assemble` builds it. The optional packages are imported only
when their format is read (:func:`swatch.extras.require`).

Documents are files other people author, so every reader keeps to three rules: a document
reads only what it contains (:mod:`swatch.readers.containment`); whatever a third-party parser
raises on a broken file becomes one :class:`~swatch.errors.SwatchError` naming the file as the
user gave it (:mod:`swatch.readers.boundary`, never a temporary path); and archives, layer
stacks and node graphs have bounds a hostile file cannot push past.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from swatch.convention import check_convention
from swatch.errors import SwatchError
from swatch.images.decode import IMAGE_SUFFIXES
from swatch.maps import Svbrdf
from swatch.readers import archive, export_folder, folder, gltf, mtlx, strip, usd
from swatch.readers.boundary import errors_name, reader_errors, relabel
from swatch.readers.containment import archive_root
from swatch.readers.names import MANIFEST_NAME, classify
from swatch.readers.report import MaterialReport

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

Read = Callable[[Path, int | None, str], tuple[list[Svbrdf], MaterialReport]]


@dataclass(frozen=True)
class Reader:
    """One kind of material input.

    Attributes:
        name: what the input is (``glTF``, ``material folder`` ...).
        handles: whether an existing path is this kind of input.
        read: ``(path, size, normal_convention)`` → ``(materials, report)``; ``size`` and
            ``normal_convention`` as in :func:`load_material_with_report`.
        several: whether the input holds several exemplars (a strip) rather than one material.
    """

    name: str
    handles: Callable[[Path], bool]
    read: Read
    several: bool = False


def _has_colour_map(path: Path) -> bool:
    for p in path.iterdir():
        if p.is_file() and not p.name.startswith(".") and p.suffix.lower() in IMAGE_SUFFIXES:
            role = classify(p.name)[0]
            if role in ("basecolor", "diffuse"):
                return True
    return False


def find_document(path: str | Path) -> Path | None:
    """The document a folder holds (glTF first, then MaterialX, then USD), or None."""
    docs = sorted(
        (
            p
            for p in Path(path).iterdir()
            if p.is_file() and not p.name.startswith(".") and p.suffix.lower() in DOCUMENTS
        ),
        key=lambda p: (_PREFERENCE.index(DOCUMENTS[p.suffix.lower()]), p.name.lower()),
    )
    return docs[0] if docs else None


def _one(read: Callable[[Path, int | None, str], tuple[Svbrdf, MaterialReport]]) -> Read:
    """A reader of one material as a :data:`Read`."""

    def read_one(p: Path, size: int | None, normal_convention: str):
        svbrdf, report = read(p, size, normal_convention)
        return [svbrdf], report

    return read_one


def _document(kind: str, read: Callable[[Path, int | None, str], tuple[Svbrdf, MaterialReport]]):
    """A document or archive reader: files over :data:`MAX_DOCUMENT_BYTES` are refused unread,
    and whatever its parser raises names the file."""

    def read_capped(p: Path, size: int | None, normal_convention: str):
        if p.stat().st_size > MAX_DOCUMENT_BYTES:
            raise SwatchError(
                f"is larger than the {MAX_DOCUMENT_BYTES // 1024**3} GiB a material document "
                "may be",
                path=p,
                fix="pass the folder of its textures instead",
            )
        with reader_errors(p, kind):
            svbrdf, report = read(p, size, normal_convention)
        return [svbrdf], report

    return read_capped


def _suffix(*suffixes: str) -> Callable[[Path], bool]:
    return lambda p: p.is_file() and p.suffix.lower() in suffixes


def _is_document_folder(p: Path) -> bool:
    return p.is_dir() and find_document(p) is not None and not _has_colour_map(p)


def _read_document_folder(p: Path, size: int | None, normal_convention: str):
    doc = find_document(p)
    assert doc is not None
    materials, report = reader_for(doc).read(doc, size, normal_convention)
    report.choose(f"no colour map in {p.name}: read the document {doc.name}")
    return materials[0], report


def _read_zip(path: Path, size: int | None, normal_convention: str):
    """The material folder inside a zip archive, read by whichever reader handles it."""
    with tempfile.TemporaryDirectory(prefix="swatch-zip-") as tmp_name:
        tmp = Path(tmp_name)
        with errors_name(tmp, f"{path}/"), archive_root(tmp):
            archive.extract_zip(path, tmp)
            root = archive.material_root(tmp, path)
            if reader_for(root) is FOLDER_READER and not _has_colour_map(root):
                # e.g. Poly Haven's Blender download: name.blend beside textures/
                subs = [d for d in root.iterdir() if d.is_dir() and _has_colour_map(d)]
                if len(subs) > 1:
                    names = ", ".join(sorted(d.name for d in subs)[:4])
                    raise SwatchError(
                        f"archive holds several materials ({names})",
                        path=path,
                        fix="extract it and pass one material folder",
                    )
                if subs:
                    root = subs[0]
            svbrdf, report = load_material_with_report(
                root, size=size, normal_convention=normal_convention
            )
        relabel(report, tmp, path)
        report.layout = f"{report.layout}, from a zip archive"
        return svbrdf, report


def _is_other_file(p: Path) -> bool:
    suffix = p.suffix.lower()
    return p.is_file() and suffix != "" and suffix not in IMAGE_SUFFIXES


def _refuse(p: Path, size: int | None, normal_convention: str):
    suffix = p.suffix.lower()
    what = _NOT_READ.get(suffix, f"a {suffix} file")
    raise SwatchError(
        f"is {what}, which swatch does not read",
        path=p,
        fix="pass a folder of texture maps, a .zip of one, or a .glb/.gltf/.mtlx/.usd* material",
    )


FOLDER_READER = Reader("material folder", Path.is_dir, _one(folder.read))
STRIP_READER = Reader("Deschaintre strip", lambda p: not p.is_dir(), strip.read, several=True)

READERS: tuple[Reader, ...] = (
    Reader(
        "swatch export folder",
        lambda p: p.is_dir() and (p / MANIFEST_NAME).is_file(),
        _one(export_folder.read),
    ),
    Reader("folder of a document", _is_document_folder, _one(_read_document_folder)),
    Reader("zip archive", _suffix(*ARCHIVES), _document("zip", _read_zip)),
    Reader("glTF", _suffix(".glb", ".gltf"), _document("glTF", gltf.read)),
    Reader("MaterialX", _suffix(".mtlx"), _document("MaterialX", mtlx.read)),
    Reader("USD", _suffix(".usd", ".usda", ".usdc", ".usdz"), _document("USD", usd.read)),
    Reader("file of another kind", _is_other_file, _refuse),
    FOLDER_READER,
    STRIP_READER,
)


def reader_for(path: str | os.PathLike) -> Reader:
    """The first of :data:`READERS` that handles ``path`` (which must exist)."""
    p = Path(path)
    return next(r for r in READERS if r.handles(p))


def load_material_with_report(
    path: str | os.PathLike, size: int | None = None, normal_convention: str = "auto"
) -> tuple[Svbrdf, MaterialReport]:
    """Read one material: a folder of maps (any layout), a document, an archive or an export.

    Args:
        path: the folder holding the maps, or one of the inputs in the module docstring.
        size: resample to this many pixels on the long side (aspect kept); None keeps the
            colour map's size.
        normal_convention: ``"auto"`` (file name, document or sidecar, else measured from the
            map), ``"gl"`` or ``"dx"`` to override.

    Returns:
        ``(svbrdf, report)``: a validated batch-1 float32 :class:`Svbrdf` and what was read.

    Raises:
        SwatchError: missing path, a strip or other file that is no material, no colour map,
            two candidate files for one map, unreadable or broken files, missing packages.

    Example:
        >>> m, r = load_material_with_report("Bricks102_1K-JPG", size=256)  # doctest: +SKIP
        >>> r.map("normal").file.name  # doctest: +SKIP
        'Bricks102_1K-JPG_NormalGL.jpg'
    """
    p = Path(path)
    normal_convention = check_convention(normal_convention)
    if not p.exists():
        raise SwatchError("no such material folder", path=p, fix="check the path")
    reader = reader_for(p)
    if reader.several:
        raise SwatchError(
            "is a file, not a material folder",
            path=p,
            fix="pass the folder that holds the maps (Deschaintre strip files are read as exemplars)",
        )
    materials, report = reader.read(p, size, normal_convention)
    return materials[0], report


def load_material(
    path: str | os.PathLike, size: int | None = None, normal_convention: str = "auto"
) -> Svbrdf:
    """Read one material into a validated batch-1 :class:`Svbrdf`.

    See :func:`load_material_with_report`.

    Example:
        >>> load_material("Bricks102_1K-JPG", size=256).normal.shape  # doctest: +SKIP
        torch.Size([1, 3, 128, 256])
    """
    return load_material_with_report(path, size=size, normal_convention=normal_convention)[0]


def load_exemplars_with_report(
    path: str | os.PathLike, size: int | None = None, normal_convention: str = "auto"
) -> tuple[list[Svbrdf], MaterialReport]:
    """A material (folder, document or archive: → one material) or a strip file (→ K).

    ``normal_convention`` (``"auto"``, ``"gl"``, ``"dx"``) applies to materials; a strip's
    normals are OpenGL by its format.
    """
    p = Path(path)
    normal_convention = check_convention(normal_convention)
    if not p.exists():
        raise SwatchError("no such exemplar folder or file", path=p, fix="check the path")
    return reader_for(p).read(p, size, normal_convention)


def load_exemplars(
    path: str | os.PathLike, size: int | None = None, normal_convention: str = "auto"
) -> list[Svbrdf]:
    """A material (folder, document, archive: → one) or a Deschaintre strip file (→ K).

    Example:
        >>> len(load_exemplars("crane1_example.png"))  # doctest: +SKIP
        2
    """
    return load_exemplars_with_report(path, size=size, normal_convention=normal_convention)[0]
