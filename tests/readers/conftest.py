"""Fixtures for the reader tests: map comparisons in stored units, the checks every material read
must pass (``make_relief`` is shared)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

from swatch.color import linear_to_srgb
from swatch.export.prepare import prepare_maps
from swatch.maps import Svbrdf, encode_normal, metal_rough_to_diffuse_specular

# One 8-bit step, with room for float rounding: sRGB colours, linear data, stored normals.
STEP = 1.01 / 255


def metal_rough_view(m: Svbrdf) -> Svbrdf:
    """What a metal-rough-only target (Unreal, Unity) holds of ``m``: its metal-rough fit."""
    maps = prepare_maps(m, height=False)
    d, s = metal_rough_to_diffuse_specular(maps.basecolor, maps.metallic)
    return Svbrdf(m.normal, d, m.roughness, s)


def max_diffs(read: Svbrdf, expected: Svbrdf) -> dict[str, float]:
    """Largest differences in stored units: encoded normals, sRGB colours, linear roughness."""
    return {
        "normal": float((encode_normal(read.normal) - encode_normal(expected.normal)).abs().max()),
        "diffuse": float(
            (linear_to_srgb(read.diffuse) - linear_to_srgb(expected.diffuse)).abs().max()
        ),
        "specular": float(
            (linear_to_srgb(read.specular) - linear_to_srgb(expected.specular)).abs().max()
        ),
        "roughness": float((read.roughness - expected.roughness).abs().max()),
    }


def assert_same_maps(read: Svbrdf, expected: Svbrdf, tol: float = STEP) -> None:
    """Every map within ``tol`` (one 8-bit step by default), normals included."""
    assert (read.height, read.width) == (expected.height, expected.width)
    diffs = max_diffs(read, expected)
    bad = {k: round(v * 255, 2) for k, v in diffs.items() if v > tol}
    assert not bad, f"maps differ by more than {tol * 255:.2f}/255: {bad}"


@pytest.fixture
def same_maps() -> Callable[..., None]:
    return assert_same_maps


@pytest.fixture
def metal_rough_of() -> Callable[[Svbrdf], Svbrdf]:
    return metal_rough_view


def read_u8(path: Path) -> torch.Tensor:
    """An 8-bit image as a ``[1, C, H, W]`` float tensor of value/255, read with Pillow."""
    with Image.open(path) as im:
        a = np.asarray(im).astype(np.float32) / 255
    if a.ndim == 2:
        a = a[..., None]
    return torch.from_numpy(a).permute(2, 0, 1).unsqueeze(0)


def check_valid(m: Svbrdf) -> None:
    """Batch 1, float32, unit normals facing out, every other map in [0, 1]."""
    assert m.batch == 1 and m.dtype == torch.float32
    length = (m.normal * m.normal).sum(1).sqrt()  # Tensor.norm(dim=1) is very slow on CPU
    assert float((length - 1).abs().max()) < 1e-4
    assert float(m.normal[:, 2].min()) >= 0
    for name in ("diffuse", "roughness", "specular"):
        t = getattr(m, name)
        assert float(t.min()) >= 0 and float(t.max()) <= 1, name


@pytest.fixture
def u8() -> Callable[[Path], torch.Tensor]:
    return read_u8


@pytest.fixture
def check_material() -> Callable[[Svbrdf], None]:
    return check_valid
