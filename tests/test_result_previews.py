"""Previews beside a transfer result: three renders and one sheet, in the files named."""

from __future__ import annotations

import pytest
import torch

from swatch.maps import Svbrdf
from swatch.result_previews import PREVIEW_LIGHTS, preview_renders, preview_sheet, write_previews

pytestmark = pytest.mark.usefixtures("single_thread")


def _material(h: int = 40, w: int = 60) -> Svbrdf:
    g = torch.Generator().manual_seed(0)
    normal = torch.nn.functional.normalize(
        torch.rand(1, 3, h, w, generator=g) * torch.tensor([0.4, 0.4, 1.0]).view(1, 3, 1, 1)
        + torch.tensor([-0.2, -0.2, 0.5]).view(1, 3, 1, 1),
        dim=1,
    )
    return Svbrdf(
        normal=normal,
        diffuse=torch.rand(1, 3, h, w, generator=g) * 0.8,
        roughness=torch.rand(1, 1, h, w, generator=g) * 0.8 + 0.1,
        specular=torch.full((1, 3, h, w), 0.04),
    )


def test_renders_fit_the_size_and_differ_by_light():
    renders = preview_renders(_material(), max_size=30)
    assert set(renders) == set(PREVIEW_LIGHTS)
    for img in renders.values():
        assert img.shape == (3, 20, 30) and img.min() >= 0 and img.max() <= 1
    assert not torch.equal(renders["left"], renders["top_right"])


def test_sheet_has_one_panel_per_map_and_the_photo():
    s = _material()
    without = preview_sheet(None, s, height=40)
    with_photo = preview_sheet(torch.rand(1, 3, 40, 60), s, height=40)
    # Five 60-px panels and four 4-px gaps; the photo adds one panel and one gap.
    assert without.shape == (3, 40, 5 * 60 + 4 * 4)
    assert with_photo.shape == (3, 40, 6 * 60 + 5 * 4)


def test_write_previews_names_the_files_it_writes(tmp_path):
    names = write_previews(tmp_path, None, _material())
    assert names == [f"render_{n}.png" for n in PREVIEW_LIGHTS] + ["preview.png"]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(names)
