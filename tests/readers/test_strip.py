"""The Deschaintre strip reader: layouts, values, the real strips in ../shared/data."""

from __future__ import annotations

import pytest
import torch

from swatch.readers import load_exemplars
from swatch.readers.strip import read, strip_layout

pytestmark = pytest.mark.usefixtures("single_thread")


def test_strip_layout():
    assert strip_layout(1024, 512) == ("Deschaintre strip", 256, 2, 0)
    assert strip_layout(1024, 256) == ("Deschaintre strip", 256, 1, 0)
    assert strip_layout(3584, 256) == ("Deschaintre 2019", 256, 1, 10)
    assert strip_layout(1000, 300) is None


def test_crane_strip(crane_strip, u8, check_material):
    path = crane_strip
    strips, report = read(path)
    assert len(strips) == 2 and report.count == 2
    raw = u8(path)
    for k, m in enumerate(strips):
        check_material(m)
        assert (m.height, m.width) == (256, 256)
        rows = slice(k * 256, (k + 1) * 256)
        # Linear: the tiles' value/255, no sRGB decoding.
        torch.testing.assert_close(m.diffuse, raw[:, :, rows, 256:512], rtol=0, atol=1e-6)
        torch.testing.assert_close(m.specular, raw[:, :, rows, 768:1024], rtol=0, atol=1e-6)
        torch.testing.assert_close(
            m.roughness, raw[:, :, rows, 512:768].mean(1, keepdim=True), rtol=0, atol=1e-6
        )
    assert len(load_exemplars(path, size=64)) == 2
    assert load_exemplars(path, size=64)[0].width == 64


def test_deschaintre2019_layout(shared_data, u8, check_material):
    files = sorted((shared_data / "deschaintre2019_multi_image").glob("*/*.png"))
    if not files:
        pytest.skip(
            "no Deschaintre 2019 files in shared data — put the sample materials at ../shared/data beside the repository (or set SWATCH_TEST_DATA)"
        )
    (m,) = read(files[0])[0]
    check_material(m)
    raw = u8(files[0])
    torch.testing.assert_close(m.diffuse, raw[..., 11 * 256 : 12 * 256], rtol=0, atol=1e-6)
