"""swatch's own PNG codec: 16-bit PNGs, and PNGs written strip by strip.

Pillow neither reads nor writes 16-bit RGB(A) PNGs (it reduces them to 8 bits), so every
16-bit PNG has one codec here: :func:`decode_png16` (libpng through ``imagecodecs``: all
filters, interlacing, every colour type) and :func:`encode_png16` (numpy and zlib; its bytes
are those of every 16-bit map swatch has written). :class:`PngStripWriter` writes 8/16-bit
PNGs of any size a strip at a time. Both deflate at :data:`PNG_LEVEL` with Intel's ISA-L
(``isal``) where it is installed, else with zlib: standard zlib streams either way.
"""

from __future__ import annotations

import struct
import zlib
from typing import BinaryIO

import numpy as np

from swatch.shapes import check_shape

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
PNG_HEADER_SIZE = 33  # signature and IHDR chunk


def _png_chunk(tag: bytes, payload: bytes) -> bytes:
    crc = zlib.crc32(tag + payload) & 0xFFFFFFFF
    return struct.pack(">I", len(payload)) + tag + payload + struct.pack(">I", crc)


try:
    # ISA-L's deflate: on the maps of a 16-MP photo 140–250 MB/s of CPU at level 1 against
    # zlib's 30–55 MB/s, into files 1–7 % smaller (docs/decisions.md).
    from isal import isal_zlib as _deflate
except ImportError:  # a platform without its wheels
    _deflate = zlib

# Deflate level of every PNG swatch writes. On a 2-core AMD EPYC, Pillow wrote a 1024² diffuse map
# in 0.18 s of CPU at level 1 against 0.53 s at level 6 (Pillow's default), into a file 8 % larger
# (normal map 0.22 s vs 0.26 s, 4 % larger; roughness 0.06 s vs 0.10 s, 12 % larger). At level 6
# writing the maps took half of a 1-MP inference (docs/decisions.md, docs/benchmarks.md).
PNG_LEVEL = 1


def encode_png16(levels: np.ndarray) -> bytes:
    """A 16-bit PNG of a ``uint16`` ``H×W×C`` array (C = 1 gray, 2 gray+alpha, 3 RGB, 4 RGBA).

    Pillow cannot write 16-bit RGB, so this writes the format directly: every row uses the
    "Sub" filter, computed for the whole image at once, and one deflate (:data:`PNG_LEVEL`) IDAT
    chunk.
    :func:`decode_png16` reads it back.
    """
    if levels.dtype != np.uint16:
        raise ValueError(f"expected uint16 levels, got {levels.dtype}")
    check_shape(levels, "H,W,1|2|3|4", name="levels")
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
        PNG_SIGNATURE
        + _png_chunk(b"IHDR", ihdr)
        + _png_chunk(b"IDAT", _deflate.compress(rows.tobytes(), PNG_LEVEL))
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
        level: deflate level (default :data:`PNG_LEVEL`; ISA-L takes 0–3). zlib level 6
            compressed "Sub"-filtered map rows at 9–16 MB/s of CPU on a busy 2-core EPYC, level 1
            at 55–90 MB/s into files 25–60 % larger, ISA-L level 1 at 140–250 MB/s.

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
        self._zlib = _deflate.compressobj(level)
        self._pending: list[bytes] = []
        self._pending_size = 0
        color_type = {1: 0, 2: 4, 3: 2, 4: 6}[channels]
        ihdr = struct.pack(">IIBBBBB", width, height, bits, color_type, 0, 0, 0)
        fh.write(PNG_SIGNATURE + _png_chunk(b"IHDR", ihdr))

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


def png_header(data: bytes) -> tuple[int, int, int, int, int]:
    """``(width, height, bit depth, colour type, interlace)`` of PNG data; zeros if not a PNG."""
    if len(data) < PNG_HEADER_SIZE or data[:8] != PNG_SIGNATURE or data[12:16] != b"IHDR":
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
    if png_header(data)[2] != 16:
        return None
    import imagecodecs

    try:
        arr = imagecodecs.png_decode(data)
    except imagecodecs.PngError as e:
        raise ValueError(f"corrupt 16-bit PNG ({e})") from None
    if arr.dtype != np.uint16:  # pragma: no cover - libpng keeps the depth it was given
        raise ValueError(f"16-bit PNG decoded as {arr.dtype}")
    return arr[:, :, None] if arr.ndim == 2 else arr
