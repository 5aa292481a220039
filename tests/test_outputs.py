"""Tests for :mod:`swatch.outputs`: the one output check, atomic files and staged folders."""

from __future__ import annotations

import contextlib
import errno
import json
import os
import stat
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import torch

import swatch.images.encode as encode
import swatch.outputs as outputs
from swatch.errors import SwatchError
from swatch.images.decode import read_image
from swatch.maps import Svbrdf
from swatch.outputs import (
    check_output_path,
    staged_file,
    staged_folder,
    write_bytes,
    write_image,
)

pytestmark = pytest.mark.usefixtures("single_thread")


def _one_line_naming(err: pytest.ExceptionInfo, path: Path) -> str:
    text = str(err.value)
    assert "\n" not in text
    assert path.name in text
    return text


@contextlib.contextmanager
def _umask(mask: int) -> Iterator[None]:
    before = os.umask(mask)
    try:
        yield
    finally:
        os.umask(before)


def _mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def _material() -> Svbrdf:
    return Svbrdf.constant(1, 8, 8)


# ---------------------------------------------------------------------- every writer, one check
def _save_material(path: Path, force: bool) -> None:
    from swatch.materials import save_material

    save_material(_material(), path, force=force)


def _export_folder(path: Path, force: bool) -> None:
    from swatch.export.textures import atomic_dir
    from swatch.readers.names import MANIFEST_NAME

    with atomic_dir(path, force=force) as tmp:
        (tmp / MANIFEST_NAME).write_text("{}")


def _staged(path: Path, force: bool) -> None:
    with staged_folder(path, force) as tmp:
        tmp.mkdir()
        (tmp / "a.txt").write_text("new")


def _weights_file(path: Path, force: bool) -> None:
    with staged_file(path, force) as tmp:
        tmp.write_bytes(b"new")


def _glb(path: Path, force: bool) -> None:
    pytest.importorskip("pygltflib")
    from swatch.export import export_material

    export_material(_material(), path.with_suffix(".glb"), "gltf", force=force)


def _sheet(path: Path, force: bool) -> None:
    from swatch.export.previews import write_contact_sheet

    write_contact_sheet(_material(), path.with_suffix(".png"), force=force, tile=16, label=False)


FILE_WRITERS: dict[str, Callable[[Path, bool], object]] = {
    "write_bytes": lambda p, force: write_bytes(p, b"new", force=force),
    "write_image": lambda p, force: write_image(torch.ones(3, 4, 4), p, force=force),
    "staged_file": _weights_file,
    "export gltf": _glb,
    "contact sheet": _sheet,
}
FOLDER_WRITERS: dict[str, Callable[[Path, bool], object]] = {
    "staged_folder": _staged,
    "save_material": _save_material,
    "export folder": _export_folder,
}


def _target(kind: str, name: str, tmp_path: Path) -> Path:
    if kind == "file":
        suffix = ".glb" if name == "export gltf" else ".png"
        return tmp_path / f"out{suffix}"
    return tmp_path / "out"


@pytest.mark.parametrize(
    "kind,name",
    [("file", n) for n in FILE_WRITERS] + [("folder", n) for n in FOLDER_WRITERS],
)
def test_every_writer_applies_the_same_output_check(tmp_path, kind, name):
    writer = (FILE_WRITERS if kind == "file" else FOLDER_WRITERS)[name]
    target = _target(kind, name, tmp_path / "deep" / "er")
    # Missing parent folders are created, as `mkdir -p` does.
    writer(target, False)
    assert target.exists() and target.parent == tmp_path / "deep" / "er"
    # An existing output is refused without force, and left as it was.
    before = target.read_bytes() if target.is_file() else sorted(os.listdir(target))
    with pytest.raises(SwatchError, match="already exists") as e:
        writer(target, False)
    _one_line_naming(e, target)
    after = target.read_bytes() if target.is_file() else sorted(os.listdir(target))
    assert after == before
    writer(target, True)  # replaced with force
    # A file where a folder should be is refused, even with force, and not touched.
    blocker = tmp_path / "blocker"
    blocker.write_text("keep")
    below = _target(kind, name, blocker / "sub")
    with pytest.raises(SwatchError, match="is not a folder") as e:
        writer(below, True)
    _one_line_naming(e, below)
    assert blocker.read_text() == "keep"
    # An entry of the other kind is refused even with force.
    other = tmp_path / "other"
    other = _target(kind, name, other)
    if kind == "file":
        other.mkdir(parents=True)
        with pytest.raises(SwatchError, match="is a folder"):
            writer(other, True)
    else:
        other.parent.mkdir(parents=True, exist_ok=True)
        other.write_text("keep")
        with pytest.raises(SwatchError, match="exists and is not a folder"):
            writer(other, True)
        assert other.read_text() == "keep"
    # Nothing temporary is left beside any of them.
    hidden = [p for p in tmp_path.rglob(".*")]
    assert hidden == []


def test_check_output_path_returns_the_path_and_refuses_unknown_kinds(tmp_path):
    assert check_output_path(str(tmp_path / "a" / "b.png"), False) == tmp_path / "a" / "b.png"
    assert (tmp_path / "a").is_dir()
    with pytest.raises(ValueError, match="what"):
        check_output_path(tmp_path / "c", False, what="link")


def test_check_output_path_read_only_folder(tmp_path, monkeypatch):
    monkeypatch.setattr(outputs.os, "access", lambda *a, **k: False)
    with pytest.raises(SwatchError, match="not writable") as e:
        write_image(torch.zeros(3, 4, 4), tmp_path / "x.png")
    _one_line_naming(e, tmp_path / "x.png")
    with pytest.raises(SwatchError, match="not writable"):
        write_bytes(tmp_path / "x.bin", b"x")
    with pytest.raises(SwatchError, match="not writable"), staged_folder(tmp_path / "out"):
        pass
    assert list(tmp_path.iterdir()) == []


@pytest.mark.skipif(
    hasattr(os, "geteuid") and os.geteuid() == 0,
    reason="root ignores folder permissions: run the tests as a non-root user",
)
def test_real_read_only_folder(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        with pytest.raises(SwatchError, match="not writable"):
            write_image(torch.zeros(3, 4, 4), ro / "x.png")
        with pytest.raises(SwatchError, match="not writable"):
            write_bytes(ro / "v.html", b"x")
        with pytest.raises(SwatchError, match="not writable"), staged_folder(ro / "out"):
            pass
    finally:
        ro.chmod(0o700)


# ---------------------------------------------------------------------- atomic files
def test_write_image_refuses_overwrite_unless_forced(tmp_path):
    path = tmp_path / "x.png"
    write_image(torch.zeros(3, 4, 4), path)
    with pytest.raises(SwatchError, match="already exists") as e:
        write_image(torch.ones(3, 4, 4), path)
    _one_line_naming(e, path)
    assert read_image(path).max() == 0
    write_image(torch.ones(3, 4, 4), path, force=True)
    assert read_image(path).min() == 1


def test_write_image_errors(tmp_path):
    with pytest.raises(SwatchError, match="16-bit JPEG"):
        write_image(torch.zeros(3, 4, 4), tmp_path / "x.jpg", bits=16)
    with pytest.raises(SwatchError, match="cannot write"):
        write_image(torch.zeros(3, 4, 4), tmp_path / "x.gif")
    with pytest.raises(SwatchError, match="NaN"):
        write_image(torch.full((3, 4, 4), float("nan")), tmp_path / "x.png")
    with pytest.raises(
        SwatchError, match=r"image must have shape \[1\|2\|3\|4, H, W\], got \[5, 4, 4\]"
    ):
        write_image(torch.zeros(5, 4, 4), tmp_path / "x.png")
    assert list(tmp_path.iterdir()) == []


def test_write_image_failure_leaves_nothing(tmp_path, monkeypatch):
    path = tmp_path / "x.png"

    def broken(image, fh, fmt, bits=8):
        fh.write(b"partial")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(encode, "encode_image", broken)
    with pytest.raises(SwatchError, match="No space left") as e:
        write_image(torch.zeros(3, 4, 4), path)
    _one_line_naming(e, path)
    assert list(tmp_path.iterdir()) == []


def test_write_bytes_refuses_to_overwrite_and_leaves_no_temporary_file(tmp_path):
    p = write_bytes(tmp_path / "a.bin", b"one")
    with pytest.raises(SwatchError, match="--force"):
        write_bytes(p, b"two")
    assert p.read_bytes() == b"one"
    write_bytes(p, b"two", force=True)
    assert p.read_bytes() == b"two"
    assert [q.name for q in tmp_path.iterdir()] == ["a.bin"]


def test_os_errors_while_writing_become_swatch_errors(tmp_path, monkeypatch):
    def fail(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(SwatchError, match="Permission denied") as e:
        write_bytes(tmp_path / "a.bin", b"x")
    _one_line_naming(e, tmp_path / "a.bin")
    assert list(tmp_path.iterdir()) == []


def test_staged_file_keeps_the_suffix_and_cleans_up_on_any_error(tmp_path):
    target = tmp_path / "clip.mp4"
    with staged_file(target) as tmp:
        assert tmp.parent == tmp_path and tmp.suffix == ".mp4" and tmp.is_file()
        assert tmp.name.startswith(".clip.mp4.")
        tmp.write_bytes(b"frames")
    assert target.read_bytes() == b"frames"
    with pytest.raises(RuntimeError), staged_file(target, force=True) as tmp:
        tmp.write_bytes(b"half")
        raise RuntimeError("encoder crashed")
    assert target.read_bytes() == b"frames"
    assert [p.name for p in tmp_path.iterdir()] == ["clip.mp4"]


# ---------------------------------------------------------------------- staged folders
def test_staged_folder_appears_whole_or_not_at_all(tmp_path):
    target = tmp_path / "out"
    with pytest.raises(RuntimeError), staged_folder(target) as tmp:
        tmp.mkdir()
        (tmp / "half.png").write_bytes(b"x")
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []
    with staged_folder(target) as tmp:
        tmp.mkdir()
        (tmp / "a.txt").write_text("one")
    with staged_folder(target, force=True) as tmp:  # the body need not create it
        pass
    assert target.is_dir() and list(target.iterdir()) == []
    assert [p.name for p in tmp_path.iterdir()] == ["out"]


def test_staged_folder_names_the_users_output_in_errors(tmp_path):
    target = tmp_path / "out"
    with pytest.raises(SwatchError) as e, staged_folder(target, what="the report") as tmp:
        tmp.mkdir()
        raise OSError(errno.ENOSPC, "No space left on device", str(tmp / "x"))
    text = _one_line_naming(e, target)
    assert "could not write the report: No space left on device — check free" in text
    assert ".staging-" not in text
    with pytest.raises(SwatchError) as e, staged_folder(target) as tmp:
        write_bytes(tmp / "sub" / "x.bin", b"x")
        raise SwatchError("bad", path=tmp / "sub" / "x.bin")
    assert ".staging-" not in str(e.value) and str(target / "sub" / "x.bin") in str(e.value)
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------- permissions
@pytest.mark.parametrize("mask", [0o022, 0o027, 0o077, 0o002])
def test_files_and_folders_get_the_users_umask(tmp_path, mask):
    from swatch.export.textures import atomic_dir
    from swatch.materials import save_material
    from swatch.readers.names import MANIFEST_NAME

    with _umask(mask):
        files = [
            write_bytes(tmp_path / "a.bin", b"x"),
            write_image(torch.zeros(3, 4, 4), tmp_path / "a.png"),
            write_image(torch.zeros(3, 4, 4), tmp_path / "a16.png", bits=16),
        ]
        with staged_file(tmp_path / "w.safetensors") as tmp:
            tmp.write_bytes(b"x")  # an external writer overwriting the temporary file
        files.append(tmp_path / "w.safetensors")
        with staged_folder(tmp_path / "staged") as tmp:
            tmp.mkdir()
            (tmp / "f.txt").write_text("x")
        with atomic_dir(tmp_path / "export") as tmp:
            (tmp / MANIFEST_NAME).write_text(json.dumps({}))
        save_material(_material(), tmp_path / "material")
    for f in files:
        assert _mode(f) == 0o666 & ~mask, f.name
    for d in ("staged", "export", "material"):
        assert _mode(tmp_path / d) == 0o777 & ~mask, d
        for f in (tmp_path / d).iterdir():
            assert _mode(f) == 0o666 & ~mask, f


# ---------------------------------------------------------------------- inputs are never outputs
def test_an_output_that_is_holds_or_lies_inside_an_input_is_refused(tmp_path):
    mat = tmp_path / "inputs" / "mat"
    mat.mkdir(parents=True)
    (mat / "basecolor.png").write_bytes(b"keep")
    photo = tmp_path / "inputs" / "photo.jpg"
    photo.write_bytes(b"keep")
    link = tmp_path / "link"
    link.symlink_to(mat)
    for out, says in [
        (mat, "is the input"),
        (tmp_path / "inputs" / "x" / ".." / "mat", "is the input"),
        (link, "is the input"),
        (mat / "out", "lies inside the input"),
        (tmp_path / "inputs", "holds the input"),
        (photo, "is the input"),
    ]:
        with pytest.raises(SwatchError, match=says) as e:
            check_output_path(out, True, what="folder", inputs=[None, photo, mat])
        _one_line_naming(e, out)
    check_output_path(tmp_path / "elsewhere", True, what="folder", inputs=[photo, mat])
    assert (mat / "basecolor.png").read_bytes() == b"keep" and photo.read_bytes() == b"keep"


def test_force_replaces_only_what_swatch_wrote(tmp_path):
    from swatch.materials import save_material

    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "notes.txt").write_text("keep")
    for sidecar in (None, "not json", '{"format": "something-else"}', "[]"):
        if sidecar is not None:
            (folder / "material.json").write_text(sidecar)
        assert not outputs.written_by_swatch(folder)
        with pytest.raises(SwatchError, match="not a folder swatch wrote") as e:
            save_material(_material(), folder, force=True)
        _one_line_naming(e, folder)
        assert (folder / "notes.txt").read_text() == "keep"
    ours = save_material(_material(), tmp_path / "ours")
    assert outputs.written_by_swatch(ours)
    save_material(_material(), ours, force=True)  # an earlier result is replaced
    (tmp_path / "empty").mkdir()
    save_material(_material(), tmp_path / "empty", force=True)  # so is an empty folder
    # Without a marker, any folder may be replaced (staged_folder's own callers decide).
    check_output_path(folder, True, what="folder")
