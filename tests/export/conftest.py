"""Fixtures for the export tests: synthetic materials with known maps, and tool discovery."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import pytest
import torch

from swatch.export.height import normals_from_height
from swatch.maps import Svbrdf, metal_rough_to_diffuse_specular

NODE_TOOLS = Path(__file__).resolve().parent / "node"
GLTF_VALIDATOR = NODE_TOOLS / "node_modules" / "gltf-validator"


def pattern_material(h: int = 48, w: int = 64, *, fits: bool = True, seed: int = 0) -> Svbrdf:
    """A material with relief, colour and roughness gradients, and a metal half.

    ``fits=True`` builds diffuse/specular from a base colour and metalness (so metal-rough
    reproduces it exactly); ``fits=False`` gives a coloured specular that no metal-rough pair
    can produce (the glTF specular extension / MaterialX IOR graph path).
    """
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


@pytest.fixture
def material() -> Svbrdf:
    return pattern_material()


@pytest.fixture
def coloured_specular() -> Svbrdf:
    return pattern_material(fits=False)


@pytest.fixture(scope="session")
def gltf_validator() -> list[str]:
    """The command that runs the Khronos glTF-Validator (npm ``gltf-validator``), or skip.

    Installed by ``npm ci --prefix tests/export/node`` (``.ci/run`` does this).
    """
    node = shutil.which("node")
    if node is None or not GLTF_VALIDATOR.is_dir():
        pytest.skip("glTF validator not installed (npm ci --prefix tests/export/node)")
    return [node, str(NODE_TOOLS / "validate_gltf.mjs")]


@pytest.fixture
def make_material():
    """Factory: :func:`pattern_material` (``h``, ``w``, ``fits``, ``seed``)."""
    return pattern_material
