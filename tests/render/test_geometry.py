"""Tests for the scene frame of :mod:`swatch.render.geometry` (docs/design.md §3.1: x right, y up,
top row y = +1, camera on +z) and a rendering check that normal maps, lights and pixels agree on
it."""

from __future__ import annotations

import math

import pytest
import torch

from swatch.maps import Svbrdf
from swatch.render.geometry import (
    CAMERA_DISTANCE,
    FIELD_OF_VIEW_DEG,
    PlaneWindow,
    camera_position,
    crop_window,
    directions_to,
    plane_grid,
    sample_plane_window,
)
from swatch.render.lights import PointLight
from swatch.render.scenes import render_point_light


def test_plane_grid_corners_square():
    g = plane_grid(16, 16)
    assert g.shape == (1, 3, 16, 16)
    assert g[0, :, 0, 0].tolist() == [-1.0, 1.0, 0.0]  # top-left
    assert g[0, :, 0, -1].tolist() == [1.0, 1.0, 0.0]  # top-right
    assert g[0, :, -1, 0].tolist() == [-1.0, -1.0, 0.0]  # bottom-left
    assert bool((g[:, 2] == 0).all())
    # x grows along columns, y falls along rows, evenly.
    torch.testing.assert_close(g[0, 0, 3], torch.linspace(-1, 1, 16))
    torch.testing.assert_close(g[0, 1, :, 5], torch.linspace(1, -1, 16))


@pytest.mark.parametrize(("h", "w"), [(4, 9), (9, 4), (1, 5), (7, 7)])
def test_plane_grid_non_square_keeps_square_pixels(h, w):
    g = plane_grid(h, w, dtype=torch.float64)
    step = 2 / (max(h, w) - 1)
    if w > 1:
        torch.testing.assert_close(
            g[0, 0, 0, 1:] - g[0, 0, 0, :-1], torch.full((w - 1,), step, dtype=torch.float64)
        )
    if h > 1:
        torch.testing.assert_close(
            g[0, 1, :-1, 0] - g[0, 1, 1:, 0], torch.full((h - 1,), step, dtype=torch.float64)
        )
    # The longer side spans [−1, 1]; the image stays centred on the optical axis.
    longer = g[0, 0, 0] if w >= h else g[0, 1, :, 0]
    assert float(longer.abs().max()) == pytest.approx(1.0)
    assert float(g[0, 0].mean()) == pytest.approx(0.0, abs=1e-12)
    assert float(g[0, 1].mean()) == pytest.approx(0.0, abs=1e-12)


def test_plane_grid_degenerate_and_dtype():
    assert plane_grid(1, 1)[0, :, 0, 0].tolist() == [0.0, 0.0, 0.0]
    assert plane_grid(2, 3, dtype=torch.float64).dtype == torch.float64
    with pytest.raises(ValueError, match="positive size"):
        plane_grid(0, 4)


@pytest.mark.parametrize(
    ("photo", "top", "left", "size"),
    [((64, 64), 0, 0, 16), ((48, 80), 20, 50, 24), ((80, 48), 7, 3, 33)],
)
def test_window_grid_is_the_block_of_the_photo_grid(photo, top, left, size):
    full = plane_grid(*photo, dtype=torch.float64)
    block = full[:, :, top : top + size, left : left + size]
    window = PlaneWindow(float(block[0, 0].mean()), float(block[0, 1].mean()), max(photo))
    torch.testing.assert_close(plane_grid(size, size, dtype=torch.float64, window=window), block)
    exact = crop_window(top, left, size, size, *photo)
    assert exact.photo_long_side == window.photo_long_side
    assert exact.center_x == pytest.approx(window.center_x, abs=1e-9)
    assert exact.center_y == pytest.approx(window.center_y, abs=1e-9)


def test_sampled_windows_stay_inside_the_photo_and_cover_it():
    photo = plane_grid(96, 160)
    lo, hi = photo.amin(dim=(2, 3))[0], photo.amax(dim=(2, 3))[0]
    g = torch.Generator().manual_seed(0)
    centres = []
    for _ in range(200):
        w = sample_plane_window(32, 32, 96, 160, g)
        grid = plane_grid(32, 32, window=w)
        assert bool((grid.amin(dim=(2, 3))[0, :2] >= lo[:2] - 1e-6).all())
        assert bool((grid.amax(dim=(2, 3))[0, :2] <= hi[:2] + 1e-6).all())
        centres.append((w.center_x, w.center_y))
    xs, ys = zip(*centres, strict=True)
    # Uniform over the slack: the centres reach close to both ends in x and y.
    assert max(xs) - min(xs) > 0.9 * 2 * (160 - 32) / 159
    assert max(ys) - min(ys) > 0.9 * 2 * (96 - 32) / 159


def test_a_crop_larger_than_the_photo_is_centred():
    w = sample_plane_window(64, 64, 32, 48, torch.Generator().manual_seed(1))
    assert (w.center_x, w.center_y) == (0.0, 0.0)
    with pytest.raises(ValueError, match="long side"):
        PlaneWindow(0.0, 0.0, 1)


def test_camera_and_field_of_view():
    assert camera_position(2).tolist() == [[0.0, 0.0, CAMERA_DISTANCE]] * 2
    assert math.isclose(FIELD_OF_VIEW_DEG, 2 * math.degrees(math.atan(1 / 2.75)))
    assert 39.5 < FIELD_OF_VIEW_DEG < 40.5


def test_directions_to_are_unit_and_point_at_the_light():
    grid = plane_grid(5, 6, dtype=torch.float64)
    pts = torch.tensor([[[0.5, -0.2, 1.5], [-1.0, 1.0, 0.3]]], dtype=torch.float64)
    dirs, dist2 = directions_to(pts, grid)
    assert dirs.shape == (1, 2, 3, 5, 6) and dist2.shape == (1, 2, 1, 5, 6)
    torch.testing.assert_close(dirs.norm(dim=2), torch.ones(1, 2, 5, 6, dtype=torch.float64))
    # Walking dist along dirs from each pixel lands on the light.
    landing = grid.unsqueeze(1) + dirs * dist2.sqrt()
    torch.testing.assert_close(landing, pts[..., None, None].expand_as(landing))
    with pytest.raises(ValueError, match=r"\[B, K, 3\]"):
        directions_to(pts[0], grid)


def _tilted(h: int, w: int, axis: int, slope: float = 0.6) -> Svbrdf:
    m = Svbrdf.constant(1, h, w, diffuse=0.8, specular=0.04, roughness=0.6)
    n = torch.zeros(3)
    n[axis], n[2] = slope, 1.0
    m.normal = (n / n.norm()).view(1, 3, 1, 1).expand(1, 3, h, w).clone()
    return m


@pytest.mark.parametrize(("axis", "name"), [(0, "x"), (1, "y")])
def test_normal_tilted_towards_light_is_brighter(axis, name):
    """An OpenGL normal tilted towards +x (+y) faces a light on the +x (+y) side of the scene."""
    m = _tilted(8, 8, axis)
    pos = torch.zeros(1, 2, 3)
    pos[0, 0, axis], pos[0, 1, axis] = 1.5, -1.5
    pos[..., 2] = 1.5
    img = render_point_light(m, PointLight(pos, torch.full((1, 2, 1), 5.0)))
    towards, away = float(img[0, 0].mean()), float(img[0, 1].mean())
    assert towards > 1.5 * away, (name, towards, away)


def test_light_over_the_top_left_pixel_lights_it_most():
    m = Svbrdf.constant(1, 9, 9, diffuse=0.8, specular=0.0, roughness=1.0)
    light = PointLight(torch.tensor([[[-1.0, 1.0, 0.5]]]), torch.ones(1, 1, 1))
    img = render_point_light(m, light)[0, 0, 0]
    assert divmod(int(img.argmax()), 9) == (0, 0)  # row 0, column 0
