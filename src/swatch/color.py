"""Colour-space and encoding maths: the transfer curves every input and output goes through.

Real photos and synthetic renders take the same path into the network:
sRGB-encoded 8-bit → linear → log encoding L(x) = ln((x+0.01)/0.01)/ln(101) → 2x−1.

Pure functions only (no files): :mod:`swatch.render` and the training code use them without
pulling in any image I/O, and :mod:`swatch.images.photo` uses them to decode photos.

* :func:`srgb_to_linear` / :func:`linear_to_srgb`: the IEC 61966-2-1 curves (or a pure power
  curve ``x^gamma``, the paper's 2.2), on tensors; :func:`srgb_to_linear_np` is the same decode
  on numpy arrays, for code that draws colours with numpy.
* :func:`quantize`: what writing an integer file does to values in [0, 1].
* :func:`log_encode` / :func:`log_decode`: the network's input encoding.
"""

from __future__ import annotations

import math

import numpy as np
import torch

__all__ = [
    "LOG_EPS",
    "linear_to_srgb",
    "log_decode",
    "log_encode",
    "quantize",
    "srgb_to_linear",
    "srgb_to_linear_np",
]

LOG_EPS = 0.01
_LOG_NORM = math.log((1 + LOG_EPS) / LOG_EPS)  # = ln(101): maps [0, 1] onto [0, 1]


def srgb_to_linear(x: torch.Tensor, gamma: float | None = None) -> torch.Tensor:
    """Decode sRGB (IEC 61966-2-1) values in [0, 1]; ``gamma=2.2`` uses the paper's power curve."""
    x = x.clamp(0, 1)
    if gamma is not None:
        return x.pow(gamma)
    return torch.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055).clamp_min(1e-12).pow(2.4))


def srgb_to_linear_np(c: np.ndarray) -> np.ndarray:
    """:func:`srgb_to_linear` on a numpy array (values clipped to [0, 1]; the dtype is kept)."""
    c = np.clip(c, 0.0, 1.0)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(x: torch.Tensor, gamma: float | None = None) -> torch.Tensor:
    """Encode linear values in [0, 1] with the sRGB curve (or ``x^(1/gamma)``)."""
    x = x.clamp(0, 1)
    if gamma is not None:
        return x.clamp_min(1e-12).pow(1.0 / gamma)
    return torch.where(x <= 0.0031308, x * 12.92, 1.055 * x.clamp_min(1e-12).pow(1 / 2.4) - 0.055)


def quantize(x: torch.Tensor, bits: int = 8) -> torch.Tensor:
    """Round to the nearest of 2^bits levels in [0, 1] (what writing an 8-bit file does)."""
    levels = float(2**bits - 1)
    return torch.round(x.clamp(0, 1) * levels) / levels


def log_encode(linear: torch.Tensor) -> torch.Tensor:
    """The network's input encoding: [0, 1] linear → [−1, 1]."""
    return (torch.log((linear.clamp(0, 1) + LOG_EPS) / LOG_EPS) / _LOG_NORM) * 2 - 1


def log_decode(encoded: torch.Tensor) -> torch.Tensor:
    """Inverse of :func:`log_encode`."""
    return torch.exp((encoded + 1) / 2 * _LOG_NORM) * LOG_EPS - LOG_EPS
