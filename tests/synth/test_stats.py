"""Tests of the statistics and contact sheets (swatch.synth.stats)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import torch

from swatch.errors import SwatchError
from swatch.maps import Svbrdf
from swatch.synth.procedural import generate
from swatch.synth.stats import (
    compare_table,
    contact_sheet,
    load_real,
    map_statistics,
    per_material_statistics,
)

DATA = Path(
    os.environ.get("SWATCH_TEST_DATA")
    or Path(__file__).resolve().parents[2] / ".." / "shared" / "data"
)


def test_statistics_of_constant_material():
    m = Svbrdf.constant(1, 16, 16, diffuse=0.25, roughness=0.3, specular=0.04)  # sRGB ≈ 0.537
    st = map_statistics([m])
    assert abs(st["albedo_srgb"]["p50"] - 0.537) < 0.01
    assert abs(st["roughness"]["p5"] - 0.3) < 1e-5 and abs(st["roughness"]["p95"] - 0.3) < 1e-5
    assert abs(st["specular"]["p50"] - 0.04) < 1e-5
    assert st["tilt_deg"]["p95"] < 0.1
    assert abs(sum(st["albedo_hist"]) - 1) < 1e-6 and st["albedo_hist"][5] == pytest.approx(1.0)
    assert st["saturation"]["p50"] < 1e-5


def test_statistics_see_tilt_and_batches():
    flat = Svbrdf.constant(2, 8, 8)
    tilted = Svbrdf.constant(1, 8, 8)
    tilted.normal = torch.nn.functional.normalize(
        torch.tensor([1.0, 0.0, 1.0]).view(1, 3, 1, 1).expand(1, 3, 8, 8), dim=1
    )
    st = map_statistics([flat, tilted])
    assert st["count"] == 3
    assert abs(st["tilt_deg"]["p95"] - 45) < 0.5 and st["tilt_deg"]["p5"] < 0.1
    assert per_material_statistics(tilted)["tilt_mean"] == pytest.approx(45, abs=0.1)


def test_compare_table_markdown():
    a = map_statistics([generate(0, 32), generate(1, 32)])
    b = map_statistics([Svbrdf.constant(1, 8, 8)])
    table = compare_table({"generated": a, "flat": b})
    lines = table.splitlines()
    assert lines[0].startswith("| statistic | generated | flat |")
    assert all(line.count("|") == 4 for line in lines)
    assert any(line.startswith("| roughness p50 |") for line in lines)


def test_errors():
    with pytest.raises(SwatchError):
        map_statistics([])


def test_contact_sheet_layout():
    mats = [generate(0, 64), generate(1, 48)]
    sheet = contact_sheet(mats, thumb=32)
    assert sheet.shape == (3, 64, 5 * 32)
    assert float(sheet.min()) >= 0 and float(sheet.max()) <= 1
    # the roughness column is gray
    r = sheet[:, :32, 64:96]
    assert torch.allclose(r[0], r[1]) and torch.allclose(r[1], r[2])


def test_real_materials_load():
    if not DATA.is_dir():
        pytest.skip(
            "../shared/data is absent — put the sample materials at ../shared/data beside the repository (or set SWATCH_TEST_DATA)"
        )
    mats, names = load_real(DATA / "ambientcg_via_renderer_rs", 64)
    assert len(mats) >= 1 and len(names) == len(mats)
    st = map_statistics(mats)
    assert 0 <= st["roughness"]["p50"] <= 1
