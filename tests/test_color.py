"""Tests for :mod:`swatch.color`: the sRGB curves, quantisation and the network's log encoding."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
import torch

from swatch.color import (
    linear_to_srgb,
    log_decode,
    log_encode,
    quantize,
    srgb_to_linear,
    srgb_to_linear_np,
)

F64 = torch.float64


def test_srgb_round_trip_and_anchor_values():
    x = torch.linspace(0, 1, 10001, dtype=F64)
    torch.testing.assert_close(srgb_to_linear(linear_to_srgb(x)), x, rtol=0, atol=1e-12)
    torch.testing.assert_close(linear_to_srgb(srgb_to_linear(x)), x, rtol=0, atol=1e-12)
    # IEC 61966-2-1 values: the knee and mid grey.
    assert float(srgb_to_linear(torch.tensor(0.04045, dtype=F64))) == pytest.approx(0.04045 / 12.92)
    assert float(srgb_to_linear(torch.tensor(0.5, dtype=F64))) == pytest.approx(0.21404, abs=1e-5)
    assert float(linear_to_srgb(torch.tensor(0.0031308, dtype=F64))) == pytest.approx(
        0.04045, abs=1e-6
    )
    # The paper's gamma 2.2 curve round-trips too.
    torch.testing.assert_close(srgb_to_linear(linear_to_srgb(x, 2.2), 2.2), x, rtol=0, atol=1e-10)
    assert float(srgb_to_linear(torch.tensor(0.5, dtype=F64), 2.2)) == pytest.approx(0.5**2.2)


def test_quantize_levels():
    x = torch.rand(1000, generator=torch.Generator().manual_seed(17))
    q = quantize(x, 8)
    torch.testing.assert_close(q * 255, (q * 255).round())
    assert float((q - x).abs().max()) <= 0.5 / 255 + 1e-7


def test_log_encode_maps_unit_interval_monotonically_and_inverts():
    x = torch.linspace(0, 1, 10001, dtype=F64)
    e = log_encode(x)
    assert float(e[0]) == pytest.approx(-1.0, abs=1e-12)
    assert float(e[-1]) == pytest.approx(1.0, abs=1e-12)
    assert bool((e[1:] > e[:-1]).all())
    torch.testing.assert_close(log_decode(e), x, rtol=0, atol=1e-12)
    # L(x) = ln((x+0.01)/0.01)/ln(101), then 2L−1.
    assert float(log_encode(torch.tensor(0.25, dtype=F64))) == pytest.approx(
        2 * math.log(26) / math.log(101) - 1
    )


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_numpy_srgb_decode_matches_the_tensor_one(dtype):
    c = np.concatenate([np.linspace(-0.5, 1.5, 20001), [0.04045, 0.0404499, 0.0404501, 0.0, 1.0]])
    c = c.astype(dtype)
    got = srgb_to_linear_np(c)
    assert got.dtype == dtype
    want = srgb_to_linear(torch.from_numpy(c)).numpy()
    tol = 1e-6 if dtype == np.float32 else 1e-12
    np.testing.assert_allclose(got, want, rtol=0, atol=tol)
    assert got.min() == 0 and got.max() == 1  # clipped like the tensor version


def test_render_imports_no_file_io():
    # The renderer is pure maths: importing it must not pull in image files or output writers.
    code = (
        "import sys, swatch.render; "
        "bad = [m for m in ('swatch.images', 'swatch.outputs', 'swatch.materials', 'PIL', "
        "'tifffile', 'imageio') if m in sys.modules]; "
        "print(','.join(bad)); sys.exit(1 if bad else 0)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, f"swatch.render imports {done.stdout.strip()} {done.stderr}"
