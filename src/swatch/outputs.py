"""Result folders that appear whole or not at all.

A job that takes minutes must never leave a half-written folder or clobber an earlier result:
everything is written into a hidden staging folder beside the target, which is renamed into
place only when complete (with ``force``, the old folder is moved aside first and deleted after).
An exception or Ctrl-C anywhere before that leaves the target untouched.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

from swatch.errors import SwatchError
from swatch.images import check_output_path


def check_output_folder(path: str | Path, force: bool) -> Path:
    """Fail early (before any long computation) if ``path`` cannot be written."""
    path = Path(path)
    check_output_path(path, force, what="folder")
    return path


def publish(staged: Path, target: Path, force: bool) -> Path:
    """Move a finished staging folder to ``target`` (replacing it only with ``force``)."""
    old = None
    if target.exists():
        if not force:
            raise SwatchError("already exists", path=target, fix="pass --force to replace it")
        old = target.with_name(f".{target.name}.old-{os.getpid()}")
        os.replace(target, old)
    try:
        os.replace(staged, target)
    except OSError:
        if old is not None:
            os.replace(old, target)  # put the earlier result back
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    return target


@contextlib.contextmanager
def staged_folder(target: str | Path, force: bool = False) -> Iterator[Path]:
    """Yield a fresh folder to write into; on success it becomes ``target``.

    Example:
        >>> with staged_folder("out") as tmp:  # doctest: +SKIP
        ...     (tmp / "a.txt").write_text("done")
    """
    target = check_output_folder(target, force)
    root = Path(tempfile.mkdtemp(dir=target.parent, prefix=f".{target.name}.staging-"))
    staged = root / "result"
    try:
        yield staged
        if not staged.exists():
            staged.mkdir()
        publish(staged, target, force)
    except OSError as e:
        raise SwatchError(
            f"could not write the result ({e.strerror or e})",
            path=target,
            fix="check free disk space and permissions",
        ) from None
    except SwatchError as e:
        # A writer inside failed (e.g. a full disk): name the user's output, not the hidden
        # staging folder that is about to be deleted.
        text = str(e)
        if str(root) not in text:
            raise
        err = SwatchError(text.replace(str(staged), str(target)).replace(str(root), str(target)))
        err.path, err.fix = target, e.fix
        raise err from None
    finally:
        shutil.rmtree(root, ignore_errors=True)
