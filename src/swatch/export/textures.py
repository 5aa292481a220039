"""Texture files for exports: PNG (8/16-bit), JPEG (8-bit) and OpenEXR (half/float), written
so that :func:`swatch.readers.decode.read_texture` gives the stored values back bit-exactly.

Why not Pillow alone: Pillow and imageio neither write nor read 16-bit RGB(A) PNGs (they
reduce them to 8 bits), and 16-bit normals and heights are the point of ``--bits 16``. 16-bit
PNGs go through the codec of :mod:`swatch.images.png` (:func:`~swatch.images.png.encode_png16`,
:func:`~swatch.images.png.decode_png16`), keeping alpha (Unity's smoothness); every other file is
Pillow's. Files are written by :mod:`swatch.outputs`.
"""

from __future__ import annotations

import contextlib
import io
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import torch

from swatch.color import linear_to_srgb
from swatch.errors import SwatchError
from swatch.extras import require
from swatch.images.png import encode_png16
from swatch.outputs import check_output_path, staged_folder
from swatch.readers.names import MANIFEST_NAME
from swatch.shapes import check_shape

TEXTURE_FORMATS = ("png", "jpg", "exr")
_SUFFIX = {"png": ".png", "jpg": ".jpg", "exr": ".exr"}
_JPEG_QUALITY = 95


def check_texture_format(fmt: str, bits: int) -> None:
    """Raise :class:`SwatchError` for an unknown format or a bit depth it cannot store."""
    if fmt not in TEXTURE_FORMATS:
        raise SwatchError(f"unknown texture format {fmt!r}", fix="use png, jpg or exr")
    allowed = {"png": (8, 16), "jpg": (8,), "exr": (16, 32)}[fmt]
    if bits not in allowed:
        raise SwatchError(
            f"{fmt} textures cannot be {bits}-bit",
            fix=f"use --bits {' or '.join(map(str, allowed))} with {fmt}",
        )


def texture_suffix(fmt: str) -> str:
    return _SUFFIX[fmt]


def stored_colorspace(is_color: bool, fmt: str) -> str:
    """Colour maps are sRGB-encoded in PNG/JPEG and linear in EXR (the convention of every DCC)."""
    return "srgb" if is_color and fmt != "exr" else "linear"


def _to_hwc(image: torch.Tensor) -> np.ndarray:
    if image.ndim == 4:
        check_shape(image, "1,1|3|4,H,W", name="texture")
        image = image[0]
    check_shape(image, "1|3|4,H,W", name="texture")
    return image.detach().float().cpu().clamp(0, 1).permute(1, 2, 0).numpy()


def encode_texture(image: torch.Tensor, fmt: str, bits: int, colorspace: str) -> bytes:
    """Encode ``[C, H, W]`` (or ``[1, C, H, W]``) linear values in [0, 1] into file bytes.

    Args:
        image: linear values; C = 1 (gray), 3 (RGB) or 4 (RGBA).
        fmt: ``png``, ``jpg`` or ``exr``.
        bits: 8 or 16 for PNG, 8 for JPEG, 16 (half) or 32 (float) for EXR.
        colorspace: ``srgb`` to apply the sRGB transfer curve before quantising, or ``linear``.

    Returns:
        The encoded file.
    """
    check_texture_format(fmt, bits)
    if colorspace not in ("srgb", "linear"):
        raise ValueError(f"colorspace must be srgb or linear, got {colorspace!r}")
    if image.ndim == 3:
        image = image.unsqueeze(0)
    if colorspace == "srgb":
        # Alpha (if any) is data, never colour-encoded.
        rgb = linear_to_srgb(image[:, :3])
        image = torch.cat([rgb, image[:, 3:]], dim=1)
    hwc = _to_hwc(image)
    if fmt == "exr":
        return _encode_exr(hwc, bits)
    levels = 2**bits - 1
    q = np.round(hwc * levels).astype(np.uint16 if bits == 16 else np.uint8)
    if fmt == "png" and bits == 16:
        return encode_png16(q)
    arr = q[..., 0] if q.shape[2] == 1 else q
    from PIL import Image

    buf = io.BytesIO()
    if fmt == "jpg":
        if q.shape[2] == 4:
            raise SwatchError("JPEG cannot store an alpha channel", fix="write this texture as PNG")
        Image.fromarray(arr).save(buf, format="JPEG", quality=_JPEG_QUALITY, subsampling=0)
    else:
        Image.fromarray(arr).save(buf, format="PNG", compress_level=6)
    return buf.getvalue()


def _encode_exr(hwc: np.ndarray, bits: int) -> bytes:
    openexr = require("OpenEXR", "export", "writing EXR textures")
    dtype = np.float16 if bits == 16 else np.float32
    c = hwc.shape[2]
    names = {1: "Y", 3: "RGB", 4: "RGBA"}[c]
    pixels = np.ascontiguousarray(hwc[..., 0] if c == 1 else hwc, dtype=dtype)
    header = {"compression": openexr.ZIP_COMPRESSION, "type": openexr.scanlineimage}
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "t.exr")
        with openexr.File(header, {names: pixels}) as f:
            f.write(path)
        return Path(path).read_bytes()


# --------------------------------------------------------------------- folders
@contextlib.contextmanager
def atomic_dir(target: str | Path, force: bool = False) -> Iterator[Path]:
    """Yield a fresh folder that becomes ``target`` on success (a staged folder, as elsewhere).

    On any error the temporary folder is removed and ``target`` is untouched. With ``force``
    an existing ``target`` is replaced, but only if it is empty or an earlier export (it holds
    ``export.json``): ``-o .`` must never wipe an unrelated folder.
    """
    target = check_output_path(target, force, what="folder")
    if target.is_dir() and any(target.iterdir()) and not (target / MANIFEST_NAME).is_file():
        raise SwatchError(
            "output folder exists and is not a swatch export, refusing to replace it",
            path=target,
            fix="choose a new or empty folder",
        )
    with staged_folder(target, force, what="the export") as tmp:
        tmp.mkdir()
        yield tmp
