"""Fixtures for the export tests: the shared relief material under export names (the glTF
validator's fixture is in tests/conftest.py, which the app tests share)."""

from __future__ import annotations

import pytest

from swatch.maps import Svbrdf


@pytest.fixture
def material(make_relief) -> Svbrdf:
    """The shared relief material (tests/conftest.py): a metal half that metal-rough fits."""
    return make_relief()


@pytest.fixture
def coloured_specular(make_relief) -> Svbrdf:
    """A coloured specular that no metal-rough pair can produce."""
    return make_relief(fits=False)


@pytest.fixture
def make_material(make_relief):
    """Factory: the shared relief material (``h``, ``w``, ``fits``, ``seed``)."""
    return make_relief
