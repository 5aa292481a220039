"""The reader boundary: whatever goes wrong inside a document is one line naming the user's file.

Parsers (pygltflib, MaterialX, pxr, zipfile, Pillow, imagecodecs) raise their own exception
types on files they cannot make sense of; :func:`reader_errors` turns them into one
:class:`~swatch.errors.SwatchError` naming the file. Documents read from a temporary folder (an
archive's members, a ``.glb``'s embedded images) are named as the user gave them:
:func:`errors_name` rewrites errors and :func:`relabel` the report.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

from swatch.errors import SwatchError
from swatch.readers.report import MaterialReport

FIX_BROKEN = "re-export or re-download it"


@contextlib.contextmanager
def errors_name(tmp: Path, shown: str) -> Iterator[None]:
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
def reader_errors(path: Path, kind: str) -> Iterator[None]:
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
            f"is nested too deeply to be a {kind} file", path=path, fix=FIX_BROKEN
        ) from None
    except Exception as e:
        detail = " ".join(str(e).split())[:120]
        raise SwatchError(
            f"is a broken {kind} file ({type(e).__name__}: {detail})", path=path, fix=FIX_BROKEN
        ) from None


def relabel(report: MaterialReport, tmp: Path, archive: Path) -> None:
    """Point the report at the archive rather than the temporary folder it was read from."""
    report.path = archive
    for m in report.maps:
        if m.file is not None:
            with contextlib.suppress(ValueError):
                m.file = archive / m.file.relative_to(tmp)
