"""Fixtures for the reader tests: map comparisons in stored units (``make_relief`` is shared)."""

from __future__ import annotations

from collections.abc import Callable

import pytest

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
