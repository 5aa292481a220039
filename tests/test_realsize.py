"""Real-world size (swatch.realsize): parsing ``--size-m``, and finding a recorded size again in
swatch folders, MaterialX documents and vendor metadata."""

from __future__ import annotations

import json

import pytest

from swatch.realsize import check_size_m, format_size_m, parse_size_m, read_size_m


@pytest.mark.parametrize(
    ("text", "size"),
    [("2.4x1.2", (2.4, 1.2)), ("3X2", (3.0, 2.0)), (" 0.5 × 0.25 ", (0.5, 0.25))],
)
def test_parse_size_m(text, size):
    assert parse_size_m(text) == size


@pytest.mark.parametrize("text", ["2.4", "2x0", "-1x2", "axb", "1x2x3", "infx1", "nanx1"])
def test_parse_size_m_refuses_nonsense(text):
    with pytest.raises(ValueError, match="WIDTHxHEIGHT"):
        parse_size_m(text)


def test_check_and_format():
    assert check_size_m([1, 2]) == (1.0, 2.0)
    with pytest.raises(ValueError):
        check_size_m([1])
    assert format_size_m((2.4, 1.2)) == "2.4 × 1.2 m"


def test_read_size_from_swatch_folders_and_vendor_metadata(tmp_path):
    assert read_size_m(tmp_path) is None and read_size_m(tmp_path / "missing") is None
    (tmp_path / "material.json").write_text(json.dumps({"metadata": {"size_m": None}}))
    assert read_size_m(tmp_path) is None  # recorded as unknown
    (tmp_path / "material.json").write_text(json.dumps({"metadata": {"size_m": [2.4, 1.2]}}))
    assert read_size_m(tmp_path) == (2.4, 1.2)

    vendor = tmp_path / "vendor"
    vendor.mkdir()
    (vendor / "info.json").write_text(json.dumps({"name": "Bricks", "dimensions": [2000, 1000]}))
    assert read_size_m(vendor) == (2.0, 1.0)  # Poly Haven: millimetres
    (vendor / "broken.json").write_text("{not json")
    assert read_size_m(vendor) == (2.0, 1.0)


def test_read_size_from_a_mtlx_document_in_its_unit(tmp_path):
    doc = tmp_path / "m.mtlx"
    doc.write_text(
        '<?xml version="1.0"?><materialx version="1.39"><nodegraph name="g">'
        '<tiledimage name="i" type="color3"><input name="file" type="filename" value="a.png"/>'
        '<input name="realworldimagesize" type="vector2" value="150, 75" unittype="distance" '
        'unit="centimeter"/></tiledimage></nodegraph></materialx>'
    )
    assert read_size_m(doc) == pytest.approx((1.5, 0.75))
    assert read_size_m(tmp_path) == pytest.approx((1.5, 0.75))  # a .mtlx in a folder
