"""Photo and map decoding, and the encoders behind the image writers.

The colour maths (sRGB curves, the network's log encoding) live in :mod:`swatch.color`.

File I/O lives here too (docs/design.md §2.8):

* :func:`read_image` / :func:`read_image_with_info` decode PNG (8 and **16** bit), JPEG, TIFF
  (integer and float), EXR (when the optional ``OpenEXR`` package is installed) and whatever
  else Pillow reads, apply the EXIF orientation and return float32 ``H×W×C`` with C ∈ {1, 3}.
  Integer files are scaled to [0, 1]; float files (EXR, float TIFF) are returned as stored.
* :func:`load_photo` turns a photo into the linear ``[1, 3, H, W]`` tensor the pipeline uses.
* :func:`encode_image` turns an image already in its file encoding (values in [0, 1]) into PNG
  8/16-bit, JPEG or TIFF data; :func:`swatch.outputs.write_image` writes it atomically.

Decisions worth knowing:

* Pillow neither reads nor writes 16-bit RGB(A) PNGs (it reduces them to 8 bits), so every
  16-bit PNG has one codec here: :func:`decode_png16` (libpng through ``imagecodecs``: all
  filters, interlacing, every colour type) and :func:`encode_png16` (numpy and zlib; its
  bytes are those of every 16-bit map swatch has written). Pillow still reads their metadata.
* Alpha is dropped (``ImageInfo.had_alpha`` records it; callers log a warning), gray + alpha
  becomes gray, and more than four channels is an error.
* CMYK files (print JPEGs) are converted to RGB with Pillow's uncalibrated formula and a
  logged warning: better an approximate photo than a refusal, and the warning says why the
  colours may be off.
* Images larger than :data:`MAX_SIDE` px on a side or :data:`swatch.defaults.MAX_PIXELS` in
  total (the largest photo swatch accepts) are refused before decoding (decompression bombs); Pillow's own bomb guard (≈179 MP) applies to the
  formats Pillow decodes and is reported the same way.
* Warnings go through :mod:`logging` (logger ``swatch.images``), so the CLI and tests can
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
from typing import BinaryIO

import numpy as np
import torch

from swatch.color import srgb_to_linear
from swatch.defaults import MAX_PIXELS, MAX_PIXELS_LABEL
from swatch.errors import SwatchError
from swatch.extras import require

logger = logging.getLogger(__name__)

MAX_SIDE = 20000
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".exr", ".webp", ".bmp", ".tga")
_NOT_AN_IMAGE = "file is truncated or not an image"
_NOT_AN_IMAGE_FIX = "re-export or re-download it"
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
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


def _check_size(path: Path, width: int, height: int) -> None:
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


def _fold_channels(arr: np.ndarray, path: Path) -> tuple[np.ndarray, bool]:
    """Normalise to ``H×W×C`` with C ∈ {1, 3}. Returns ``(array, had_alpha)``."""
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
    if c == 2:  # gray + alpha
        return arr[:, :, :1], True
    if c == 4:
        return arr[:, :, :3], True
    raise SwatchError(
        f"has {c} channels; expected gray, gray+alpha, RGB or RGBA",
        path=path,
        fix="export the image with at most 4 channels",
    )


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
    if im.format == "PNG" and _png_header(_file_head(path, _PNG_HEADER_SIZE))[2] == 16:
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
        # our own guard (_check_size) applies, and Pillow's error stays for > 2·MAX_PIXELS.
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
            _check_size(path, im.width, im.height)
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
        _check_size(path, w, h)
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
def _read_exr(path: Path) -> tuple[np.ndarray, ImageInfo]:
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
        _check_size(path, x1 - x0 + 1, y1 - y0 + 1)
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
    arr = np.stack([channels[c] for c in chosen], axis=-1)
    had_alpha = any(n == "A" or n.endswith(".A") for n in names)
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
def read_samples(path: str | os.PathLike, memmap: bool = False) -> tuple[np.ndarray, ImageInfo]:
    """Decode an image into its stored samples, ``H×W×C`` (C ∈ {1, 3}), oriented, unscaled.

    The first half of :func:`read_image_with_info`: the same decoders, channel folding and EXIF
    orientation, but the samples keep their type (``uint8``, ``uint16``, float), so a 16k² RGB
    photo takes 805 MB as 8-bit samples instead of 3.2 GB as float32.

    Args:
        path: the image.
        memmap: map an uncompressed integer TIFF from disk instead of reading it (pages are
            read when touched, so memory stays at the rows in use).

    Returns:
        ``(samples, info)``; ``info.bits``/``info.is_float`` describe the samples.
    """
    path = Path(path)
    _check_input_file(path)
    with open(path, "rb") as fh:
        head = fh.read(16)
    result: tuple[np.ndarray, ImageInfo] | None = None
    if head.startswith(_EXR_MAGIC):
        result = _read_exr(path)
    elif head[:4] in _TIFF_MAGICS:
        result = (_map_tiff(path) if memmap else None) or _read_tiff(path)
    if result is None:
        result = _read_pillow(path)
    arr, info = result
    arr, had_alpha = _fold_channels(arr, path)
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
        _check_size(path, w, h)
        arr = tifffile.memmap(path, page=0, mode="r")
    except SwatchError:
        raise
    except Exception:  # noqa: BLE001 - anything unusual goes to the full reader
        return None
    info = ImageInfo(path, "TIFF", w, h, 1 if arr.ndim == 2 else arr.shape[-1], 8, False, "memmap")
    info.had_icc = has_icc  # the full reader reports its description
    info.orientation = int(orient.value) if orient is not None else 1
    return arr, info


class PhotoRows:
    """A photo decoded row band by row band into the linear float32 the pipeline works on.

    Holds the stored samples (8/16-bit, or a memory map of an uncompressed TIFF) and converts
    only the rows asked for, with the same steps as :func:`load_photo` (scale, sRGB or gamma
    decode, gray → RGB): ``rows(np.arange(h))`` equals ``load_photo(path)`` bit for bit, and a
    band of rows equals those rows of it up to the last float32 bit (torch's vectorised ``pow``
    may round the tail of a shorter tensor differently).

    Attributes:
        height: rows.
        width: columns.
        info: what :func:`read_samples` found.
    """

    def __init__(self, samples: np.ndarray, info: ImageInfo, gamma: float | None = None):
        if samples.dtype.kind != "u":
            raise ValueError(f"PhotoRows needs unsigned integer samples, got {samples.dtype}")
        self.samples, self.info, self.gamma = samples, info, gamma
        self.height, self.width = samples.shape[:2]
        self._scale = np.float32(2 ** (samples.dtype.itemsize * 8) - 1)

    def rows(self, index: np.ndarray) -> torch.Tensor:
        """Linear ``[1, 3, len(index), W]`` float32 of the rows ``index`` (whole rows: callers
        slice columns afterwards, so each row is computed as in a full-width band)."""
        arr = np.divide(self.samples[index], self._scale, dtype=np.float32)
        t = torch.from_numpy(arr).permute(2, 0, 1).unsqueeze(0)
        if t.shape[1] == 1:
            t = t.expand(1, 3, -1, -1)
        return srgb_to_linear(t, self.gamma).contiguous()


def open_photo(path: str | os.PathLike, gamma: float | None = None) -> PhotoRows | torch.Tensor:
    """The photo for streamed inference: :class:`PhotoRows` for integer files, else (float EXR
    or TIFF) the whole linear tensor of :func:`load_photo`.

    Uncompressed TIFFs are memory-mapped; other formats are decoded whole as their stored
    samples (1 byte per sample for 8-bit files), never as a whole float32 image.
    """
    samples, info = read_samples(path, memmap=True)
    if samples.dtype.kind != "u" or samples.dtype.itemsize > 2:
        del samples
        return load_photo(path, gamma)
    _photo_warnings(info)
    return PhotoRows(samples, info, gamma)


def _photo_warnings(info: ImageInfo) -> None:
    if info.had_alpha:
        logger.warning("%s: alpha channel dropped (a photo is treated as opaque)", info.path)
    if info.had_icc and not _is_srgb_profile(info.icc_description):
        logger.warning(
            "%s: embedded ICC profile %r is not sRGB; the pixels are read as sRGB — convert the "
            "photo to sRGB for exact colours",
            info.path,
            info.icc_description,
        )


def read_image_with_info(path: str | os.PathLike) -> tuple[np.ndarray, ImageInfo]:
    """Decode an image file into float32 ``H×W×C`` (C ∈ {1, 3}) plus what was found in it.

    Integer samples are scaled to [0, 1] at their own bit depth (8-bit by 255, 16-bit by
    65535); float files are returned as stored (linear, possibly above 1). The EXIF orientation
    is applied; alpha is dropped (``info.had_alpha``); ICC profiles are reported, never applied.

    Args:
        path: a PNG, JPEG, TIFF, EXR (with the ``openexr`` package) or other Pillow-readable file.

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
    arr, info = read_samples(path)
    arr, info.bits, info.is_float = _scale_to_unit(arr, path)
    arr = np.ascontiguousarray(arr, dtype=np.float32)
    return arr, info


def read_image(path: str | os.PathLike) -> np.ndarray:
    """Decode an image file into float32 ``H×W×C`` (C ∈ {1, 3}); see :func:`read_image_with_info`."""
    return read_image_with_info(path)[0]


def _is_srgb_profile(description: str | None) -> bool:
    return description is None or "srgb" in description.lower() or "61966" in description


def load_photo(path: str | os.PathLike, gamma: float | None = None) -> torch.Tensor:
    """Load a photo as the linear ``[1, 3, H, W]`` float32 tensor the pipeline works on.

    Gray becomes RGB; alpha is dropped with a logged warning. 8/16-bit files are decoded with
    the sRGB curve (or ``x ** gamma`` when ``gamma`` is given, e.g. 2.2 as in the paper);
    float files (EXR, float TIFF) are already linear and only clamped at 0 (values above 1 are
    kept: exposure is the caller's business).

    Args:
        path: the photo.
        gamma: decode with a pure power curve instead of sRGB.

    Example:
        >>> load_photo("wall.jpg").shape  # doctest: +SKIP
        torch.Size([1, 3, 3024, 4032])
    """
    arr, info = read_image_with_info(path)
    _photo_warnings(info)
    t = torch.from_numpy(arr).permute(2, 0, 1).unsqueeze(0)
    if t.shape[1] == 1:
        t = t.expand(1, 3, -1, -1)
    if info.is_float:
        if gamma is not None:
            logger.info("%s: float image is linear; gamma %s ignored", info.path, gamma)
        t = t.clamp_min(0)
        peak = float(t.max()) if t.numel() else 0.0
        if peak > 1:
            logger.warning("%s: linear values up to %.3g kept (above 1)", info.path, peak)
        return t.contiguous()
    return srgb_to_linear(t, gamma).contiguous()


# ---------------------------------------------------------------------- writers
def _to_hwc(image: torch.Tensor | np.ndarray) -> np.ndarray:
    """``[C,H,W]`` / ``[1,C,H,W]`` tensor or ``H×W[×C]`` array → float32 ``H×W×C``, C ∈ 1..4."""
    if isinstance(image, torch.Tensor):
        t = image.detach().to("cpu", torch.float32)
        if t.ndim == 4 and t.shape[0] == 1:
            t = t[0]
        if t.ndim == 2:
            t = t.unsqueeze(0)
        if t.ndim != 3 or t.shape[0] not in (1, 2, 3, 4):
            raise SwatchError(
                f"an image tensor must be [C, H, W] with C in 1..4, got {list(image.shape)}"
            )
        arr = t.permute(1, 2, 0).numpy()
    elif isinstance(image, np.ndarray):
        arr = image.astype(np.float32, copy=False)
        if arr.ndim == 2:
            arr = arr[:, :, None]
        if arr.ndim != 3 or arr.shape[2] not in (1, 2, 3, 4):
            raise SwatchError(
                f"an image array must be H x W x C with C in 1..4, got {list(image.shape)}"
            )
    else:
        raise SwatchError(
            f"an image must be a torch.Tensor or numpy array, got {type(image).__name__}"
        )
    if arr.shape[0] == 0 or arr.shape[1] == 0:
        raise SwatchError(f"cannot save an empty image of shape {list(arr.shape)}")
    if not np.isfinite(arr).all():
        raise SwatchError("cannot save an image with NaN or infinite values")
    return np.clip(arr, 0.0, 1.0)


def _png_chunk(tag: bytes, payload: bytes) -> bytes:
    crc = zlib.crc32(tag + payload) & 0xFFFFFFFF
    return struct.pack(">I", len(payload)) + tag + payload + struct.pack(">I", crc)


# zlib level of every PNG swatch writes. On a 2-core AMD EPYC, Pillow wrote a 1024² diffuse map
# in 0.18 s of CPU at level 1 against 0.53 s at level 6 (Pillow's default), into a file 8 % larger
# (normal map 0.22 s vs 0.26 s, 4 % larger; roughness 0.06 s vs 0.10 s, 12 % larger). At level 6
# writing the maps took half of a 1-MP inference (docs/decisions.md, docs/benchmarks.md).
PNG_LEVEL = 1


def encode_png16(levels: np.ndarray) -> bytes:
    """A 16-bit PNG of a ``uint16`` ``H×W×C`` array (C = 1 gray, 2 gray+alpha, 3 RGB, 4 RGBA).

    Pillow cannot write 16-bit RGB, so this writes the format directly: every row uses the
    "Sub" filter, computed for the whole image at once, and one zlib (:data:`PNG_LEVEL`) IDAT chunk.
    :func:`decode_png16` reads it back.
    """
    if levels.dtype != np.uint16 or levels.ndim != 3 or levels.shape[2] not in (1, 2, 3, 4):
        raise ValueError(
            f"expected uint16 H x W x C with C in 1..4, got {levels.dtype} {levels.shape}"
        )
    h, w, c = levels.shape
    color_type = {1: 0, 2: 4, 3: 2, 4: 6}[c]
    raw = np.ascontiguousarray(levels.astype(">u2")).view(np.uint8).reshape(h, w * c * 2)
    bpp = 2 * c
    rows = np.empty((h, raw.shape[1] + 1), np.uint8)
    rows[:, 0] = 1  # filter type Sub: x - left (bytewise, modulo 256)
    rows[:, 1 : 1 + bpp] = raw[:, :bpp]
    rows[:, 1 + bpp :] = raw[:, bpp:] - raw[:, :-bpp]
    ihdr = struct.pack(">IIBBBBB", w, h, 16, color_type, 0, 0, 0)
    return (
        _PNG_SIGNATURE
        + _png_chunk(b"IHDR", ihdr)
        + _png_chunk(b"IDAT", zlib.compress(rows.tobytes(), PNG_LEVEL))
        + _png_chunk(b"IEND", b"")
    )


class PngStripWriter:
    """Write a PNG strip by strip, so a map of any size never has to be in memory whole.

    Rows are filtered with "Sub" (as :func:`encode_png16`), compressed by one zlib stream as they
    come and written out in IDAT chunks of about ``chunk_bytes``; memory is one strip
    and the compressor's window. A PNG decoder reads back exactly the levels that were written,
    the same as from :func:`encode_image` of the whole image.

    Args:
        fh: a binary file object open for writing.
        width: image width in pixels.
        height: image height in pixels; :meth:`close` checks that many rows were written.
        channels: 1 gray, 2 gray+alpha, 3 RGB, 4 RGBA.
        bits: 8 or 16.
        chunk_bytes: compressed bytes per IDAT chunk.
        level: zlib level (default :data:`PNG_LEVEL`). Level 6 compressed "Sub"-filtered map
            rows at 9–16 MB/s of CPU on a busy 2-core EPYC, level 1 at 55–90 MB/s into files
            25–60 % larger.

    Example:
        >>> with open("big.png", "wb") as fh:  # doctest: +SKIP
        ...     png = PngStripWriter(fh, 16384, 16384, 3)
        ...     for strip in strips:  # uint8 h×16384×3 arrays, top to bottom
        ...         png.write(strip)
        ...     png.close()
    """

    def __init__(
        self,
        fh: BinaryIO,
        width: int,
        height: int,
        channels: int,
        bits: int = 8,
        chunk_bytes: int = 1 << 20,
        level: int = PNG_LEVEL,
    ) -> None:
        if width < 1 or height < 1:
            raise ValueError(f"PNG size must be positive, got {width}x{height}")
        if channels not in (1, 2, 3, 4):
            raise ValueError(f"channels must be 1..4, got {channels}")
        if bits not in (8, 16):
            raise ValueError(f"bits must be 8 or 16, got {bits}")
        self.fh, self.width, self.height = fh, width, height
        self.channels, self.bits, self.chunk_bytes = channels, bits, chunk_bytes
        self.rows = 0
        self._zlib = zlib.compressobj(level)
        self._pending: list[bytes] = []
        self._pending_size = 0
        color_type = {1: 0, 2: 4, 3: 2, 4: 6}[channels]
        ihdr = struct.pack(">IIBBBBB", width, height, bits, color_type, 0, 0, 0)
        fh.write(_PNG_SIGNATURE + _png_chunk(b"IHDR", ihdr))

    def write(self, levels: np.ndarray) -> None:
        """Append rows: ``uint8`` (8 bits) or ``uint16`` (16 bits) ``h×W×C`` levels."""
        dtype = np.uint8 if self.bits == 8 else np.uint16
        if levels.ndim == 2:
            levels = levels[:, :, None]
        if levels.dtype != dtype or levels.shape[1:] != (self.width, self.channels):
            raise ValueError(
                f"expected {np.dtype(dtype).name} rows of shape h x {self.width} x "
                f"{self.channels}, got {levels.dtype} {levels.shape}"
            )
        h = levels.shape[0]
        if self.rows + h > self.height:
            raise ValueError(f"{self.rows + h} rows written to a PNG of height {self.height}")
        if self.bits == 16:
            levels = levels.astype(">u2")
        raw = np.ascontiguousarray(levels).view(np.uint8).reshape(h, -1)
        bpp = self.channels * self.bits // 8
        filtered = np.empty((h, raw.shape[1] + 1), np.uint8)
        filtered[:, 0] = 1  # filter type Sub: x - left (bytewise, modulo 256)
        filtered[:, 1 : 1 + bpp] = raw[:, :bpp]
        np.subtract(raw[:, bpp:], raw[:, :-bpp], out=filtered[:, 1 + bpp :])
        self._emit(self._zlib.compress(filtered.tobytes()))
        self.rows += h

    def _emit(self, data: bytes, final: bool = False) -> None:
        if data:
            self._pending.append(data)
            self._pending_size += len(data)
        if self._pending_size >= self.chunk_bytes or (final and self._pending_size):
            self.fh.write(_png_chunk(b"IDAT", b"".join(self._pending)))
            self._pending, self._pending_size = [], 0

    def close(self) -> None:
        """Finish the stream; raises :class:`ValueError` when rows are missing."""
        if self.rows != self.height:
            raise ValueError(f"PNG has {self.rows} of its {self.height} rows")
        self._emit(self._zlib.flush(), final=True)
        self.fh.write(_png_chunk(b"IEND", b""))


_PNG_HEADER_SIZE = 33  # signature and IHDR chunk
# How ImageInfo.mode names a 16-bit PNG by its channels (gray as Pillow names it).
_PNG16_MODES = {1: "I;16", 2: "LA;16", 3: "RGB;16", 4: "RGBA;16"}


def _file_head(path: Path, size: int) -> bytes:
    with open(path, "rb") as fh:
        return fh.read(size)


def _png_header(data: bytes) -> tuple[int, int, int, int, int]:
    """``(width, height, bit depth, colour type, interlace)`` of PNG data; zeros if not a PNG."""
    if len(data) < _PNG_HEADER_SIZE or data[:8] != _PNG_SIGNATURE or data[12:16] != b"IHDR":
        return 0, 0, 0, 0, 0
    w, h, depth, color_type, _, _, interlace = struct.unpack(">IIBBBBB", data[16:29])
    return w, h, depth, color_type, interlace


def decode_png16(data: bytes) -> np.ndarray | None:
    """Decode a 16-bit PNG to ``uint16`` ``H×W×C`` (C = 1 gray, 2 gray+alpha, 3 RGB, 4 RGBA).

    The one reader of 16-bit PNGs (photos, maps, textures): libpng through ``imagecodecs``,
    so every filter and interlacing are handled and the stored samples come back exactly.

    Args:
        data: the file's bytes.

    Returns:
        The samples, or ``None`` when ``data`` is not a 16-bit PNG (8-bit and palette files are
        left to Pillow).

    Raises:
        ValueError: truncated or corrupt data.
    """
    if _png_header(data)[2] != 16:
        return None
    import imagecodecs

    try:
        arr = imagecodecs.png_decode(data)
    except imagecodecs.PngError as e:
        raise ValueError(f"corrupt 16-bit PNG ({e})") from None
    if arr.dtype != np.uint16:  # pragma: no cover - libpng keeps the depth it was given
        raise ValueError(f"16-bit PNG decoded as {arr.dtype}")
    return arr[:, :, None] if arr.ndim == 2 else arr


_FORMATS = {".png": "PNG", ".jpg": "JPEG", ".jpeg": "JPEG", ".tif": "TIFF", ".tiff": "TIFF"}
_BITS = {"PNG": (8, 16), "JPEG": (8,), "TIFF": (8, 16, 32)}


def image_format(path: str | os.PathLike, bits: int = 8) -> str:
    """The writer format for ``path``'s extension, checking ``bits`` is possible for it."""
    path = Path(path)
    fmt = _FORMATS.get(path.suffix.lower())
    if fmt is None:
        raise SwatchError(
            f"cannot write {path.suffix or 'files without an extension'!r}",
            path=path,
            fix="use .png, .jpg or .tif",
        )
    if bits not in _BITS[fmt]:
        raise SwatchError(
            f"cannot write {bits}-bit {fmt}",
            path=path,
            fix=f"use bits in {_BITS[fmt]} for {fmt}"
            + (" or write a .png" if fmt == "JPEG" else ""),
        )
    return fmt


def _levels(arr: np.ndarray, bits: int) -> np.ndarray:
    """Round [0, 1] values to integer levels, in float64 so ties round the same everywhere."""
    return np.round(arr.astype(np.float64) * (2**bits - 1))


def image_levels(image: torch.Tensor | np.ndarray, bits: int = 8) -> np.ndarray:
    """The integer levels :func:`encode_image` stores for a PNG: ``uint8``/``uint16`` ``H×W×C``."""
    return _levels(_to_hwc(image), bits).astype(np.uint8 if bits == 8 else np.uint16)


def encode_image(image: torch.Tensor | np.ndarray, fh: BinaryIO, fmt: str, bits: int = 8) -> None:
    """Encode an already-encoded image (values in [0, 1], clipped) into the open binary file ``fh``.

    Args:
        image: ``[C, H, W]`` tensor or ``H×W×C`` array, C ∈ {1, 2, 3, 4}.
        fh: a binary file object.
        fmt: ``"PNG"``, ``"JPEG"`` or ``"TIFF"`` (see :func:`image_format`).
        bits: 8 or 16 (PNG, TIFF); 32 writes float32 TIFF.
    """
    arr = _to_hwc(image)
    if fmt == "TIFF":
        import tifffile

        if bits == 32:
            data = arr.astype(np.float32)
        else:
            data = _levels(arr, bits).astype(np.uint8 if bits == 8 else np.uint16)
        photometric = "minisblack" if data.shape[2] <= 2 else "rgb"
        extra = ["unassalpha"] if data.shape[2] in (2, 4) else None
        buf = io.BytesIO()  # tifffile wants a named file or a seekable buffer, not any stream
        tifffile.imwrite(
            buf,
            data if data.shape[2] > 1 else data[:, :, 0],
            photometric=photometric,
            extrasamples=extra,
            compression="zlib",
        )
        fh.write(buf.getvalue())
        return
    if fmt == "PNG" and bits == 16:
        fh.write(encode_png16(_levels(arr, 16).astype(np.uint16)))
        return
    from PIL import Image

    levels = _levels(arr, 8).astype(np.uint8)
    if fmt == "JPEG" and levels.shape[2] in (2, 4):
        levels = levels[:, :, : levels.shape[2] - 1]  # JPEG has no alpha
    pil = Image.fromarray(levels[:, :, 0] if levels.shape[2] == 1 else levels)
    if fmt == "JPEG":
        pil.save(fh, format="JPEG", quality=95, subsampling=0)
    else:
        pil.save(fh, format="PNG", compress_level=PNG_LEVEL)
