"""The one rule of every document reader: a document reads only what it contains.

Documents (glTF, MaterialX, USD, ``export.json``) and archives (``.zip``, ``.usdz``) are files
other people author. Every file one refers to — a texture, a buffer, an included document, a
sublayer, an archive member — must resolve inside the document's own folder, or inside the
archive it was extracted from, after ``..``, symbolic links and absolute paths are resolved.
Anything else is refused before any of it is read: a shared document must not make swatch turn
a file of the author's choosing on *your* disk into maps. ``data:`` URIs hold their bytes and
need no check.

:func:`contained` is that check; every reader calls it for every reference, and
:func:`swatch.readers.archive.extract_zip` for every member. :func:`archive_root` widens the
allowed folder to a whole extracted archive while it is read (a ``.gltf`` in a sub-folder of a
zip may use ``../textures/``).
"""

from __future__ import annotations

import contextlib
import contextvars
import os
from collections.abc import Iterator
from pathlib import Path

from swatch.errors import SwatchError, excerpt

__all__ = ["archive_root", "contained", "allowed_folder"]

# The extracted archive being read, if any (a context variable: readers may run in threads).
_ARCHIVE: contextvars.ContextVar[Path | None] = contextvars.ContextVar("archive", default=None)
_FIX = "keep every file the document uses beside it (or inside its archive)"


@contextlib.contextmanager
def archive_root(folder: str | os.PathLike) -> Iterator[None]:
    """While reading an extracted archive, documents in it may refer anywhere inside ``folder``."""
    token = _ARCHIVE.set(Path(os.path.realpath(folder)))
    try:
        yield
    finally:
        _ARCHIVE.reset(token)


def _inside(path: Path, root: Path) -> bool:
    return path == root or path.is_relative_to(root)


def allowed_folder(document: str | os.PathLike) -> Path:
    """The folder ``document``'s references must resolve into (real path, links resolved)."""
    folder = Path(os.path.realpath(Path(document).parent))
    archive = _ARCHIVE.get()
    if archive is not None and _inside(folder, archive):
        return archive
    return folder


def contained(
    ref: str | os.PathLike,
    document: str | os.PathLike,
    *,
    base: str | os.PathLike | None = None,
    what: str = "a file",
    shown: str | None = None,
) -> Path:
    """The file a document's reference names, refused unless it lies inside the document.

    Args:
        ref: the reference as the document writes it (relative or absolute; already
            URL-decoded where the format encodes it).
        document: the document that holds the reference (named by the error).
        base: the folder ``ref`` is relative to; the document's folder by default.
        what: what the reference is, for the error (``"the texture"``, ``"a buffer"``).
        shown: the reference as the error quotes it, where ``ref`` is already a search
            result (MaterialX includes); ``ref`` by default.

    Returns:
        ``ref`` joined to ``base`` (links not resolved, so reports show the document's names).

    Raises:
        SwatchError: ``ref`` is empty, holds a NUL, or resolves outside
            :func:`allowed_folder` — one line naming the document and the reference.
    """
    text = os.fspath(ref)
    document = Path(document)
    if not text or "\x00" in text:
        raise SwatchError(
            f"refers to {what} with an empty or invalid path {excerpt(text)}",
            path=document,
            fix="re-export or re-download it",
        )
    path = Path(text)
    if not path.is_absolute():
        path = Path(base if base is not None else document.parent) / path
    try:
        real = Path(os.path.realpath(path))
    except (OSError, ValueError):  # a link loop, a name the file system cannot hold
        real = None
    root = allowed_folder(document)
    if real is None or not _inside(real, root):
        raise SwatchError(
            f"refers to {what} {excerpt(shown or text)} outside its own folder, which swatch "
            "does not read",
            path=document,
            fix=_FIX,
        )
    return path
