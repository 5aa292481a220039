"""Photo decoding and the colour-space transforms every input goes through.

Real photos and synthetic renders take the same path into the network (notes §2):
sRGB-encoded 8-bit → linear → log encoding L(x) = ln((x+0.01)/0.01)/ln(101) → 2x−1.
"""

from __future__ import annotations

import math

import torch

LOG_EPS = 0.01
_LOG_NORM = math.log((1 + LOG_EPS) / LOG_EPS)  # = ln(101): maps [0, 1] onto [0, 1]


def srgb_to_linear(x: torch.Tensor, gamma: float | None = None) -> torch.Tensor:
    """Decode sRGB (IEC 61966-2-1) values in [0, 1]; ``gamma=2.2`` uses the paper's power curve."""
    x = x.clamp(0, 1)
    if gamma is not None:
        return x.pow(gamma)
    return torch.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055).clamp_min(1e-12).pow(2.4))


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
    """The network's input encoding: [0, 1] linear → [−1, 1] (notes §2)."""
    return (torch.log((linear.clamp(0, 1) + LOG_EPS) / LOG_EPS) / _LOG_NORM) * 2 - 1


def log_decode(encoded: torch.Tensor) -> torch.Tensor:
    """Inverse of :func:`log_encode`."""
    return torch.exp((encoded + 1) / 2 * _LOG_NORM) * LOG_EPS - LOG_EPS
