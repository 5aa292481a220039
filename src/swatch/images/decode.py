"""Decoding any image file into its samples or a float32 array: the one image reader.

:func:`read_image` / :func:`read_image_with_info` decode PNG (8 and **16** bit), JPEG, TIFF
(integer and float), EXR (when the optional ``OpenEXR`` package is installed) and whatever
else Pillow reads, apply the EXIF orientation and return float32 ``H×W×C`` with C ∈ {1, 3}.
Integer files are scaled to [0, 1]; float files (EXR, float TIFF) are returned as stored.
:func:`read_samples` is their first half, the stored samples unscaled (optionally with alpha
kept, as textures need it).

Decisions worth knowing:

* 16-bit PNGs are decoded by :func:`swatch.images.png.decode_png16` (Pillow reduces 16-bit
  RGB(A) to 8 bits); Pillow still reads their metadata.
* Alpha is dropped (``ImageInfo.had_alpha`` records it; callers log a warning), gray + alpha
  becomes gray, and more than four channels is an error.
* CMYK files (print JPEGs) are converted to RGB with Pillow's uncalibrated formula and a
  logged warning: better an approximate photo than a refusal, and the warning says why the
  colours may be off.
* Images larger than :data:`MAX_SIDE` px on a side or :data:`swatch.defaults.MAX_PIXELS` in
  total (the largest photo swatch accepts) are refused before decoding (decompression bombs);
  Pillow's own bomb guard (≈179 MP) applies to the formats Pillow decodes and is reported the
  same way.
* Warnings go through :mod:`logging` (logger ``swatch.images.decode``), so the CLI and tests can
  route or capture them.
"""

from __future__ import annotations

import io
import logging
import os
import struct
import warnings
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from swatch.defaults import MAX_PIXELS, MAX_PIXELS_LABEL
from swatch.errors import SwatchError
from swatch.extras import require
from swatch.images.png import PNG_HEADER_SIZE, decode_png16, png_header

logger = logging.getLogger(__name__)

MAX_SIDE = 20000
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".exr", ".webp", ".bmp", ".tga")
_NOT_AN_IMAGE = "file is truncated or not an image"
_NOT_AN_IMAGE_FIX = "re-export or re-download it"
_EXR_MAGIC = b"\x76\x2f\x31\x01"
_TIFF_MAGICS = (b"II*\x00", b"MM\x00*", b"II+\x00", b"MM\x00+")
_ORIENTATION_TAG = 0x0112
_ICC_TIFF_TAG = 34675
# Errors the decoders raise on corrupt or truncated data (Pillow uses all of these).
_DECODE_ERRORS = (
    OSError,
    SyntaxError,
    ValueError,
    EOFError,
    struct.error,
    zlib.error,
    KeyError,
    IndexError,
)


@dataclass
class ImageInfo:
    """What :func:`read_image_with_info` found in a file.

    Attributes:
        path: the file.
        format: container format: ``"PNG"``, ``"JPEG"``, ``"TIFF"``, ``"EXR"``, ...
        width: width after the EXIF orientation was applied.
        height: height after the EXIF orientation was applied.
        channels: channels stored in the file (before alpha was dropped).
        bits: bits per channel as stored (8, 16, 32; 16 or 32 for float files).
        is_float: True for floating-point files (EXR, float TIFF): linear, not scaled.
        mode: the decoder's description of the pixel layout (e.g. ``"RGB;16"``, ``"L"``).
        had_alpha: an alpha channel was present and has been dropped.
        had_icc: an ICC profile was embedded (it is never applied).
        icc_description: the profile's description, when Pillow can read it.
        orientation: the EXIF orientation tag (1 = none) that was applied.
        notes: conversions made while decoding (CMYK → RGB, palette, multi-page ...).
    """

    path: Path
    format: str
    width: int
    height: int
    channels: int
    bits: int
    is_float: bool
    mode: str
    had_alpha: bool = False
    had_icc: bool = False
    icc_description: str | None = None
    orientation: int = 1
    notes: list[str] = field(default_factory=list)


def _not_an_image(path: Path, detail: str | None = None) -> SwatchError:
    msg = _NOT_AN_IMAGE if not detail else f"{_NOT_AN_IMAGE} ({detail})"
    return SwatchError(msg, path=path, fix=_NOT_AN_IMAGE_FIX)


def check_size(path: Path, width: int, height: int) -> None:
    if width <= 0 or height <= 0:
        raise _not_an_image(path, f"size {width}x{height}")
    if max(width, height) > MAX_SIDE or width * height > MAX_PIXELS:
        raise SwatchError(
            f"image is {width}x{height} px, larger than the limit of {MAX_SIDE} px per side "
            f"and {MAX_PIXELS_LABEL} in all (decompression-bomb guard)",
            path=path,
            fix="downscale or crop it first",
        )


def _check_input_file(path: Path) -> None:
    if not path.exists():
        raise SwatchError("no such file", path=path, fix="check the path")
    if path.is_dir():
        raise SwatchError(
            "is a folder, expected an image file", path=path, fix="pass the image file itself"
        )
    if path.stat().st_size == 0:
        raise _not_an_image(path, "empty file")


def apply_orientation(arr: np.ndarray, orientation: int) -> np.ndarray:
    """Apply an EXIF orientation tag (1–8) to an ``H×W[×C]`` array, as viewers display it.

    ``PIL.ImageOps.exif_transpose`` does this for Pillow images only; here it has to act on the
    arrays every decoder returns (tifffile, libpng through imagecodecs, OpenEXR, Pillow), after
    16-bit and float samples were scaled, so the eight cases are spelled out once.
    """
    if orientation == 2:
        return arr[:, ::-1]
    if orientation == 3:
        return arr[::-1, ::-1]
    if orientation == 4:
        return arr[::-1]
    if orientation == 5:
        return arr.swapaxes(0, 1)
    if orientation == 6:
        return np.rot90(arr, -1)
    if orientation == 7:
        return arr.swapaxes(0, 1)[::-1, ::-1]
    if orientation == 8:
        return np.rot90(arr, 1)
    return arr


def _scale_to_unit(arr: np.ndarray, path: Path) -> tuple[np.ndarray, int, bool]:
    """Integer samples → float32 in [0, 1]; floats kept. Returns ``(array, bits, is_float)``."""
    kind = arr.dtype.kind
    if kind == "b":
        return arr.astype(np.float32), 1, False
    if kind == "u":
        bits = arr.dtype.itemsize * 8
        return np.divide(arr, np.float32(2**bits - 1), dtype=np.float32), bits, False
    if kind == "f":
        bits = arr.dtype.itemsize * 8
        out = arr.astype(np.float32)
        if not np.isfinite(out).all():
            bad = int((~np.isfinite(out)).sum())
            raise SwatchError(
                f"contains NaN or infinite values ({bad} samples)",
                path=path,
                fix="fix or re-export the image with finite values",
            )
        return out, bits, True
    raise SwatchError(
        f"has unsupported sample type {arr.dtype} (signed integers)",
        path=path,
        fix="re-save it as an 8/16-bit unsigned or float image",
    )


def _fold_channels(arr: np.ndarray, path: Path, alpha: bool = False) -> tuple[np.ndarray, bool]:
    """Normalise to ``H×W×C`` with C ∈ {1, 3} (with ``alpha``, C ∈ {1, 2, 3, 4}: alpha kept).
    Returns ``(array, had_alpha)``."""
    if arr.ndim == 2:
        arr = arr[:, :, None]
    if arr.ndim != 3:
        raise SwatchError(
            f"has array shape {list(arr.shape)}, expected a single 2D image",
            path=path,
            fix="save one image per file",
        )
    c = arr.shape[2]
    if c == 1 or c == 3:
        return arr, False
    if alpha and c in (2, 4):
        return arr, True
    if c == 2:  # gray + alpha
        return arr[:, :, :1], True
    if c == 4:
        return arr[:, :, :3], True
    raise SwatchError(
        f"has {c} channels; expected gray, gray+alpha, RGB or RGBA",
        path=path,
        fix="export the image with at most 4 channels",
    )


# How ImageInfo.mode names a 16-bit PNG by its channels (gray as Pillow names it).
_PNG16_MODES = {1: "I;16", 2: "LA;16", 3: "RGB;16", 4: "RGBA;16"}


def _file_head(path: Path, size: int) -> bytes:
    with open(path, "rb") as fh:
        return fh.read(size)


# ---------------------------------------------------------------------- Pillow
def _rawmode(im) -> str:
    """The raw pixel layout of a not-yet-loaded Pillow image (e.g. ``"RGB;16B"``), or ``""``."""
    if not getattr(im, "tile", None):
        return ""
    args = im.tile[0].args if hasattr(im.tile[0], "args") else im.tile[0][3]
    if isinstance(args, str):
        return args
    return args[0] if args and isinstance(args[0], str) else ""


def _pillow_int32(im, path: Path, rawmode: str) -> np.ndarray:
    """Pillow's 32-bit integer mode ``I``: 16-bit samples where they fit, else unsigned 32-bit."""
    arr = np.asarray(im)
    if "16" in rawmode or (
        arr.size and arr.min() >= 0 and arr.max() <= 65535 and im.format == "PNG"
    ):
        return arr.astype(np.uint16)
    if arr.size and arr.min() < 0:
        raise SwatchError(
            "has signed 32-bit samples", path=path, fix="re-save it as 16-bit or float"
        )
    return arr.astype(np.uint32)


def _pillow_converted(im, path: Path, info: ImageInfo) -> np.ndarray:
    """A Pillow mode that is not read as stored, converted to RGB(A) or L(A)."""
    mode = im.mode
    if mode == "1":
        return np.asarray(im.convert("L"))
    if mode in ("P", "PA"):
        transparent = mode == "PA" or "transparency" in im.info
        info.notes.append("palette image expanded")
        return np.asarray(im.convert("RGBA" if transparent else "RGB"))
    if mode == "CMYK":
        info.notes.append("CMYK converted to RGB without colour management (colours approximate)")
        logger.warning(
            "%s: CMYK image converted to RGB without colour management; colours are approximate "
            "— save it as RGB for exact colours",
            path,
        )
        return np.asarray(im.convert("RGB"))
    if mode in ("RGBX", "YCbCr", "LAB", "HSV"):
        return np.asarray(im.convert("RGB"))
    if mode in ("RGBa", "La"):
        return np.asarray(im.convert("RGBA" if mode == "RGBa" else "LA"))
    try:
        converted = im.convert("RGB")
    except (ValueError, OSError) as e:
        raise SwatchError(
            f"has unsupported pixel mode {mode!r}", path=path, fix="re-save it as RGB"
        ) from e
    info.notes.append(f"pixel mode {mode} converted to RGB")
    return np.asarray(converted)


def _pillow_pixels(im, path: Path, info: ImageInfo, rawmode: str) -> np.ndarray:
    """Decode a Pillow image into an integer or float array, filling ``info``."""
    mode = im.mode
    info.mode = mode
    if im.format == "PNG" and png_header(_file_head(path, PNG_HEADER_SIZE))[2] == 16:
        arr = decode_png16(path.read_bytes())
        if arr is not None:
            info.mode = _PNG16_MODES[arr.shape[2]]
            return arr
    if mode in ("I;16", "I;16B", "I;16L", "I;16N"):
        return np.asarray(im).astype(np.uint16)
    if mode == "I":
        return _pillow_int32(im, path, rawmode)
    if mode == "F":
        return np.asarray(im).astype(np.float32)
    if mode in ("L", "RGB", "LA", "RGBA"):
        return np.asarray(im)
    return _pillow_converted(im, path, info)


def _icc_description(icc: bytes) -> str | None:
    try:
        from PIL import ImageCms

        return ImageCms.getProfileDescription(ImageCms.ImageCmsProfile(io.BytesIO(icc))).strip()
    except Exception:  # noqa: BLE001 - a broken profile is ignored like any other
        return None


def _read_pillow(path: Path) -> tuple[np.ndarray, ImageInfo]:
    from PIL import Image, UnidentifiedImageError

    with warnings.catch_warnings():
        # We apply our own size guard; Pillow's warning would only repeat it.
        warnings.simplefilter("ignore", Image.DecompressionBombWarning)
        # Pillow's default (≈ 179 MP) would refuse photos the tiler handles (16k² = 268 MP);
        # our own guard (check_size) applies, and Pillow's error stays for > 2·MAX_PIXELS.
        Image.MAX_IMAGE_PIXELS = max(Image.MAX_IMAGE_PIXELS or 0, MAX_PIXELS)
        try:
            im = Image.open(path)
        except Image.DecompressionBombError as e:
            raise SwatchError(
                f"image is too large to decode safely ({e})".replace(
                    ", could be decompression bomb DOS attack.", ""
                ),
                path=path,
                fix="downscale or crop it first",
            ) from None
        except (UnidentifiedImageError, *_DECODE_ERRORS):
            raise _not_an_image(path) from None
        with im:
            check_size(path, im.width, im.height)
            rawmode = _rawmode(im)  # before getexif(), which may load (and so clear) the tiles
            info = ImageInfo(
                path, im.format or "?", im.width, im.height, len(im.getbands()), 8, False, im.mode
            )
            icc = im.info.get("icc_profile")
            if icc:
                info.had_icc = True
                info.icc_description = _icc_description(icc)
            try:
                info.orientation = int(im.getexif().get(_ORIENTATION_TAG, 1) or 1)
            except Exception:  # noqa: BLE001 - corrupt EXIF must not stop the photo from loading
                info.orientation = 1
            try:
                arr = _pillow_pixels(im, path, info, rawmode)
            except SwatchError:
                raise
            except _DECODE_ERRORS:
                raise _not_an_image(path) from None
    return arr, info


# ---------------------------------------------------------------------- TIFF (tifffile)
def _read_tiff(path: Path) -> tuple[np.ndarray, ImageInfo] | None:
    """Read the first page with tifffile; None means "let Pillow try" (e.g. LZW without imagecodecs)."""
    import tifffile

    try:
        tif = tifffile.TiffFile(path)
    except Exception:  # noqa: BLE001 - tifffile raises many types; Pillow gets a second opinion
        return None
    with tif:
        if not tif.pages:
            raise _not_an_image(path, "no pages")
        page = tif.pages[0]
        shape = page.shape
        axes = page.axes
        try:
            h, w = shape[axes.index("Y")], shape[axes.index("X")]
        except ValueError:
            return None
        check_size(path, w, h)
        photometric = int(page.photometric)
        # 0 MINISWHITE, 1 MINISBLACK, 2 RGB; others (palette, CMYK, YCbCr, ...) go to Pillow.
        if photometric not in (0, 1, 2):
            return None
        try:
            arr = page.asarray()
        except Exception:  # noqa: BLE001 - compression tifffile cannot decode without imagecodecs
            if page.bitspersample > 8 and (len(shape) > 2):
                raise SwatchError(
                    f"{page.bitspersample}-bit TIFF with {page.compression.name} compression needs "
                    "the imagecodecs package",
                    path=path,
                    fix="pip install imagecodecs, or re-save it uncompressed or with zlib",
                ) from None
            return None
        if "S" in axes and axes.index("S") < axes.index("Y"):  # planar: S Y X
            arr = np.moveaxis(arr, axes.index("S"), -1)
        arr = np.squeeze(arr) if arr.ndim > 3 else arr
        tags = page.tags
        info = ImageInfo(
            path,
            "TIFF",
            w,
            h,
            1 if arr.ndim == 2 else arr.shape[-1],
            page.bitspersample,
            arr.dtype.kind == "f",
            f"{axes} {arr.dtype}",
        )
        icc_tag = tags.get(_ICC_TIFF_TAG)
        if icc_tag is not None:
            info.had_icc = True
            info.icc_description = _icc_description(bytes(icc_tag.value))
        orient = tags.get("Orientation")
        if orient is not None:
            info.orientation = int(orient.value)
        if len(tif.pages) > 1:
            info.notes.append(f"first of {len(tif.pages)} pages read")
        if photometric == 0 and arr.dtype.kind in "ub":
            arr = (np.iinfo(arr.dtype).max - arr) if arr.dtype.kind == "u" else ~arr
            info.notes.append("min-is-white inverted")
    return arr, info


# ---------------------------------------------------------------------- EXR
def _read_exr(path: Path, alpha: bool = False) -> tuple[np.ndarray, ImageInfo]:
    openexr = require(
        "OpenEXR",
        "exr",
        "reading EXR files",
        path=path,
        fix="pip install openexr, or convert the file to a float TIFF or 16-bit PNG",
    )
    try:
        with openexr.File(str(path), header_only=True) as f:
            (x0, y0), (x1, y1) = (tuple(int(v) for v in p) for p in f.header()["dataWindow"])
        check_size(path, x1 - x0 + 1, y1 - y0 + 1)
        with openexr.File(str(path), separate_channels=True) as f:
            channels = {name: ch.pixels for name, ch in f.channels().items()}
    except SwatchError:
        raise
    except Exception:  # noqa: BLE001 - the bindings raise RuntimeError for anything unreadable
        raise _not_an_image(path) from None
    names = list(channels)
    # Pick R, G, B (optionally in a layer "name.R"), else Y, else a single channel.
    chosen: list[str] | None = None
    for prefix in [""] + sorted({n.rsplit(".", 1)[0] + "." for n in names if "." in n}):
        rgb = [f"{prefix}{c}" for c in "RGB"]
        if all(c in channels for c in rgb):
            chosen = rgb
            break
    if chosen is None:
        if "Y" in channels:
            chosen = ["Y"]
        elif len([n for n in names if not n.endswith("A")]) == 1:
            chosen = [n for n in names if not n.endswith("A")]
        else:
            raise SwatchError(
                f"has EXR channels {names}, none of them R, G, B or Y",
                path=path,
                fix="export the image with RGB channels",
            )
    had_alpha = any(n == "A" or n.endswith(".A") for n in names)
    layer = chosen[0].rpartition(".")[0]
    alpha_name = f"{layer}.A" if layer else "A"
    kept = chosen + [alpha_name] if alpha and alpha_name in channels else chosen
    arr = np.stack([channels[c] for c in kept], axis=-1)
    if arr.dtype.kind == "u":
        raise SwatchError("has integer EXR channels", path=path, fix="export it as half or float")
    info = ImageInfo(
        path,
        "EXR",
        arr.shape[1],
        arr.shape[0],
        len(chosen) + (1 if had_alpha else 0),
        arr.dtype.itemsize * 8,
        True,
        "+".join(chosen),
        had_alpha=had_alpha,
    )
    return arr, info


# ---------------------------------------------------------------------- public readers
def read_samples(
    path: str | os.PathLike, memmap: bool = False, alpha: bool = False
) -> tuple[np.ndarray, ImageInfo]:
    """Decode an image into its stored samples, ``H×W×C`` (C ∈ {1, 3}), oriented, unscaled.

    The first half of :func:`read_image_with_info`: the same decoders, channel folding and EXIF
    orientation, but the samples keep their type (``uint8``, ``uint16``, float), so a 16k² RGB
    photo takes 805 MB as 8-bit samples instead of 3.2 GB as float32.

    Args:
        path: the image.
        memmap: map an uncompressed integer TIFF from disk instead of reading it (pages are
            read when touched, so memory stays at the rows in use).
        alpha: keep an alpha channel (C ∈ {1, 2, 3, 4}), as textures need it.

    Returns:
        ``(samples, info)``; ``info.bits``/``info.is_float`` describe the samples.
    """
    path = Path(path)
    _check_input_file(path)
    with open(path, "rb") as fh:
        head = fh.read(16)
    result: tuple[np.ndarray, ImageInfo] | None = None
    if head.startswith(_EXR_MAGIC):
        result = _read_exr(path, alpha)
    elif head[:4] in _TIFF_MAGICS:
        result = (_map_tiff(path) if memmap else None) or _read_tiff(path)
    if result is None:
        result = _read_pillow(path)
    arr, info = result
    arr, had_alpha = _fold_channels(arr, path, alpha)
    info.had_alpha = info.had_alpha or had_alpha
    if info.orientation not in (1, 0) and 1 <= info.orientation <= 8:
        arr = apply_orientation(arr, info.orientation)
    info.height, info.width = arr.shape[:2]
    info.bits = arr.dtype.itemsize * 8 if arr.dtype.kind != "b" else 1
    info.is_float = arr.dtype.kind == "f"
    return arr, info


def _map_tiff(path: Path) -> tuple[np.ndarray, ImageInfo] | None:
    """A read-only memory map of an uncompressed 8/16-bit gray or RGB TIFF, else ``None``."""
    import tifffile

    try:
        with tifffile.TiffFile(path) as tif:
            page = tif.pages[0]
            ok = (
                page.is_memmappable
                and int(page.photometric) in (1, 2)
                and page.dtype in (np.uint8, np.uint16)
                and page.axes in ("YX", "YXS")
                and len(tif.pages) == 1
            )
            if not ok:
                return None
            orient = page.tags.get("Orientation")
            has_icc = page.tags.get(_ICC_TIFF_TAG) is not None
            w, h = page.imagewidth, page.imagelength
        check_size(path, w, h)
        arr = tifffile.memmap(path, page=0, mode="r")
    except SwatchError:
        raise
    except Exception:  # noqa: BLE001 - anything unusual goes to the full reader
        return None
    info = ImageInfo(path, "TIFF", w, h, 1 if arr.ndim == 2 else arr.shape[-1], 8, False, "memmap")
    info.had_icc = has_icc  # the full reader reports its description
    info.orientation = int(orient.value) if orient is not None else 1
    return arr, info


def read_image_with_info(
    path: str | os.PathLike, alpha: bool = False
) -> tuple[np.ndarray, ImageInfo]:
    """Decode an image file into float32 ``H×W×C`` (C ∈ {1, 3}) plus what was found in it.

    Integer samples are scaled to [0, 1] at their own bit depth (8-bit by 255, 16-bit by
    65535); float files are returned as stored (linear, possibly above 1). The EXIF orientation
    is applied; alpha is dropped (``info.had_alpha``); ICC profiles are reported, never applied.

    Args:
        path: a PNG, JPEG, TIFF, EXR (with the ``openexr`` package) or other Pillow-readable file.
        alpha: keep an alpha channel (C ∈ {1, 2, 3, 4}; ``info.had_alpha`` is still set).

    Returns:
        ``(array, info)``.

    Raises:
        SwatchError: missing, empty, truncated or non-image files, decompression bombs,
            NaN/inf samples, unsupported channel counts or sample types.

    Example:
        >>> arr, info = read_image_with_info("photo.jpg")  # doctest: +SKIP
        >>> arr.shape, info.bits  # doctest: +SKIP
        ((3024, 4032, 3), 8)
    """
    arr, info = read_samples(path, alpha=alpha)
    arr, info.bits, info.is_float = _scale_to_unit(arr, path)
    arr = np.ascontiguousarray(arr, dtype=np.float32)
    return arr, info


def read_image(path: str | os.PathLike) -> np.ndarray:
    """Decode an image file into float32 ``H×W×C`` (C ∈ {1, 3}); see :func:`read_image_with_info`."""
    return read_image_with_info(path)[0]
