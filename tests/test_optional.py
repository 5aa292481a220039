"""Optional packages: imported when present, one line naming the package and the fix when not."""

from __future__ import annotations

import sys

import pytest

from swatch.errors import SwatchError
from swatch.optional import require


def test_a_present_package_is_imported():
    assert require("json", "reading manifests") is sys.modules["json"]


def test_a_missing_package_is_one_line_naming_it_and_the_fix(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "pxr", None)  # `import pxr` now fails as if not installed
    with pytest.raises(SwatchError) as e:
        require("pxr", "reading USD", package="usd-core", path=tmp_path / "m.usda")
    assert str(e.value) == (
        f"{tmp_path / 'm.usda'}: reading USD needs the Python package 'usd-core', which is not "
        "installed — pip install 'swatch[export]'"
    )
    with pytest.raises(SwatchError, match=r"^writing MP4 .* 'nope', .* — pip install nope$"):
        require("nope.sub", "writing MP4 previews", fix="pip install nope")
