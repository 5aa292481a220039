"""Photos: a photo file as the linear ``[1, 3, H, W]`` float32 tensor the pipeline works on,
whole (:func:`load_photo`) or row band by row band (:func:`open_photo`, :class:`PhotoRows`).

The file is decoded by :mod:`swatch.images.decode`; here 8/16-bit samples are decoded with the
sRGB curve (or a pure power), gray becomes RGB, float files are clamped at 0, and what a photo
loses (alpha, a non-sRGB ICC profile) is logged as a warning (logger ``swatch.images.photo``).
The colour maths live in :mod:`swatch.color`.
"""

from __future__ import annotations

import logging
import os

import numpy as np
import torch

from swatch.color import srgb_to_linear
from swatch.images.decode import ImageInfo, read_image_with_info, read_samples

logger = logging.getLogger(__name__)


class PhotoRows:
    """A photo decoded row band by row band into the linear float32 the pipeline works on.

    Holds the stored samples (8/16-bit, or a memory map of an uncompressed TIFF) and converts
    only the rows asked for, with the same steps as :func:`load_photo` (scale, sRGB or gamma
    decode, gray → RGB), each stored level decoded once into a table: ``rows(index)`` equals
    those rows of ``load_photo(path)`` up to the last float32 bit (torch's vectorised ``pow``
    may round a value differently from its scalar tail).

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
        levels = 2 ** (samples.dtype.itemsize * 8)
        self._scale = np.float32(levels - 1)
        # Every stored level's linear value, decoded once: a band is then one table lookup
        # (the decode itself costs 5× the lookup on a 16-MP photo's rows).
        scaled = np.divide(np.arange(levels), self._scale, dtype=np.float32)
        self._linear = srgb_to_linear(torch.from_numpy(scaled), gamma).numpy()

    def rows(self, index: np.ndarray) -> torch.Tensor:
        """Linear ``[1, 3, len(index), W]`` float32 of the rows ``index`` (whole rows: callers
        slice columns afterwards, so each row is computed as in a full-width band)."""
        t = torch.from_numpy(self._linear[self.samples[index]]).permute(2, 0, 1).unsqueeze(0)
        if t.shape[1] == 1:
            t = t.expand(1, 3, -1, -1)
        return t.contiguous()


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
