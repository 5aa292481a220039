"""Tileable swatches (swatch.export.tiles): a crop made seamless by a minimum-error cut, measured
against the offset blend of ``make_tileable`` by the patch coherence error (every patch of the
repeated tile against its nearest patch of the source) and the wrap-around seam ratio."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from swatch.cli import main
from swatch.errors import ParameterError
from swatch.export import export_material
from swatch.export.height import SEAM_RATIO_TILEABLE, make_tileable, seam_ratio
from swatch.export.tiles import min_error_path, patch_coherence_error, tile_crop
from swatch.materials import save_material
from swatch.readers import load_material
from swatch.synth.procedural import generate

pytestmark = pytest.mark.usefixtures("single_thread")

CROP = (16, 16, 96, 96)


def test_min_error_path_follows_the_valley():
    err = np.ones((6, 7))
    cols = [3, 3, 4, 5, 5, 4]
    for y, x in enumerate(cols):
        err[y, x] = 0
    assert min_error_path(err).tolist() == cols
    err[:, 1:-1] = 1
    err[:, 0] = err[:, -1] = 0  # the edge columns are never taken (the tile would not wrap)
    assert set(min_error_path(err).tolist()) <= set(range(1, 6))


@pytest.mark.parametrize("family", [0, 1, 3, 6])
def test_cut_beats_the_offset_blend(family):
    m = generate(family, 160)
    cut, _ = tile_crop(m, CROP)
    blend = make_tileable(m.crop(16, 16, 96, 96))
    assert (cut.height, cut.width) == (96, 96)
    source = m.diffuse
    e_cut, e_blend = (patch_coherence_error(t.diffuse, source) for t in (cut, blend))
    assert e_cut < 0.6 * e_blend, (e_cut, e_blend)
    for _, t in cut.items():
        assert seam_ratio(t) <= SEAM_RATIO_TILEABLE  # it wraps
    assert float((cut.normal.norm(dim=1) - 1).abs().max()) < 1e-5


def test_the_metric_can_fail():
    m = generate(3, 160)
    region = m.crop(16, 16, 96, 96)
    assert patch_coherence_error(m.crop(0, 0, 96, 96).diffuse, m.diffuse) > 0  # wrap seams
    noise = torch.rand_like(region.diffuse)
    assert patch_coherence_error(noise, m.diffuse) > 10 * patch_coherence_error(
        tile_crop(m, CROP)[0].diffuse, m.diffuse
    )


def test_crop_keeps_the_region_and_the_extra_maps_follow(material):
    ao = torch.linspace(0, 1, material.width).expand(1, 1, material.height, -1).contiguous()
    plain, extra = tile_crop(material, (8, 4, 32, 24), tileable=False, extra={"ao": ao})
    assert torch.equal(plain.diffuse, material.diffuse[..., 4:28, 8:40])
    assert torch.equal(extra["ao"], ao[..., 4:28, 8:40])
    seamless, extra = tile_crop(material, (8, 4, 32, 24), extra={"ao": ao})
    assert extra["ao"].shape == (1, 1, 24, 32)
    # Outside the overlap band the crop is untouched.
    assert torch.equal(seamless.diffuse[..., 8:, 8:], material.diffuse[..., 12:28, 16:40])


def test_crop_at_the_edge_takes_the_overlap_from_the_other_side(material):
    tile, _ = tile_crop(material, (64 - 40, 48 - 30, 40, 30))
    assert (tile.width, tile.height) == (40, 30)
    with pytest.raises(ParameterError, match="overlap"):
        tile_crop(material, (0, 0, 64, 48))
    with pytest.raises(ParameterError, match="inside"):
        tile_crop(material, (60, 0, 16, 16))


def test_export_tile_crop(tmp_path, capsys):
    src = save_material(generate(3, 128).crop(0, 0, 96, 128), tmp_path / "result")
    out = tmp_path / "tile"
    args = ["export", str(src), "--format", "unity", "-o", str(out)]
    assert main([*args, "--tile-crop", "8,8,64,64", "--tileable", "--size-m", "2x1.5"]) == 0
    assert "64x64, tileable, 1x1 m" in capsys.readouterr().out
    meta = json.loads((out / "export.json").read_text())
    assert meta["tileable"] and meta["size"] == [64, 64] and meta["size_m"] == [1.0, 1.0]
    back = load_material(out)
    for _, t in back.items():
        assert seam_ratio(t) <= SEAM_RATIO_TILEABLE
    assert main([*args, "--tile-crop", "8,8,64", "--force"]) == 2
    assert "--tile-crop must be four" in capsys.readouterr().err
    assert main([*args, "--tile-crop", "100,0,64,64", "--force"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: --tile-crop")


def test_library_crop_without_tileable(tmp_path, material):
    out = export_material(material, tmp_path / "u", "unity", tile_crop=(0, 0, 32, 16))
    assert json.loads((out / "export.json").read_text())["size"] == [32, 16]
