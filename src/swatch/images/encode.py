"""Encoding images for the writers: an image already in its file encoding (values in [0, 1])
into PNG 8/16-bit, JPEG or TIFF data.

:func:`encode_image` writes into an open file; :func:`swatch.outputs.write_image` writes it
atomically. 16-bit PNGs go through :func:`swatch.images.png.encode_png16`.
"""

from __future__ import annotations

import io
import os
from pathlib import Path
from typing import BinaryIO

import numpy as np
import torch

from swatch.errors import SwatchError
from swatch.images.png import PNG_LEVEL, encode_png16
from swatch.shapes import check_shape


def _to_hwc(image: torch.Tensor | np.ndarray) -> np.ndarray:
    """``[C,H,W]`` / ``[1,C,H,W]`` tensor or ``H×W[×C]`` array → float32 ``H×W×C``, C ∈ 1..4."""
    if isinstance(image, torch.Tensor):
        t = image.detach().to("cpu", torch.float32)
        if t.ndim == 4 and t.shape[0] == 1:
            t = t[0]
        if t.ndim == 2:
            t = t.unsqueeze(0)
        check_shape(t, "1|2|3|4,H,W", name="image")
        arr = t.permute(1, 2, 0).numpy()
    elif isinstance(image, np.ndarray):
        arr = image.astype(np.float32, copy=False)
        if arr.ndim == 2:
            arr = arr[:, :, None]
        check_shape(arr, "H,W,1|2|3|4", name="image")
    else:
        raise SwatchError(
            f"an image must be a torch.Tensor or numpy array, got {type(image).__name__}"
        )
    if arr.shape[0] == 0 or arr.shape[1] == 0:
        raise SwatchError(f"cannot save an empty image of shape {list(arr.shape)}")
    if not np.isfinite(arr).all():
        raise SwatchError("cannot save an image with NaN or infinite values")
    return np.clip(arr, 0.0, 1.0)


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
