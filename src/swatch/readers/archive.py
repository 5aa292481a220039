"""Zip archives of materials (ambientCG and Poly Haven downloads, ``.usdz``), extracted safely.

:func:`extract_zip` refuses what could escape or exhaust the temporary folder: absolute member
paths, ``..`` components, drive letters and backslashes, links; more than :data:`MAX_MEMBERS`
members; more than :data:`MAX_TOTAL_BYTES` uncompressed in all (counted while extracting, not
taken from the headers, which a zip bomb can fake); a member that inflates more than
:data:`MAX_RATIO` times its compressed size. Every member's path must resolve inside the
destination (:func:`swatch.readers.containment.contained`, the rule every document reader
keeps). Encrypted, broken and over-long members are one-line errors naming the archive, never
the temporary folder. macOS resource forks (``__MACOSX/``) and hidden files are skipped.

:func:`material_root` then finds the folder that holds the material: it descends through
folders that only wrap one folder (``Bricks102_1K-JPG/``), as every vendor layout does.
"""

from __future__ import annotations

import stat
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from swatch.errors import SwatchError, excerpt
from swatch.readers.containment import contained

MAX_TOTAL_BYTES = 2 * 1024**3  # 2 GiB uncompressed
MAX_MEMBERS = 10_000
# Deflate reaches about 1000:1 on constant data; textures compress far less. A member past this
# ratio (beyond its first megabyte) is a zip bomb.
MAX_RATIO = 1100
_CHUNK = 1 << 20
_FIX_BROKEN = "re-download it"


@dataclass
class ArchiveLimits:
    """Guards of :func:`extract_zip`.

    Attributes:
        max_total_bytes: uncompressed bytes of all members together.
        max_members: number of members (files and folders).
        max_ratio: uncompressed / compressed size of one member (past its first MiB).
    """

    max_total_bytes: int = MAX_TOTAL_BYTES
    max_members: int = MAX_MEMBERS
    max_ratio: float = MAX_RATIO


def _skipped(name: str) -> bool:
    parts = PurePosixPath(name).parts
    return bool(parts) and (parts[0] == "__MACOSX" or any(p.startswith(".") for p in parts))


def _check_member(info: zipfile.ZipInfo, archive: Path, dest: Path) -> PurePosixPath:
    name = info.filename
    path = PurePosixPath(name)
    unsafe = (
        name.startswith(("/", "\\"))
        or "\\" in name
        or (len(name) > 1 and name[1] == ":")
        or ".." in path.parts
        or "\x00" in name
    )
    if not unsafe:
        try:  # the rule of every document reader, on the joined path (links resolved)
            contained(dest.joinpath(*path.parts), dest / "member", what="a member")
        except SwatchError:
            unsafe = True
    if unsafe:
        raise SwatchError(
            f"archive member {excerpt(name)} has an unsafe path (absolute or with ..)",
            path=archive,
            fix="extract it yourself and pass the folder",
        )
    return path


def _broken(archive: Path, name: str, e: BaseException) -> SwatchError:
    if isinstance(e, RuntimeError) and "encrypt" in str(e).lower():
        return SwatchError(
            f"archive member {excerpt(name)} is encrypted",
            path=archive,
            fix="extract it with its password and pass the folder",
        )
    if isinstance(e, OSError) and e.errno is not None and e.strerror:
        # e.g. a member name longer than the file system allows; the text would show the
        # temporary folder, so only the reason is kept.
        return SwatchError(
            f"archive member {excerpt(name)} cannot be extracted ({e.strerror})",
            path=archive,
            fix="extract it yourself and pass the material folder",
        )
    detail = " ".join(str(e).split())[:120]
    return SwatchError(
        f"archive member {excerpt(name)} is broken ({type(e).__name__}: {detail})",
        path=archive,
        fix=_FIX_BROKEN,
    )


def extract_zip(
    archive: str | Path, dest: str | Path, limits: ArchiveLimits | None = None
) -> list[str]:
    """Extract a zip archive into ``dest`` under the guards above.

    Args:
        archive: the ``.zip`` (or ``.usdz``) file.
        dest: an existing, empty folder.
        limits: member-count and size limits (defaults: :class:`ArchiveLimits`).

    Returns:
        The extracted files' member names, in archive order.

    Raises:
        SwatchError: not a zip file, a broken member, an unsafe path, too many members or too
            many bytes.
    """
    archive, dest = Path(archive), Path(dest)
    lim = limits or ArchiveLimits()
    try:
        zf = zipfile.ZipFile(archive)
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, ValueError, EOFError) as e:
        raise SwatchError(
            f"is not a readable zip archive ({e})", path=archive, fix=_FIX_BROKEN
        ) from None
    names: list[str] = []
    with zf:
        infos = zf.infolist()
        if len(infos) > lim.max_members:
            raise SwatchError(
                f"archive has {len(infos)} members, more than the {lim.max_members} allowed",
                path=archive,
                fix="extract it yourself and pass the material folder",
            )
        declared = sum(i.file_size for i in infos)
        if declared > lim.max_total_bytes:
            raise SwatchError(
                f"archive unpacks to {declared / 1024**3:.1f} GiB, more than the "
                f"{lim.max_total_bytes / 1024**3:.1f} GiB allowed",
                path=archive,
                fix="extract it yourself and pass the material folder",
            )
        total = 0
        for info in infos:
            rel = _check_member(info, archive, dest)
            if info.is_dir() or _skipped(info.filename):
                continue
            mode = info.external_attr >> 16
            if stat.S_ISLNK(mode):
                continue  # a link could point anywhere; materials never need one
            target = dest.joinpath(*rel.parts)
            try:
                target.parent.mkdir(parents=True, exist_ok=True)
                written = 0
                with zf.open(info) as src, open(target, "wb") as out:
                    while chunk := src.read(_CHUNK):
                        total += len(chunk)
                        written += len(chunk)
                        if written > _CHUNK and written > lim.max_ratio * max(
                            info.compress_size, 1
                        ):
                            raise SwatchError(
                                f"archive member {excerpt(info.filename)} inflates more than "
                                f"{lim.max_ratio:g} times (a zip bomb)",
                                path=archive,
                                fix="extract it yourself if you trust it",
                            )
                        if total > lim.max_total_bytes:
                            raise SwatchError(
                                "archive unpacks to more than the "
                                f"{lim.max_total_bytes / 1024**3:.1f} GiB allowed",
                                path=archive,
                                fix="extract it yourself and pass the material folder",
                            )
                        out.write(chunk)
            except SwatchError:
                raise
            except (
                zipfile.BadZipFile,
                OSError,
                EOFError,
                NotImplementedError,
                RuntimeError,  # an encrypted member
                ValueError,
                zlib.error,
            ) as e:
                raise _broken(archive, info.filename, e) from None
            names.append(info.filename)
    return names


def material_root(folder: Path, archive: Path) -> Path:
    """The folder of an extracted archive that holds the material (see module docstring)."""
    root = folder
    for _ in range(32):
        entries = [p for p in root.iterdir() if not p.name.startswith(".") and p.name != "__MACOSX"]
        if len(entries) == 1 and entries[0].is_dir():
            root = entries[0]
            continue
        break
    if not any(root.iterdir()):
        raise SwatchError("archive is empty", path=archive, fix=_FIX_BROKEN)
    return root
