"""Writing outputs safely: files and folders that appear whole or not at all.

Every writer in swatch goes through this module, so the rules hold everywhere:

* :func:`check_output_path` is the one check of an output location, run before any long
  computation: missing parent folders are created (as ``mkdir -p`` does), a file in the way of
  a folder is refused, an existing output is refused without ``force``, and the folder must be
  writable. An output that is, holds or lies inside one of the command's ``inputs`` is refused
  even with ``force`` (``-e mat -o mat --force`` would replace the user's material with the
  result). With ``replaces="material.json"``, ``force`` replaces only an empty folder or a
  folder swatch wrote (:func:`written_by_swatch`), never an unrelated one.
* :func:`staged_file` / :func:`write_bytes` / :func:`write_image` write a file into a hidden
  temporary file beside it that replaces the target in one step (``os.replace``), so a full
  disk or a Ctrl-C never leaves a half-written file. The file gets mode 0o666 less the user's
  umask, as any file they make would (:func:`tempfile.mkstemp`, and some writers such as
  safetensors, would leave it owner-only).
* :func:`staged_folder` does the same for result folders: everything is written into a hidden
  staging folder beside the target, renamed into place only when complete (with ``force``, the
  old folder is moved aside first and deleted after). An exception anywhere before that leaves
  the target untouched.

OS errors become one-line :class:`~swatch.errors.SwatchError` naming the user's output, never a
hidden temporary path.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import shutil
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING

from swatch.errors import SwatchError

if TYPE_CHECKING:
    import numpy as np
    import torch

__all__ = [
    "check_not_an_input",
    "check_output_path",
    "publish",
    "staged_file",
    "staged_folder",
    "write_bytes",
    "write_image",
    "written_by_swatch",
]

_NOTHING_WRITTEN = "check free space and permissions; nothing was written"


# Marker files by which swatch knows a folder it wrote, and the "format" each one states.
_MARKERS = {"material.json": "swatch-material"}
_MARKER_BYTES = 16 * 1024 * 1024  # a marker is read only to check its "format"


def written_by_swatch(folder: str | os.PathLike, marker: str = "material.json") -> bool:
    """Whether ``folder`` holds the ``marker`` file swatch writes (e.g. a material's sidecar).

    Args:
        folder: an existing folder.
        marker: ``"material.json"``: the folder is a material swatch wrote (its ``format`` is
            ``swatch-material``).
    """
    import json

    if marker not in _MARKERS:
        raise ValueError(f"marker must be one of {sorted(_MARKERS)}, got {marker!r}")
    file = Path(folder) / marker
    try:
        if not file.is_file() or file.stat().st_size > _MARKER_BYTES:
            return False
        doc = json.loads(file.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):  # unreadable or not JSON: not swatch's
        return False
    return isinstance(doc, dict) and doc.get("format") == _MARKERS[marker]


def check_not_an_input(
    output: str | os.PathLike, inputs: Iterable[str | os.PathLike | None]
) -> None:
    """Refuse an output that is, holds or lies inside one of ``inputs`` (``force`` or not).

    Paths are compared after resolving ``..`` and links, so ``-o ./mat/../mat`` or a link to
    the exemplar folder is caught too. None entries (an option not given) are skipped.

    Raises:
        SwatchError: naming the output and the input.
    """
    out = Path(os.path.realpath(output))
    for given in inputs:
        if given is None:
            continue
        inp = Path(os.path.realpath(given))
        if out == inp:
            problem = f"is the input {given}"
        elif out.is_relative_to(inp):
            problem = f"lies inside the input {given}"
        elif inp.is_relative_to(out):
            problem = f"holds the input {given}"
        else:
            continue
        raise SwatchError(
            f"{problem}; writing there could destroy it, so it is refused even with --force",
            path=output,
            fix="choose an output folder apart from the inputs",
        )


def check_output_path(
    path: str | os.PathLike,
    force: bool,
    what: str = "file",
    *,
    inputs: Iterable[str | os.PathLike | None] = (),
    replaces: str | None = None,
) -> Path:
    """Raise :class:`SwatchError` unless ``path`` can be created (or replaced, with ``force``).

    Missing parent folders are created, as ``mkdir -p`` does: a fresh checkout has no ``out/``.

    Args:
        path: the output file or folder.
        force: an existing output may be replaced.
        what: ``"file"`` or ``"folder"``: what ``path`` will be (an existing entry of the other
            kind is refused even with ``force``).
        inputs: the command's input files and folders; an output that is, holds or lies inside
            one is refused even with ``force`` (:func:`check_not_an_input`).
        replaces: for a folder, the marker of what ``force`` may replace (``"material.json"``:
            only an empty folder or one swatch wrote, :func:`written_by_swatch`); None: any.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.
    """
    if what not in ("file", "folder"):
        raise ValueError(f"what must be 'file' or 'folder', got {what!r}")
    path = Path(path)
    check_not_an_input(path, inputs)
    parent = path.parent
    existing = next((p for p in (parent, *parent.parents) if p.exists()), None)
    if existing is not None and not existing.is_dir():
        raise SwatchError(
            f"{existing} is not a folder", path=path, fix="choose an output inside a folder"
        )
    if not parent.exists():
        try:
            parent.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise SwatchError(
                f"cannot create folder {parent} ({e.strerror or e})",
                path=path,
                fix="choose a writable location or fix its permissions",
            ) from None
    if not parent.is_dir():
        raise SwatchError(
            f"{parent} is not a folder", path=path, fix="choose an output inside a folder"
        )
    if path.exists() or path.is_symlink():
        if not force:
            raise SwatchError(
                "already exists",
                path=path,
                fix="pass --force (force=True) to overwrite it, or choose another name",
            )
        if what == "file" and path.is_dir():
            raise SwatchError("is a folder", path=path, fix="choose a file name")
        if what == "folder" and not path.is_dir():
            raise SwatchError("exists and is not a folder", path=path, fix="choose another name")
        if replaces is not None and _holds_anything(path) and not written_by_swatch(path, replaces):
            raise SwatchError(
                f"exists and is not a folder swatch wrote (no swatch {replaces}), so --force "
                "does not replace it",
                path=path,
                fix="choose a new or empty folder",
            )
    if not os.access(parent, os.W_OK | os.X_OK):
        raise SwatchError(
            f"folder {parent} is not writable",
            path=path,
            fix="choose a writable folder or fix its permissions",
        )
    return path


def _holds_anything(folder: Path) -> bool:
    try:
        with os.scandir(folder) as entries:
            return next(entries, None) is not None
    except OSError:
        return True  # unreadable: treat as holding something the user may need


def _umask() -> int:
    """The process umask, read without changing it where the system allows (Linux)."""
    with (
        contextlib.suppress(OSError, ValueError),
        open("/proc/self/status", encoding="ascii") as fh,
    ):
        for line in fh:
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    # Elsewhere: set and restore; briefly the strictest mask, so that a file another thread
    # creates meanwhile is never more open than the user asked for.
    mask = os.umask(0o077)
    os.umask(mask)
    return mask


def _could_not_write(path: Path, what: str, e: OSError) -> SwatchError:
    return SwatchError(
        f"could not write {what}: {e.strerror or e}", path=path, fix=_NOTHING_WRITTEN
    )


@contextlib.contextmanager
def staged_file(
    path: str | os.PathLike, force: bool = False, what: str = "the file"
) -> Iterator[Path]:
    """Yield a temporary path beside ``path`` to write into; on success it replaces ``path``.

    For writers that need a file name of their own (safetensors, ffmpeg). The temporary file
    exists (empty) and keeps ``path``'s suffix; on success it gets mode 0o666 less the umask
    (whatever mode the writer gave it), on any error it is removed and ``path`` is untouched.

    Args:
        path: the output file.
        force: replace an existing file.
        what: how error messages name the output (``"the weights"``).

    Raises:
        SwatchError: the checks of :func:`check_output_path`, or an OS error while writing.

    Example:
        >>> with staged_file("out.txt") as tmp:  # doctest: +SKIP
        ...     tmp.write_text("done")
    """
    path = check_output_path(path, force)
    tmp = path.parent / f".{path.name}.{secrets.token_hex(4)}.tmp{path.suffix}"
    try:
        # Mode 0o666 lets the umask decide the final permissions (mkstemp would give 0600).
        os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
    except OSError as e:
        raise _could_not_write(path, what, e) from None
    try:
        yield tmp
        # Some writers replace the file with one of their own (safetensors makes it 0600).
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except OSError as e:
        raise _could_not_write(path, what, e) from None
    finally:
        tmp.unlink(missing_ok=True)


def write_bytes(path: str | os.PathLike, data: bytes, force: bool = False) -> Path:
    """Write ``data`` to ``path`` atomically (see :func:`staged_file`).

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Example:
        >>> write_bytes("out/scene.glb", b"glTF...")  # doctest: +SKIP
    """
    with staged_file(path, force) as tmp, open(tmp, "wb") as fh:
        fh.write(data)
    return Path(path)


def write_image(
    image: torch.Tensor | np.ndarray, path: str | os.PathLike, force: bool = False, bits: int = 8
) -> Path:
    """Write an *encoded* image (values in [0, 1]) atomically: PNG 8/16-bit, JPEG or TIFF.

    The caller applies :func:`swatch.color.linear_to_srgb` where the file should be sRGB; the
    encoders are those of :func:`swatch.images.encode.encode_image`.

    Args:
        image: ``[C, H, W]`` (or ``[1, C, H, W]``) tensor, or ``H×W[×C]`` numpy array; C ∈ 1..4.
        path: output file; the extension picks the format (.png, .jpg/.jpeg, .tif/.tiff).
        force: replace an existing file.
        bits: 8 or 16 (PNG, TIFF; JPEG is 8-bit only); 32 writes a float TIFF.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        SwatchError: existing output without ``force``, a file in the way or a read-only
            folder, unsupported extension or bit depth, NaN/inf values, or an OS error while
            writing.

    Example:
        >>> write_image(linear_to_srgb(torch.rand(3, 8, 8)), "out.png")  # doctest: +SKIP
    """
    from swatch.images import encode

    path = Path(path)
    fmt = encode.image_format(path, bits)
    with staged_file(path, force, what="the image") as tmp, open(tmp, "wb") as fh:
        encode.encode_image(image, fh, fmt, bits)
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
def staged_folder(
    target: str | os.PathLike, force: bool = False, what: str = "the result"
) -> Iterator[Path]:
    """Yield a fresh path to build a folder at; on success it becomes ``target``.

    The yielded path does not exist yet (so a writer that creates its own folder, such as
    :func:`swatch.materials.save_material`, can write it); it is created empty if the body
    leaves it missing. Its mode comes from the umask like any folder the user makes.

    Args:
        target: the output folder.
        force: replace an existing folder.
        what: how error messages name the output (``"the material"``).

    Example:
        >>> with staged_folder("out") as tmp:  # doctest: +SKIP
        ...     tmp.mkdir()
        ...     (tmp / "a.txt").write_text("done")
    """
    target = check_output_path(target, force, what="folder")
    try:
        root = Path(tempfile.mkdtemp(dir=target.parent, prefix=f".{target.name}.staging-"))
    except OSError as e:
        raise _could_not_write(target, what, e) from None
    staged = root / "result"
    try:
        yield staged
        if not staged.exists():
            staged.mkdir()
        publish(staged, target, force)
    except OSError as e:
        raise _could_not_write(target, what, e) from None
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
