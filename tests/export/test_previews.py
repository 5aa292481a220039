"""Relighting previews: orbit geometry, GIF/MP4 files that decode to the rendered frames, the sheet."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from swatch.errors import SwatchError
from swatch.export.previews import (
    contact_sheet,
    orbit_lights,
    render_frames,
    write_animation,
    write_contact_sheet,
)

pytestmark = pytest.mark.usefixtures("single_thread")


def test_orbit_lights_circle_the_normal():
    lights = orbit_lights(8, polar_deg=40, distance=2.0, intensity=3.0)
    pos = lights.position[0]
    assert pos.shape == (8, 3)
    assert torch.allclose(pos.norm(dim=1), torch.tensor(2.0))
    assert torch.allclose(pos[:, 2], torch.tensor(2.0 * math.cos(math.radians(40))))
    assert torch.allclose(pos[:, :2].mean(0), torch.zeros(2), atol=1e-6)
    assert torch.all(lights.intensity == 3.0)
    with pytest.raises(SwatchError):
        orbit_lights(0)


def test_frames_follow_the_light(material):
    frames = render_frames(material, orbit_lights(4))
    assert frames.shape == (4, 48, 64, 3) and frames.dtype == np.uint8
    # Light from +x then from −x: the right half is brighter in the first frame than in the third.
    w = frames.shape[2]
    r0 = frames[0, :, w // 2 :].mean() - frames[0, :, : w // 2].mean()
    r2 = frames[2, :, w // 2 :].mean() - frames[2, :, : w // 2].mean()
    assert r0 > r2


def test_gif_decodes_to_the_frames(tmp_path, material):
    path = write_animation(material, tmp_path / "r.gif", frames=6, fps=10)
    from PIL import Image, ImageSequence

    with Image.open(path) as im:
        video = np.stack([np.asarray(f.convert("RGB")) for f in ImageSequence.Iterator(im)])
    assert video.shape[0] == 6 and video.shape[1:3] == (48, 64)
    expected = render_frames(material, orbit_lights(6))
    # GIF palettes are 256 colours per frame: close, not exact.
    assert np.abs(video[..., :3].astype(int) - expected.astype(int)).mean() < 4
    with pytest.raises(SwatchError, match="--force"):
        write_animation(material, path, frames=6)


def test_mp4(tmp_path, make_material):
    pytest.importorskip("imageio")
    pytest.importorskip("imageio_ffmpeg")
    m = make_material(h=33, w=47)  # odd sizes are cropped to even for H.264
    path = write_animation(m, tmp_path / "r.mp4", frames=5, fps=5)
    import imageio.v2 as iio2

    reader = iio2.get_reader(path, format="FFMPEG")
    got = [f for f in reader]
    reader.close()
    assert len(got) == 5 and got[0].shape == (32, 46, 3)
    expected = render_frames(m.crop(0, 0, 32, 46), orbit_lights(5))
    assert np.abs(np.stack(got).astype(int) - expected.astype(int)).mean() < 6


def test_contact_sheet(tmp_path, material):
    sheet = contact_sheet(material, tile=32, label=False)
    gap = 4
    assert sheet.shape == (3 * (24 + gap) + gap, 5 * (32 + gap) + gap, 3)
    # First tile of row 2 is the overhead render of the same material.
    overhead = render_frames(material.resize(24, 32), orbit_lights(1, polar_deg=0.0))[0]
    assert (
        np.abs(
            sheet[gap + 28 : gap + 28 + 24, gap : gap + 32].astype(int) - overhead.astype(int)
        ).max()
        <= 1
    )
    path = write_contact_sheet(material, tmp_path / "s.png", tile=32)
    from PIL import Image

    with Image.open(path) as im:
        assert np.asarray(im).shape == sheet.shape
    with pytest.raises(SwatchError, match="png"):
        write_contact_sheet(material, tmp_path / "s.tif")


def test_unknown_animation_format(tmp_path, material):
    with pytest.raises(SwatchError, match=".gif or .mp4"):
        write_animation(material, tmp_path / "r.avi")
