"""Fixtures for the reader tests: materials with 2D relief, and map comparisons in stored units."""

from __future__ import annotations

import math
from collections.abc import Callable

import pytest
import torch

from swatch.color import linear_to_srgb
from swatch.export.height import normals_from_height
from swatch.export.prepare import prepare_maps
from swatch.maps import Svbrdf, encode_normal, metal_rough_to_diffuse_specular

# One 8-bit step, with room for float rounding: sRGB colours, linear data, stored normals.
STEP = 1.01 / 255


def relief_material(h: int = 48, w: int = 64, *, fits: bool = True, seed: int = 0) -> Svbrdf:
    """Relief that varies along both axes (so its normal convention is measurable), colour and
    roughness gradients, a metal half (``fits``) or a coloured specular that metal-rough cannot
    reproduce (``fits=False``)."""
    g = torch.Generator().manual_seed(seed)
    y, x = torch.meshgrid(torch.linspace(0, 1, h), torch.linspace(0, 1, w), indexing="ij")
    bumps = 2.5 * torch.sin(2 * math.pi * 3 * x) * torch.cos(2 * math.pi * 2 * y)
    bumps = bumps + 0.3 * torch.randn(h, w, generator=g)
    normal = normals_from_height(bumps[None, None], periodic=False)
    base = torch.stack([0.2 + 0.6 * x, 0.3 + 0.3 * y, 0.6 - 0.4 * x])[None]
    rough = (0.15 + 0.7 * y)[None, None]
    if fits:
        metal = (x > 0.5).float()[None, None]
        diffuse, specular = metal_rough_to_diffuse_specular(base, metal)
    else:
        diffuse = base
        specular = torch.stack([0.08 + 0.2 * y, 0.06 + 0.1 * x, 0.05 + 0 * x])[None]
    return Svbrdf(normal, diffuse, rough, specular).validate()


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
def make_relief() -> Callable[..., Svbrdf]:
    return relief_material


@pytest.fixture
def same_maps() -> Callable[..., None]:
    return assert_same_maps


@pytest.fixture
def metal_rough_of() -> Callable[[Svbrdf], Svbrdf]:
    return metal_rough_view
