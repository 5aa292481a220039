"""Fixtures for the export tests: the shared relief material under export names, and tool
discovery."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from swatch.maps import Svbrdf

NODE_TOOLS = Path(__file__).resolve().parent / "node"
GLTF_VALIDATOR = NODE_TOOLS / "node_modules" / "gltf-validator"


@pytest.fixture
def material(make_relief) -> Svbrdf:
    """The shared relief material (tests/conftest.py): a metal half that metal-rough fits."""
    return make_relief()


@pytest.fixture
def coloured_specular(make_relief) -> Svbrdf:
    """A coloured specular that no metal-rough pair can produce."""
    return make_relief(fits=False)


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
def make_material(make_relief):
    """Factory: the shared relief material (``h``, ``w``, ``fits``, ``seed``)."""
    return make_relief
