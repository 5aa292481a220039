"""pytorch-msssim's MS-SSIM with its Gaussian blur computed as two banded matrix products.

The library blurs with two depthwise 1×11 convolutions per call (5 calls per scale, 5 scales).
On this project's 2-core CPUs that convolution is the loss's bottleneck: it was 87 % of
MS-SSIM's time (docs/benchmarks.md), because depthwise convolutions have no fast CPU kernel.
A "valid" 1-D convolution along an axis of length n is the product with an n × (n − k + 1)
banded matrix, which runs on the BLAS matrix-multiply path instead; forward and gradient equal
the library's to float rounding (tests/train/test_ssim.py). Everything else — the window, the
five-scale weights, pooling, the ReLUs — stays the library's own code: :func:`ms_ssim` swaps
the module's ``gaussian_filter`` only for the duration of the call.
"""

from __future__ import annotations

import sys
import threading

import pytorch_msssim
import torch

_LIBRARY = sys.modules["pytorch_msssim.ssim"]  # the package re-exports a function of that name
_LIBRARY_FILTER = _LIBRARY.gaussian_filter
_LOCK = threading.Lock()
_BANDS: dict[tuple, torch.Tensor] = {}


def banded_matrix(n: int, kernel: torch.Tensor) -> torch.Tensor:
    """``[n, n − k + 1]`` matrix ``B`` with ``(x @ B)[j] = Σ_i kernel[i] · x[j + i]``.

    Args:
        n: length of the axis to filter (≥ k).
        kernel: 1-D kernel of length k.
    """
    k = kernel.numel()
    if kernel.ndim != 1 or n < k:
        raise ValueError(f"need a 1-D kernel no longer than {n}, got shape {list(kernel.shape)}")
    key = (n, kernel.dtype, kernel.device, tuple(kernel.tolist()))
    band = _BANDS.get(key)
    if band is None:
        m = n - k + 1
        band = torch.zeros(n, m, dtype=kernel.dtype, device=kernel.device)
        cols = torch.arange(m, device=kernel.device)
        for i in range(k):
            band[cols + i, cols] = kernel[i]
        _BANDS[key] = band
    return band


def banded_gaussian_filter(x: torch.Tensor, win: torch.Tensor) -> torch.Tensor:
    """Drop-in for ``pytorch_msssim.ssim.gaussian_filter`` on 4-D inputs.

    Falls back to the library for 5-D inputs or per-channel windows that differ.

    Args:
        x: ``[B, C, H, W]``.
        win: the library's ``[C, 1, 1, k]`` window (the same kernel repeated per channel).
    """
    if x.ndim != 4 or win.ndim != 4 or not bool((win == win[:1]).all()):
        return _LIBRARY_FILTER(x, win)
    kernel = win[0].flatten().detach()
    out = x
    if x.shape[-1] >= kernel.numel():  # the library skips (and warns about) too short axes
        out = out @ banded_matrix(x.shape[-1], kernel)
    if x.shape[-2] >= kernel.numel():
        out = banded_matrix(x.shape[-2], kernel).transpose(0, 1) @ out
    return out


def ms_ssim(x: torch.Tensor, y: torch.Tensor, data_range: float = 1.0) -> torch.Tensor:
    """``pytorch_msssim.ms_ssim(x, y, data_range, size_average=True)`` with the banded blur.

    Args:
        x, y: ``[B, C, H, W]`` with ``min(H, W) > 160`` (the library's five scales).
    """
    with _LOCK:
        _LIBRARY.gaussian_filter = banded_gaussian_filter
        try:
            return pytorch_msssim.ms_ssim(x, y, data_range=data_range, size_average=True)
        finally:
            _LIBRARY.gaussian_filter = _LIBRARY_FILTER
