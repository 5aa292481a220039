"""The bad-input matrix: every way a user can get a command wrong, at the CLI level.

Each refused row asserts the contract of :func:`swatch.cli.root.main`: exit code 2, exactly one
``error:`` line on stderr that names the file (or option) and the fix, no traceback, and no
output left behind — neither the target folder nor a hidden ``.NAME.staging-*`` / ``.tmp`` /
``.partial`` sibling. Interrupts exit 130 and leave an earlier result untouched.

Some rows of the issue are *not* errors, by decision; their tests assert the documented
behaviour instead of a refusal:

==============================  ==============================================================
row                             behaviour
==============================  ==============================================================
16-bit, gray photo              read at full precision / expanded to RGB; exit 0
RGBA photo                      alpha dropped with a one-line warning; exit 0
CMYK JPEG photo                 converted without colour management, one-line warning; exit 0
JPEG bytes named ``.png``       the content decides, not the extension; exit 0
exemplar maps of mixed sizes    resampled to the colour map's size with a warning; exit 0
both DX and GL normals          the OpenGL map is used, the choice is reported; exit 0
flash weights for ``transfer``  accepted (a prior of another scene, not another network); the
                                scene is recorded in ``material.json`` under ``weights``
``--iterations 0``              no fine-tuning (the pre-trained net as is); exit 0
==============================  ==============================================================

Refused on purpose: a photo under 8 px on a side (1×1 is a placeholder, not a surface), a
2×100000 px photo (over the 20000 px per-side guard), weights whose sidecar describes another
preset (ngf) than the tensors, and a ``--tile`` that is not a multiple of 256 (the network
halves the size eight times), including multiples of 32 such as 288.

Every other command has rows too (``OTHER_ROWS``; ``capture`` its own matrix, full disk and
Ctrl-C), and so has typer's own parsing (missing or mistyped options, unknown commands), which
must end the same way: exit 2, the option named, no traceback, nothing written.

Networks here are tiny (``ngf=4``) weights written by the test, photos 64×64 (tiles reflect-pad)
and one fine-tuning step at most, so every row takes about a second.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import struct
import subprocess
import sys
import textwrap
import time
import zlib
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import tifffile
import torch
from PIL import Image

import swatch.capture
import swatch.images.encode
import swatch.materials
import swatch.net.weights
import swatch.outputs
import swatch.pipeline
import swatch.train.finetune
from swatch.cli import main
from swatch.cli.root import EXIT_INTERRUPTED, EXIT_USER_ERROR
from swatch.color import linear_to_srgb
from swatch.images.png import encode_png16
from swatch.materials import save_material
from swatch.net.unet import NetConfig, SvbrdfUNet
from swatch.net.weights import save_weights
from swatch.outputs import write_image
from swatch.render import render_input
from swatch.synth.procedural import generate
from swatch.train.losses import make_loss

pytestmark = pytest.mark.usefixtures("single_thread", "eager_loss")

PHOTO_SIZE = 64
ENOSPC = OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


# ---------------------------------------------------------------------- fixtures and helpers
@dataclass(frozen=True)
class Assets:
    """Inputs every row starts from: a good photo, exemplar folder and tiny network."""

    root: Path
    photo: Path
    exemplar: Path
    weights: Path


@pytest.fixture(scope="module")
def assets(tmp_path_factory) -> Assets:
    root = tmp_path_factory.mktemp("assets")
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        material = generate(3, PHOTO_SIZE)
        exemplar = save_material(material, root / "exemplar")
        photo = render_input(material, torch.Generator().manual_seed(0))
        photo_path = write_image(linear_to_srgb(photo[0]), root / "photo.png")
        torch.manual_seed(0)
        weights = save_weights(SvbrdfUNet(NetConfig(ngf=4)), root / "tiny.safetensors")
    finally:
        torch.set_num_threads(before)
    return Assets(root, photo_path, exemplar, weights)


@pytest.fixture
def eager_loss(monkeypatch):
    """Fine-tune with the eager loss: compiling it would cost more than all the rows together."""
    monkeypatch.setattr(swatch.train.finetune, "make_loss", lambda **kw: make_loss())


def _cli(capsys, *args) -> tuple[int, str, str]:
    rc = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return rc, out, err


def _transfer(capsys, assets: Assets, *extra, photo=None, out=None, exemplar=None, iterations=1):
    args = [
        "transfer",
        photo or assets.photo,
        "-e",
        exemplar or assets.exemplar,
        "-o",
        out,
        "--method",
        "net",
        "--weights",
        assets.weights,
        "--iterations",
        iterations,
        *extra,
    ]
    if "--weights" in extra:  # the row brings its own
        i = args.index("--weights")
        del args[i : i + 2]
    return _cli(capsys, *args)


def _leftovers(target: Path) -> list[str]:
    """Hidden siblings a writer may create next to ``target`` (staging, temp, partial, old)."""
    if not target.parent.is_dir():
        return []
    return sorted(p.name for p in target.parent.iterdir() if p.name.startswith(f".{target.name}."))


def _refused(
    rc: int, err: str, *, name: str | Path, says: str | tuple[str, ...], out: Path | None = None
) -> str:
    """Assert the one-line user-error contract; returns the error line.

    ``says``: fragments the line must contain (the problem and the fix after the " — ").
    """
    assert rc == EXIT_USER_ERROR, err
    assert "Traceback" not in err, err
    lines = [line for line in err.splitlines() if line.startswith("error: ")]
    assert len(lines) == 1, err
    line = lines[0]
    assert str(name) in line, f"{name!r} not named in: {line}"
    for fragment in (says,) if isinstance(says, str) else says:
        assert fragment in line, f"{fragment!r} not in: {line}"
    if out is not None:
        assert not out.exists(), f"{out} was written"
        assert _leftovers(out) == []
    return line


def _accepted(rc: int, err: str, out: Path) -> dict:
    assert rc == 0, err
    assert "Traceback" not in err
    assert not [line for line in err.splitlines() if line.startswith("error: ")], err
    assert _leftovers(out) == []
    doc = json.loads((out / "material.json").read_text())
    for name in ("normal.png", "diffuse.png", "roughness.png", "specular.png"):
        assert (out / name).is_file(), name
    return doc


def _earlier_result(out: Path) -> bytes:
    """An earlier result folder the failing run must not touch; returns its sentinel bytes."""
    out.mkdir()
    # The sidecar of a material swatch wrote: --force replaces only such a folder.
    data = b'{"format": "swatch-material", "note": "earlier result"}\n'
    (out / "material.json").write_bytes(data)
    return data


def _assert_untouched(out: Path, sentinel: bytes) -> None:
    assert sorted(p.name for p in out.iterdir()) == ["material.json"]
    assert (out / "material.json").read_bytes() == sentinel
    assert _leftovers(out) == []


def _noise(h: int, w: int, c: int = 3, seed: int = 0) -> np.ndarray:
    # Noise, so compressed files are long enough to cut in half meaningfully.
    return np.random.default_rng(seed).integers(0, 256, (h, w, c), dtype=np.uint8)


def _png_header_only(path: Path, width: int, height: int) -> Path:
    """A tiny PNG whose header claims ``width``×``height`` (a decompression bomb's signature)."""

    def chunk(tag: bytes, payload: bytes) -> bytes:
        crc = struct.pack(">I", zlib.crc32(tag + payload))
        return struct.pack(">I", len(payload)) + tag + payload + crc

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    path.write_bytes(
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", ihdr)
        + chunk(b"IDAT", zlib.compress(b"\0" * 64))
        + chunk(b"IEND", b"")
    )
    return path


def _cut(path: Path) -> Path:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    return path


# ---------------------------------------------------------------------- bad photos
def _zero_byte(d: Path) -> Path:
    (d / "photo.png").write_bytes(b"")
    return d / "photo.png"


def _truncated_png(d: Path) -> Path:
    Image.fromarray(_noise(PHOTO_SIZE, PHOTO_SIZE)).save(d / "photo.png")
    return _cut(d / "photo.png")


def _truncated_jpeg(d: Path) -> Path:
    Image.fromarray(_noise(PHOTO_SIZE, PHOTO_SIZE)).save(d / "photo.jpg", quality=95)
    return _cut(d / "photo.jpg")


def _text_named_png(d: Path) -> Path:
    (d / "photo.png").write_text("holiday snaps, see attachment\n")
    return d / "photo.png"


def _wrong_extension(d: Path) -> Path:
    (d / "photo.docx").write_bytes(b"PK\x03\x04" + bytes(200))  # a zip, as office files are
    return d / "photo.docx"


def _one_pixel(d: Path) -> Path:
    Image.fromarray(_noise(1, 1)).save(d / "photo.png")
    return d / "photo.png"


def _two_by_100000(d: Path) -> Path:
    Image.new("RGB", (2, 100_000), (128, 100, 90)).save(d / "photo.png")
    return d / "photo.png"


def _nan_exr(d: Path) -> Path:
    OpenEXR = pytest.importorskip("OpenEXR")
    f = np.full((PHOTO_SIZE, PHOTO_SIZE, 3), 0.25, np.float32)
    f[3, 5, 1] = np.nan
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with OpenEXR.File(header, {"RGB": f}) as x:
        x.write(str(d / "photo.exr"))
    return d / "photo.exr"


def _inf_tiff(d: Path) -> Path:
    f = np.full((PHOTO_SIZE, PHOTO_SIZE, 3), 0.25, np.float32)
    f[10, 10, 0] = np.inf
    tifffile.imwrite(d / "photo.tif", f, photometric="rgb")
    return d / "photo.tif"


def _bomb(d: Path) -> Path:
    # 30000² px claimed by a 100-byte file: over Pillow's bomb limit, refused before decoding.
    return _png_header_only(d / "photo.png", 30000, 30000)


def _missing(d: Path) -> Path:
    return d / "no_such_photo.jpg"


def _folder(d: Path) -> Path:
    (d / "photos").mkdir()
    return d / "photos"


BAD_PHOTOS = {
    "zero-byte": (_zero_byte, "empty file"),
    "truncated-png": (_truncated_png, "truncated or not an image — re-export"),
    "truncated-jpeg": (_truncated_jpeg, "truncated or not an image — re-export"),
    "text-named-png": (_text_named_png, "truncated or not an image"),
    "wrong-extension": (_wrong_extension, "truncated or not an image"),
    "1x1": (_one_pixel, "at least 8 px on each side"),
    "2x100000": (_two_by_100000, ("decompression-bomb guard", "— downscale")),
    "nan-exr": (_nan_exr, ("NaN or infinite values", "— fix or re-export")),
    "inf-tiff": (_inf_tiff, ("NaN or infinite values", "— fix or re-export")),
    "decompression-bomb": (_bomb, ("too large to decode safely", "— downscale")),
    "missing": (_missing, "no such file — check the path"),
    "folder": (_folder, "is a folder, expected an image file — pass the image file"),
}


@pytest.mark.parametrize("row", sorted(BAD_PHOTOS))
def test_bad_photo_is_refused(capsys, assets, tmp_path, row):
    make, says = BAD_PHOTOS[row]
    photo = make(tmp_path)
    out = tmp_path / "out"
    rc, _, err = _transfer(capsys, assets, photo=photo, out=out)
    _refused(rc, err, name=photo.name, says=says, out=out)


def _rgba(d: Path) -> Path:
    Image.fromarray(_noise(PHOTO_SIZE, PHOTO_SIZE, 4)).save(d / "photo.png")
    return d / "photo.png"


def _gray(d: Path) -> Path:
    Image.fromarray(_noise(PHOTO_SIZE, PHOTO_SIZE, 1)[..., 0]).save(d / "photo.png")
    return d / "photo.png"


def _png16(d: Path) -> Path:
    levels = np.random.default_rng(1).integers(0, 65536, (PHOTO_SIZE, PHOTO_SIZE, 3))
    (d / "photo.png").write_bytes(encode_png16(levels.astype(np.uint16)))
    return d / "photo.png"


def _cmyk(d: Path) -> Path:
    Image.fromarray(_noise(PHOTO_SIZE, PHOTO_SIZE, 4), "CMYK").save(d / "photo.jpg", quality=95)
    return d / "photo.jpg"


def _jpeg_named_png(d: Path) -> Path:
    Image.fromarray(_noise(PHOTO_SIZE, PHOTO_SIZE)).save(d / "photo.png", format="JPEG")
    return d / "photo.png"


ACCEPTED_PHOTOS = {
    "16-bit": (_png16, None),
    "gray": (_gray, None),
    "rgba": (_rgba, "alpha channel dropped"),
    "cmyk-jpeg": (_cmyk, "CMYK image converted to RGB"),
    "jpeg-named-png": (_jpeg_named_png, None),
}


@pytest.mark.parametrize("row", sorted(ACCEPTED_PHOTOS))
def test_unusual_but_valid_photo_is_accepted(capsys, caplog, assets, tmp_path, row):
    make, warning = ACCEPTED_PHOTOS[row]
    out = tmp_path / "out"
    rc, _, err = _transfer(capsys, assets, photo=make(tmp_path), out=out, iterations=0)
    doc = _accepted(rc, err, out)
    assert doc["metadata"]["photo_size"] == [PHOTO_SIZE, PHOTO_SIZE]
    with Image.open(out / "diffuse.png") as im:
        assert im.size == (PHOTO_SIZE, PHOTO_SIZE) and im.mode == "RGB"
    if warning is not None:
        messages = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
        assert any(warning in m and "photo" in m for m in messages), messages
        assert all("\n" not in m for m in messages)


# ---------------------------------------------------------------------- bad exemplars
def test_exemplar_maps_of_mismatched_sizes_are_resampled_with_a_warning(
    capsys, caplog, assets, tmp_material, tmp_path
):
    mat = tmp_material("generic", size=(PHOTO_SIZE, PHOTO_SIZE))
    Image.fromarray(_noise(40, 24, 1)[..., 0]).save(mat.path / "roughness.png")
    out = tmp_path / "out"
    rc, _, err = _transfer(capsys, assets, exemplar=mat.path, out=out, iterations=0)
    _accepted(rc, err, out)
    assert any(
        "roughness.png" in r.getMessage() and "resampled to the colour map's" in r.getMessage()
        for r in caplog.records
    )


def test_exemplar_folder_without_recognisable_maps_is_refused(capsys, assets, tmp_path):
    folder = tmp_path / "holiday"
    folder.mkdir()
    Image.fromarray(_noise(32, 32)).save(folder / "IMG_0001.png")
    (folder / "notes.txt").write_text("the wall by the station\n")
    out = tmp_path / "out"
    rc, _, err = _transfer(capsys, assets, exemplar=folder, out=out)
    line = _refused(rc, err, name=folder, says="— add a colour map named like", out=out)
    assert "IMG_0001.png" in line  # says what it did find


def test_exemplar_with_both_dx_and_gl_normals_uses_gl(capsys, assets, tmp_material, tmp_path):
    mat = tmp_material("polyhaven", size=(PHOTO_SIZE, PHOTO_SIZE))
    gl = mat.path / mat.files["normal"]
    dx = mat.path / gl.name.replace("_nor_gl_", "_nor_dx_")
    flipped = mat.arrays["normal"].copy()
    flipped[..., 1] = 255 - flipped[..., 1]
    Image.fromarray(flipped).save(dx)
    rc, out_text, err = _cli(capsys, "info", mat.path)
    assert rc == 0, err
    assert f"both OpenGL and DirectX normal maps: using {gl.name}" in out_text
    out = tmp_path / "out"
    rc, _, err = _transfer(capsys, assets, exemplar=mat.path, out=out, iterations=0)
    _accepted(rc, err, out)


def test_missing_or_broken_exemplar_is_refused(capsys, assets, tmp_material, tmp_path):
    out = tmp_path / "out"
    rc, _, err = _transfer(capsys, assets, exemplar=tmp_path / "nope", out=out)
    _refused(rc, err, name="nope", says="no such exemplar folder or file — check the path", out=out)
    mat = tmp_material("generic", size=(PHOTO_SIZE, PHOTO_SIZE))
    Image.fromarray(_noise(PHOTO_SIZE, PHOTO_SIZE)).save(mat.path / "normal.png")
    _cut(mat.path / "normal.png")
    rc, _, err = _transfer(capsys, assets, exemplar=mat.path, out=out)
    _refused(rc, err, name="normal.png", says="truncated or not an image — re-export", out=out)


# ---------------------------------------------------------------------- outputs
def test_output_below_a_file_is_refused(capsys, assets, tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    out = blocker / "sub" / "out"
    rc, _, err = _transfer(capsys, assets, out=out)
    _refused(rc, err, name=out, says="is not a folder — choose an output inside a folder")
    assert blocker.is_file()


@pytest.mark.skipif(
    hasattr(os, "geteuid") and os.geteuid() == 0,
    reason="root writes anywhere: run the tests as a non-root user",
)
def test_read_only_output_parent_is_refused(capsys, assets, tmp_path):
    parent = tmp_path / "ro"
    parent.mkdir()
    parent.chmod(0o555)
    try:
        out = parent / "out"
        rc, _, err = _transfer(capsys, assets, out=out)
        _refused(rc, err, name=out, says="is not writable — choose a writable folder", out=out)
    finally:
        parent.chmod(0o755)


def test_read_only_output_parent_is_refused_simulated(capsys, assets, tmp_path, monkeypatch):
    """The same row where the tests run as root (which ``os.access`` never refuses)."""
    parent = tmp_path / "ro"
    parent.mkdir()
    real = os.access
    monkeypatch.setattr(
        os, "access", lambda p, mode, **kw: False if Path(p) == parent else real(p, mode, **kw)
    )
    out = parent / "out"
    rc, _, err = _transfer(capsys, assets, out=out)
    _refused(rc, err, name=out, says="is not writable — choose a writable folder", out=out)


def test_existing_output_without_force_is_refused_before_any_work(
    capsys, assets, tmp_path, monkeypatch
):
    out = tmp_path / "out"
    sentinel = _earlier_result(out)

    def no_work(*a, **k):
        raise AssertionError("fine-tuning started although the output cannot be written")

    monkeypatch.setattr(swatch.methods.net, "finetune", no_work)
    rc, _, err = _transfer(capsys, assets, out=out)
    _refused(rc, err, name=out, says="already exists — pass --force")
    _assert_untouched(out, sentinel)
    (tmp_path / "w.safetensors").write_bytes(b"keep")
    rc, _, err = _transfer(
        capsys, assets, "--save-finetuned", tmp_path / "w.safetensors", out=tmp_path / "new"
    )
    _refused(rc, err, name="w.safetensors", says="already exists — pass --force")
    assert (tmp_path / "w.safetensors").read_bytes() == b"keep"
    assert not (tmp_path / "new").exists()


def test_output_that_is_a_file_is_refused_even_with_force(capsys, assets, tmp_path):
    out = tmp_path / "out"
    out.write_text("not a folder")
    rc, _, err = _transfer(capsys, assets, "--force", out=out)
    _refused(rc, err, name=out, says="exists and is not a folder — choose another name")
    assert out.read_text() == "not a folder"


def _snapshot(root: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()
    }


@pytest.mark.parametrize(
    "where",
    ["exemplar folder", "inside the exemplar", "holds the photo", "regions file", "document"],
)
def test_output_that_is_or_holds_an_input_is_refused_even_with_force(
    capsys, assets, tmp_path, where
):
    # Copies: if the guard failed, the run would destroy these inputs, not the shared assets.
    root = tmp_path / "work"
    exemplar = Path(shutil.copytree(assets.exemplar, root / "exemplar"))
    photo = Path(shutil.copy(assets.photo, root / "photo.png"))
    regions = root / "regions.png"
    Image.fromarray(np.zeros((PHOTO_SIZE, PHOTO_SIZE), np.uint8)).save(regions)
    extra: list = ["--regions", regions]
    if where == "document":
        from swatch.export import export_material
        from swatch.readers import load_material

        exemplar = export_material(load_material(exemplar), root / "wall.glb", "gltf")
    out = {
        "exemplar folder": exemplar,
        "inside the exemplar": exemplar / "result",
        "holds the photo": root,
        "regions file": regions,
        "document": exemplar,
    }[where]
    before = _snapshot(root)
    rc, _, err = _transfer(
        capsys, assets, "--force", "--method", "lookup", *extra,
        photo=photo, exemplar=exemplar, out=out,
    )  # fmt: skip
    _refused(rc, err, name=out, says=("even with --force", "apart from the inputs"))
    assert _snapshot(root) == before


def test_force_replaces_only_a_folder_swatch_wrote(capsys, assets, tmp_path):
    out = tmp_path / "photos_of_the_holiday"
    out.mkdir()
    (out / "beach.jpg").write_bytes(b"precious")
    (out / "material.json").write_text('{"not": "swatch"}')  # a name alone is not enough
    rc, _, err = _transfer(capsys, assets, "--force", "--method", "lookup", out=out)
    _refused(rc, err, name=out, says=("not a folder swatch wrote", "choose a new or empty"))
    assert (out / "beach.jpg").read_bytes() == b"precious"
    # An earlier result, and an empty folder, are replaced.
    for earlier in (_earlier_result(tmp_path / "earlier"), None):
        target = tmp_path / ("earlier" if earlier else "empty")
        target.mkdir(exist_ok=True)
        rc, _, err = _transfer(capsys, assets, "--force", "--method", "lookup", out=target)
        assert rc == 0, err
        assert json.loads((target / "material.json").read_text())["format"] == "swatch-material"


# ---------------------------------------------------------------------- weights
def _weights_copy(assets: Assets, d: Path) -> Path:
    w = d / "w.safetensors"
    shutil.copy(assets.weights, w)
    shutil.copy(assets.weights.with_suffix(".json"), w.with_suffix(".json"))
    return w


def _corrupt(w: Path) -> str | tuple[str, ...]:
    w.write_bytes(np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8).tobytes())
    return "corrupt or truncated"


def _truncated(w: Path) -> str | tuple[str, ...]:
    _cut(w)
    return ("corrupt or truncated", "— re-download or re-train")


def _no_sidecar(w: Path) -> str | tuple[str, ...]:
    w.with_suffix(".json").unlink()
    return "sidecar is missing — keep the .json"


def _bad_sidecar(w: Path) -> str | tuple[str, ...]:
    w.with_suffix(".json").write_text('{"net": {"ngf": 4,')
    return ("not valid JSON", "— restore the .json")


def _other_preset(w: Path) -> str | tuple[str, ...]:
    side = json.loads(w.with_suffix(".json").read_text())
    side["net"]["ngf"] = 8  # the sidecar of another preset next to ngf=4 tensors
    w.with_suffix(".json").write_text(json.dumps(side))
    return "for the ngf=8 network its sidecar describes — use the .json sidecar saved with"


def _not_a_swatch_net(w: Path) -> str | tuple[str, ...]:
    from safetensors.torch import save_file

    save_file({"conv.weight": torch.zeros(3, 3)}, str(w))
    return "weights do not match the network"


def _nan_weights(w: Path) -> str | tuple[str, ...]:
    from safetensors.torch import load_file, save_file

    state = load_file(str(w))
    key = sorted(state)[0]
    state[key] = torch.full_like(state[key], float("nan"))
    save_file(state, str(w))
    return "contains NaN or inf — re-train or re-download"


def _missing_weights(w: Path) -> str | tuple[str, ...]:
    w.unlink()
    return "weights file not found — pass --weights with an existing"


BAD_WEIGHTS = {
    "corrupt": _corrupt,
    "truncated": _truncated,
    "no-sidecar": _no_sidecar,
    "bad-sidecar": _bad_sidecar,
    "other-preset": _other_preset,
    "not-a-swatch-net": _not_a_swatch_net,
    "nan": _nan_weights,
    "missing": _missing_weights,
}


@pytest.mark.parametrize("row", sorted(BAD_WEIGHTS))
def test_bad_weights_are_refused(capsys, assets, tmp_path, row):
    w = _weights_copy(assets, tmp_path)
    says = BAD_WEIGHTS[row](w)
    out = tmp_path / "out"
    rc, _, err = _transfer(capsys, assets, "--weights", w, out=out)
    name = w.with_suffix(".json").name if "sidecar" in row else w.name
    _refused(rc, err, name=name, says=says, out=out)


def test_missing_shipped_weights_are_refused(capsys, assets, tmp_path, monkeypatch):
    monkeypatch.setattr(swatch.net.weights, "WEIGHTS_DIR", tmp_path / "weights")
    out = tmp_path / "out"
    args = ("transfer", assets.photo, "-e", assets.exemplar, "-o", out, "--method", "net")
    rc, _, err = _cli(capsys, *args)
    _refused(rc, err, name="ambient.safetensors", says="— reinstall", out=out)


def test_flash_weights_are_accepted_and_recorded(capsys, assets, tmp_path):
    torch.manual_seed(1)
    w = save_weights(
        SvbrdfUNet(NetConfig(ngf=4)), tmp_path / "flash.safetensors", {"scene": "flash"}
    )
    out = tmp_path / "out"
    rc, _, err = _transfer(capsys, assets, "--weights", w, out=out)
    doc = _accepted(rc, err, out)
    assert doc["metadata"]["weights"]["scene"] == "flash"
    assert doc["metadata"]["weights"]["path"] == str(w)


# ---------------------------------------------------------------------- options
def test_zero_iterations_means_no_fine_tuning(capsys, assets, tmp_path, monkeypatch):
    def no_work(*a, **k):
        raise AssertionError("fine-tuned with --iterations 0")

    monkeypatch.setattr(swatch.methods.net, "finetune", no_work)
    out = tmp_path / "out"
    doc = _accepted(*_transfer(capsys, assets, out=out, iterations=0)[::2], out)
    assert doc["metadata"]["finetune"] is None


BAD_OPTIONS = {
    "iterations-negative": (["--iterations", "-1"], "--iterations", "use --iterations 0 to skip"),
    "iterations-very-negative": (["--iterations", "-400"], "--iterations", "— use --iterations 0"),
    "tile-not-multiple-of-32": (["--tile", "100"], "--tile", "multiple of 256"),
    "tile-multiple-of-32-only": (["--tile", "288"], "--tile", "multiple of 256"),
    "tile-zero": (["--tile", "0"], "--tile", "— use --tile 256, 512 or 768"),
    "tile-negative": (["--tile", "-512"], "--tile", "multiple of 256"),
    "overlap-too-large": (["--overlap", "512"], "--overlap", "— use --overlap 256 with --tile 512"),
    "overlap-negative": (["--overlap", "-1"], "--overlap", "in [0, tile)"),
    "tile-batch-zero": (["--tile-batch", "0"], "--tile-batch", "— use --tile-batch 1"),
    "bits": (["--bits", "12"], "--bits", "8 or 16"),
    "exposure": (["--exposure", "bright"], "--exposure", "auto, none or a number of EV"),
    "gamma-zero": (["--gamma", "0"], "--gamma", "— use --gamma 2.2"),
    "gamma-negative": (["--gamma", "-2.2"], "--gamma", "positive"),
    "exemplar-scale": (["--exemplar-scale", "0"], "--exemplar-scale", "— use --exemplar-scale 1"),
    "init": (["--init", "pretrained"], "--init", "is not one of 'prior', 'random'"),
    "method": (["--method", "magic"], "--method", "is not one of 'patch', 'net', 'lookup'"),
    "device-unknown": (
        ["--device", "gpu"],
        "--device",
        "cpu or cuda, got 'gpu' — use --device cpu",
    ),
    "exposure-nan": (["--exposure", "nan"], "--exposure", "— use --exposure auto"),
    "exposure-inf": (["--exposure", "inf"], "--exposure", "within ±16"),
    "exposure-overflow": (["--exposure", "2000"], "--exposure", "— use --exposure auto"),
    "exemplar-scale-nan": (
        ["--exemplar-scale", "nan"],
        "--exemplar-scale",
        ("positive number or auto", "— use --exemplar-scale 1"),
    ),
    "exemplar-scale-inf": (["--exemplar-scale", "inf"], "--exemplar-scale", "positive number"),
    "photo-lighting": (
        ["--photo-lighting", "1.5"],
        "--photo-lighting",
        "must lie in [0, 1], got 1.5 — use --photo-lighting 0",
    ),
}


@pytest.mark.parametrize("row", sorted(BAD_OPTIONS))
def test_bad_option_is_refused_before_fine_tuning(capsys, assets, tmp_path, monkeypatch, row):
    extra, name, says = BAD_OPTIONS[row]

    def no_work(*a, **k):
        raise AssertionError("fine-tuning started despite a bad option")

    monkeypatch.setattr(swatch.methods.net, "finetune", no_work)
    out = tmp_path / "out"
    iterations = extra[1] if extra[0] == "--iterations" else 1
    rest = [] if extra[0] == "--iterations" else extra
    rc, _, err = _transfer(capsys, assets, *rest, out=out, iterations=iterations)
    _refused(rc, err, name=name, says=says, out=out)


@pytest.mark.parametrize("row", ["tile-batch-zero", "gamma-zero", "device-unknown"])
def test_the_cli_names_flags_where_the_library_names_parameters(capsys, assets, tmp_path, row):
    """The library's error speaks Python (``tile_batch``, ``use gamma=2.2``); the CLI's line
    speaks flags (``--tile-batch``, ``use --gamma 2.2``) and never the Python spelling."""
    from swatch.errors import ParameterError
    from swatch.transfer_config import TransferConfig

    extra, name, says = BAD_OPTIONS[row]
    parameter = extra[0].removeprefix("--").replace("-", "_")
    value = float(extra[1]) if parameter == "gamma" else extra[1]
    value = int(value) if parameter == "tile_batch" else value
    with pytest.raises(ParameterError) as caught:
        TransferConfig(**{parameter: value})
    assert caught.value.parameter == parameter and "--" not in str(caught.value)
    rc, _, err = _transfer(capsys, assets, *extra, out=tmp_path / "out")
    line = _refused(rc, err, name=name, says=says)
    assert line.startswith(f"error: {name} ") and "=" not in line, line
    assert parameter not in line.replace(name, ""), line  # only ever spelt as the flag


def test_parameter_errors_are_translated_into_flags():
    from swatch.cli.root import parameter_error_line
    from swatch.errors import ParameterError

    e = ParameterError("tile_batch", "must be ≥ 1, got 0", fix="use tile_batch=1")
    assert parameter_error_line(e) == "error: --tile-batch must be ≥ 1, got 0 — use --tile-batch 1"
    e = ParameterError("device", "cuda was asked for", fix="use device='cpu'")
    assert parameter_error_line(e) == "error: --device cuda was asked for — use --device cpu"
    e = ParameterError(
        "overlap", "must be in [0, tile), got 512", fix="use overlap=256 with tile=512"
    )
    assert parameter_error_line(e).endswith("— use --overlap 256 with --tile 512")
    assert parameter_error_line(ParameterError("seed", "is odd")) == "error: --seed is odd"


@pytest.mark.skipif(torch.cuda.is_available(), reason="needs a machine without CUDA")
def test_cuda_without_a_gpu_is_refused(capsys, assets, tmp_path):
    out = tmp_path / "out"
    rc, _, err = _transfer(capsys, assets, "--device", "cuda", out=out)
    _refused(rc, err, name="--device cuda", says="— use --device cpu", out=out)


# ---------------------------------------------------------------------- interrupts (real SIGINT)
_INTERRUPT_WRAPPER = textwrap.dedent(
    """
    # Runs `swatch` with a hook that signals (by creating a marker file) when the phase under
    # test has started, then waits there for the test's SIGINT.
    import os, signal, sys, time
    # A shell that starts a job in the background (`cmd &`, CI runners) hands it SIGINT ignored,
    # and Python then installs no KeyboardInterrupt handler; a terminal user's Ctrl-C is this:
    signal.signal(signal.SIGINT, signal.default_int_handler)
    import torch
    torch.set_num_threads(1)
    import swatch.methods.net as net_method
    import swatch.tiling as tiling
    import swatch.train.finetune as finetune_module
    from swatch.train.losses import make_loss
    finetune_module.make_loss = lambda **kw: make_loss()
    marker, phase = os.environ["SWATCH_TEST_MARKER"], os.environ["SWATCH_TEST_PHASE"]

    def arrive():
        open(marker, "w").close()
        time.sleep(120)  # interrupted here

    if phase == "finetune":
        real = net_method.finetune
        def finetune(model, exemplars, cfg, on_step=None, **kw):
            def step(i, loss):
                if on_step is not None:
                    on_step(i, loss)
                arrive()
            return real(model, exemplars, cfg, on_step=step, **kw)
        net_method.finetune = finetune
    else:  # one pass over the whole photo or tiles, whichever the net method runs
        def slowed(real):
            def infer(predict, *a, **kw):
                def slow(batch):
                    maps = predict(batch)
                    arrive()
                    return maps
                return real(slow, *a, **kw)
            return infer
        tiling.predict_tiled = slowed(tiling.predict_tiled)
        tiling.predict_whole = slowed(tiling.predict_whole)
    from swatch.cli import main
    sys.exit(main(sys.argv[1:]))
    """
)


@pytest.mark.parametrize("phase", ["finetune", "inference"])
def test_ctrl_c_leaves_the_earlier_result_and_no_partial_folder(assets, tmp_path, phase):
    out = tmp_path / "out"
    sentinel = _earlier_result(out)
    wrapper = tmp_path / "run_swatch.py"
    wrapper.write_text(_INTERRUPT_WRAPPER)
    marker = tmp_path / "started"
    env = {
        **os.environ,
        "SWATCH_TEST_MARKER": str(marker),
        "SWATCH_TEST_PHASE": phase,
        "OMP_NUM_THREADS": "1",
    }
    iterations = "50" if phase == "finetune" else "0"
    cmd = [sys.executable, str(wrapper), "transfer", str(assets.photo), "-e", str(assets.exemplar)]
    cmd += ["-o", str(out), "--method", "net", "--weights", str(assets.weights)]
    cmd += ["--iterations", iterations, "--force"]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not marker.exists():
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "the phase under test never started"
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == EXIT_INTERRUPTED, err
    assert "Traceback" not in err, err
    assert "interrupted: no output was written" in err
    _assert_untouched(out, sentinel)


def test_ctrl_c_while_writing_leaves_the_earlier_result(capsys, assets, tmp_path, monkeypatch):
    out = tmp_path / "out"
    sentinel = _earlier_result(out)
    real = swatch.materials.encode_image
    calls = {"n": 0}

    def interrupted(*a, **k):
        calls["n"] += 1
        if calls["n"] == 3:  # after two maps are written into the staging folder
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(swatch.materials, "encode_image", interrupted)
    # One encoder thread, so the count does not depend on thread timing: the thread that was
    # interrupted stops the queue itself before it could take the next map. (Side by side, no
    # write begins after a failure either: tests/test_materials.py.)
    monkeypatch.setattr(swatch.materials, "_map_encoders", lambda: ThreadPoolExecutor(1))
    rc, _, err = _transfer(capsys, assets, "--force", out=out, iterations=0)
    assert rc == EXIT_INTERRUPTED and "Traceback" not in err
    assert calls["n"] == 3  # the three maps after it were never begun
    _assert_untouched(out, sentinel)


# ---------------------------------------------------------------------- full disk
def _full_disk_after(n: int, real):
    calls = {"n": 0}

    def write(*a, **k):
        calls["n"] += 1
        if calls["n"] > n:
            raise ENOSPC
        return real(*a, **k)

    return write


@pytest.mark.parametrize("earlier", [False, True], ids=["new", "replacing"])
def test_full_disk_while_writing_the_material(capsys, assets, tmp_path, monkeypatch, earlier):
    out = tmp_path / "out"
    sentinel = _earlier_result(out) if earlier else None
    monkeypatch.setattr(
        swatch.materials, "encode_image", _full_disk_after(2, swatch.materials.encode_image)
    )
    rc, _, err = _transfer(capsys, assets, *(["--force"] if earlier else []), out=out)
    line = _refused(rc, err, name=out, says="No space left on device — check free", out=None)
    assert ".staging-" not in line  # names the user's output, not the deleted staging folder
    if earlier:
        _assert_untouched(out, sentinel)
    else:
        assert not out.exists() and _leftovers(out) == []


def test_full_disk_while_publishing_puts_the_earlier_result_back(
    capsys, assets, tmp_path, monkeypatch
):
    out = tmp_path / "out"
    sentinel = _earlier_result(out)
    real = os.replace

    def replace(src, dst, *a, **k):
        if Path(dst) == out and Path(src).name == "result":  # the staged folder moving in
            raise ENOSPC
        return real(src, dst, *a, **k)

    monkeypatch.setattr(swatch.outputs.os, "replace", replace)
    rc, _, err = _transfer(capsys, assets, "--force", out=out, iterations=0)
    _refused(rc, err, name=out, says="No space left on device")
    _assert_untouched(out, sentinel)


def test_full_disk_while_saving_finetuned_weights(capsys, assets, tmp_path, monkeypatch):
    monkeypatch.setattr(
        swatch.net.weights, "save_file", _full_disk_after(0, swatch.net.weights.save_file)
    )
    w = tmp_path / "ft.safetensors"
    rc, _, err = _transfer(capsys, assets, "--save-finetuned", w, out=tmp_path / "out")
    _refused(rc, err, name=w, says="could not write the weights: No space left on device — check")
    assert not w.exists() and not w.with_suffix(".json").exists()
    assert _leftovers(w) == []


def test_full_disk_while_rendering(capsys, tmp_material, tmp_path, monkeypatch):
    mat = tmp_material("generic")
    monkeypatch.setattr(
        swatch.images.encode, "encode_image", _full_disk_after(0, swatch.images.encode.encode_image)
    )
    target = tmp_path / "r.png"
    rc, _, err = _cli(capsys, "render", mat.path, "-o", target)
    _refused(rc, err, name=target, says="No space left on device — check free space", out=target)


def test_full_disk_while_synthesising(capsys, tmp_path, monkeypatch):
    monkeypatch.setattr(
        swatch.materials, "encode_image", _full_disk_after(3, swatch.materials.encode_image)
    )
    out = tmp_path / "synth"
    rc, _, err = _cli(capsys, "synth", "-o", out, "--count", "2", "--size", "16")
    _refused(rc, err, name="synth", says="No space left on device", out=out)


# ---------------------------------------------------------------------- the other commands
def _yaml(d: Path, text: str) -> Path:
    (d / "c.yaml").write_text(text)
    return d / "c.yaml"


def _other_rows():
    """(command args builder, name in the message, what it says) for every other command."""

    def material(d: Path, tmp_material) -> Path:
        return tmp_material("generic").path

    return {
        "render-missing-material": (
            lambda d, m: ["render", d / "nope", "-o", d / "r.png"],
            "nope",
            "no such material folder — check the path",
        ),
        "render-unknown-scene": (
            lambda d, m: ["render", material(d, m), "-o", d / "r.png", "--scene", "studio"],
            "--scene",
            "is not one of 'ambient', 'flash'",
        ),
        "render-bad-light": (
            lambda d, m: ["render", material(d, m), "-o", d / "r.png", "--light", "0,2"],
            "--light",
            "three comma-separated numbers",
        ),
        "render-unknown-extension": (
            lambda d, m: ["render", material(d, m), "-o", d / "r.bmp"],
            "r.bmp",
            "— use .png, .jpg or .tif",
        ),
        "synth-existing-output": (
            lambda d, m: (d / "s").mkdir() or ["synth", "-o", d / "s", "--count", "1"],
            "s",
            "— pass --force",
        ),
        "synth-zero-count": (
            lambda d, m: ["synth", "-o", d / "s", "--count", "0"],
            "--count",
            "must be >= 1",
        ),
        "synth-unknown-family": (
            lambda d, m: ["synth", "-o", d / "s", "--family", "plaid"],
            "--family",
            "'plaid' is not one of 'stone',",
        ),
        "pretrain-missing-config": (
            lambda d, m: ["pretrain", d / "nope.yaml"],
            "nope.yaml",
            "config file not found — check the path",
        ),
        "pretrain-invalid-yaml": (
            lambda d, m: ["pretrain", _yaml(d, "steps: [1, 2\n")],
            "c.yaml",
            "not valid YAML",
        ),
        "pretrain-not-a-mapping": (
            lambda d, m: ["pretrain", _yaml(d, "42\n")],
            "c.yaml",
            ("must be a mapping", "— write one 'key: value' per line"),
        ),
        "pretrain-wrong-type": (
            lambda d, m: ["pretrain", _yaml(d, "steps: many\n")],
            "c.yaml",
            "'steps' must be a int, got 'many' — e.g. steps: 20000",
        ),
        "pretrain-bad-value": (
            lambda d, m: ["pretrain", _yaml(d, "crop_size: 300\n")],
            "c.yaml",
            ("multiple of 256", "— edit that value"),
        ),
        "demo-existing-output": (
            lambda d, m: (d / "demo").mkdir() or ["demo", "-o", d / "demo"],
            "demo",
            "already exists — pass --force",
        ),
        "demo-negative-iterations": (
            lambda d, m: ["demo", "-o", d / "demo", "--iterations", "-5"],
            "--iterations",
            "— use --iterations 0",
        ),
        "export-unknown-format": (
            lambda d, m: ["export", material(d, m), "--format", "fbx", "-o", d / "e"],
            "fbx",
            "is not one of 'gltf',",
        ),
        "export-existing-output": (
            lambda d, m: (
                (d / "e").mkdir() or ["export", material(d, m), "--format", "unreal", "-o", d / "e"]
            ),
            "e",
            "— pass --force",
        ),
        "view-missing-material": (
            lambda d, m: ["view", d / "nope", "--no-open"],
            "nope",
            "no such material folder",
        ),
        "view-existing-page": (
            lambda d, m: (
                (d / "v.html").write_text("x")
                and ["view", material(d, m), "-o", d / "v.html", "--no-open"]
            ),
            "v.html",
            "— pass --force",
        ),
        "preview-existing-output": (
            lambda d, m: (
                (d / "p.gif").write_text("x") and ["preview", material(d, m), "-o", d / "p.gif"]
            ),
            "p.gif",
            "— pass --force",
        ),
        "capture-existing-output": (
            lambda d, m: (d / "cap").mkdir() or ["capture", d / "flash.jpg", "-o", d / "cap"],
            "cap",
            "already exists — pass --force",
        ),
        "capture-missing-photo": (
            lambda d, m: ["capture", d / "flash.jpg", "-o", d / "cap"],
            "flash.jpg",
            "no such file — check the path",
        ),
        "evaluate-unknown-condition": (
            lambda d, m: ["evaluate", material(d, m), "-o", d / "ev", "--conditions", "ours,best"],
            "best",
            "— choose from",
        ),
        "evaluate-existing-output": (
            lambda d, m: (d / "ev").mkdir() or ["evaluate", material(d, m), "-o", d / "ev"],
            "ev",
            "already exists — pass --force",
        ),
        "info-missing": (
            lambda d, m: ["info", d / "nope"],
            "nope",
            "— check the path",
        ),
    }


OTHER_ROWS = _other_rows()


@pytest.mark.parametrize("row", sorted(OTHER_ROWS))
def test_other_commands_refuse_bad_input_in_one_line(capsys, tmp_material, tmp_path, row):
    build, name, says = OTHER_ROWS[row]
    before = set(tmp_path.iterdir())
    args = build(tmp_path, tmp_material)
    made = set(tmp_path.iterdir()) - before  # inputs the row created (material, yaml, ...)
    rc, _, err = _cli(capsys, *args)
    _refused(rc, err, name=name, says=says)
    assert set(tmp_path.iterdir()) - before == made, "the failing command wrote something"


# ---------------------------------------------------------------------- capture
def _flash_photo(d: Path) -> Path:
    Image.fromarray(_noise(PHOTO_SIZE, PHOTO_SIZE)).save(d / "flash.png")
    return d / "flash.png"


def _ambient_weights(d: Path, assets: Assets) -> Path:
    torch.manual_seed(0)
    return save_weights(SvbrdfUNet(NetConfig(ngf=4)), d / "amb.safetensors", {"scene": "ambient"})


def _corrupt_weights(d: Path, assets: Assets) -> Path:
    w = _weights_copy(assets, d)
    _cut(w)
    return w


# row: (photo maker, weights maker or None (the tiny test net), extra options, name, says)
CAPTURE_ROWS = {
    "zero-byte-photo": (_zero_byte, None, [], "photo.png", "empty file) — re-export"),
    "truncated-photo": (_truncated_jpeg, None, [], "photo.jpg", "truncated or not an image"),
    "1x1-photo": (_one_pixel, None, [], "photo.png", "too small to hold a texture — pass a"),
    "nan-photo": (_inf_tiff, None, [], "photo.tif", ("NaN or infinite values", "— fix or re-")),
    "size-zero": (_flash_photo, None, ["--size", "0"], "--size", "— use --size 256"),
    "size-negative": (_flash_photo, None, ["--size", "-256"], "--size", "positive multiple"),
    "size-not-multiple": (
        _flash_photo,
        None,
        ["--size", "300"],
        "--size",
        ("multiple of 256, got 300", "— use --size"),
    ),
    "exposure-nan": (_flash_photo, None, ["--exposure", "nan"], "--exposure", "— use --exposure 0"),
    "exposure-overflow": (_flash_photo, None, ["--exposure", "5000"], "--exposure", "within ±16"),
    "refine-steps-zero": (
        _flash_photo,
        None,
        ["--refine", "--refine-steps", "0"],
        "--refine-steps",
        "— use --refine-steps 300",
    ),
    "ambient-weights": (
        _flash_photo,
        _ambient_weights,
        [],
        "amb.safetensors",
        "'ambient' scene, not flash — use weights/flash",
    ),
    "corrupt-weights": (
        _flash_photo,
        _corrupt_weights,
        [],
        "w.safetensors",
        "corrupt or truncated",
    ),
}


@pytest.mark.parametrize("row", sorted(CAPTURE_ROWS))
def test_capture_refuses_bad_input_in_one_line(capsys, assets, tmp_path, row):
    make_photo, make_weights, extra, name, says = CAPTURE_ROWS[row]
    photo = make_photo(tmp_path)
    weights = assets.weights if make_weights is None else make_weights(tmp_path, assets)
    out = tmp_path / "exemplar"
    rc, _, err = _cli(capsys, "capture", photo, "-o", out, "--weights", weights, *extra)
    _refused(rc, err, name=name, says=says, out=out)


def test_full_disk_while_capturing_keeps_the_earlier_exemplar(
    capsys, assets, tmp_path, monkeypatch
):
    out = tmp_path / "exemplar"
    sentinel = _earlier_result(out)
    monkeypatch.setattr(
        swatch.materials, "encode_image", _full_disk_after(2, swatch.materials.encode_image)
    )
    photo = _flash_photo(tmp_path)
    rc, _, err = _cli(capsys, "capture", photo, "-o", out, "--weights", assets.weights, "--force")
    _refused(rc, err, name=out, says="No space left on device — check free")
    _assert_untouched(out, sentinel)


def test_ctrl_c_while_capturing_leaves_no_folder(capsys, assets, tmp_path, monkeypatch):
    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(swatch.capture, "refine", interrupted)
    out = tmp_path / "exemplar"
    photo = _flash_photo(tmp_path)
    rc, _, err = _cli(capsys, "capture", photo, "-o", out, "--weights", assets.weights, "--refine")
    assert rc == EXIT_INTERRUPTED and "Traceback" not in err
    assert "interrupted: no output was written" in err
    assert not out.exists() and _leftovers(out) == []


# ---------------------------------------------------------------------- command-line usage
# Typer's own parsing errors (missing or mistyped options) must end the same way: exit 2, the
# option named, no traceback. They once crashed in main() itself (typer >= 0.2x vendors click,
# so `import click` failed there and every usage error became a ModuleNotFoundError traceback).
USAGE_ROWS = {
    "transfer-no-output": (["transfer", "photo.png", "-e", "ex"], "'-o' / '--output'"),
    "transfer-no-exemplar": (["transfer", "photo.png", "-o", "out"], "'-e' / '--exemplar'"),
    "transfer-no-photo": (["transfer"], "Missing argument"),
    "iterations-not-a-number": (
        ["transfer", "p.png", "-e", "ex", "-o", "out", "--iterations", "many"],
        "Invalid value for '--iterations'",
    ),
    "unknown-option": (["transfer", "p.png", "-e", "ex", "-o", "out", "--colour"], "--colour"),
    "unknown-command": (["transfr", "p.png"], "No such command 'transfr'"),
    "capture-no-photo": (["capture", "-o", "ex"], "Missing argument"),
    "demo-no-output": (["demo"], "'-o' / '--output'"),
}


@pytest.mark.parametrize("row", sorted(USAGE_ROWS))
def test_usage_errors_exit_2_without_a_traceback(capsys, tmp_path, monkeypatch, row):
    monkeypatch.chdir(tmp_path)  # relative outputs land here, where nothing may appear
    args, says = USAGE_ROWS[row]
    rc, out, err = _cli(capsys, *args)
    assert rc == EXIT_USER_ERROR, err
    assert "Traceback" not in err + out
    assert says in err, err
    assert list(tmp_path.iterdir()) == []


def test_a_real_process_reports_a_usage_error_without_a_traceback(tmp_path):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "swatch", "transfer", str(tmp_path / "p.png"), "-e", "ex"]
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert res.returncode == EXIT_USER_ERROR, res.stderr
    assert "Traceback" not in res.stderr and "'-o' / '--output'" in res.stderr, res.stderr
    assert list(tmp_path.iterdir()) == []


def test_a_real_process_prints_one_line_and_no_traceback(tmp_path):
    """The rows above call ``main`` in-process; this one checks the installed entry point."""
    photo = tmp_path / "photo.png"
    photo.write_bytes(b"")
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    exemplar = tmp_path / "exemplar"  # apart from -o: an output inside an input is refused
    exemplar.mkdir()
    cmd = [sys.executable, "-m", "swatch", "transfer", str(photo), "-e", str(exemplar)]
    res = subprocess.run(
        [*cmd, "-o", str(tmp_path / "out")], env=env, capture_output=True, text=True, timeout=120
    )
    assert res.returncode == EXIT_USER_ERROR
    lines = res.stderr.strip().splitlines()
    # Besides the error, only the final state of the progress display (fine-tune, tiles).
    assert [line for line in lines if not line.startswith(("fine-tune ", "tiles "))] == [
        f"error: {photo}: file is truncated or not an image (empty file) — re-export or re-download it"
    ], res.stderr
    assert res.stdout == ""
