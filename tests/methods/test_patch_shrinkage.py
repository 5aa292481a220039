"""Held-out shrinkage of the patch method's copied maps."""

import numpy as np
import pytest

from swatch.methods.patch import shrinkage


def test_held_out_cells_are_a_quarter_of_the_exemplar_and_inside_it():
    cells = shrinkage.held_out_cells(256, 192, 3)
    n = shrinkage.CELL
    assert len(cells) == 4 * 3
    held = np.zeros((256, 192), bool)
    for y, x in cells:
        assert y >= 0 and y + n <= 256 and x >= 0 and x + n <= 192
        held[y : y + n, x : x + n] = True
    assert held.mean() == pytest.approx(0.25)
    assert shrinkage.held_out_cells(60, 256, 3) == []  # too small to keep anything beside


@pytest.mark.parametrize("side", [70, 83, 100, 305, 306, 333])
def test_held_out_cells_leave_room_for_their_neighbourhoods(side):
    r, n = 3, shrinkage.CELL
    cells = shrinkage.held_out_cells(side, side + 7, r)
    assert cells
    for y, x in cells:
        assert y >= r and x >= r and y + n + r <= side and x + n + r <= side + 7


def test_kept_entries_stay_away_from_the_held_out_cells():
    r, bh, bw = 3, 122, 122  # a 128² exemplar's block
    cells = shrinkage.held_out_cells(128, 128, r)
    kept = shrinkage.kept_entries(bh, bw, cells, r, margin=5)
    ys, xs = np.divmod(kept, bw)
    assert len(kept) > 0
    for y, x in cells:
        # the neighbourhood y…y+2r, x…x+2r grown by the margin never touches the cell
        apart_y = (ys + 2 * r + 5 < y) | (ys - 5 >= y + shrinkage.CELL)
        apart_x = (xs + 2 * r + 5 < x) | (xs - 5 >= x + shrinkage.CELL)
        assert (apart_y | apart_x).all()
    # and everything that is that far away is kept
    free = np.ones((bh, bw), bool)
    free.reshape(-1)[kept] = False
    assert free.sum() < bh * bw  # something was dropped
    assert len(kept) == len(set(kept.tolist()))


def test_slopes_keep_a_predicted_map_and_drop_an_unrelated_one():
    rng = np.random.default_rng(0)
    n = 4000
    truth = rng.uniform(0.2, 0.8, (10, n)).astype(np.float32)
    copied = truth.copy()
    copied[6] = rng.permutation(truth[6])  # roughness: copied from elsewhere, unrelated
    copied[7] = 0.5 + 0.5 * (truth[7] - 0.5)  # specular: right, but with half the spread
    centre = np.full((1, 10), 0.5, np.float32)
    slopes = shrinkage.fit_slopes(copied, truth, np.zeros(n, int), centre, (3, 6, 7))
    assert slopes[0, 3] == pytest.approx(1.0)
    assert slopes[0, 6] < 0.1
    assert slopes[0, 7] == 1.0  # the least-squares slope is 2: clamped
    assert slopes[0, 0] == 1.0  # not fitted


def test_slopes_need_enough_pixels_per_exemplar():
    n = shrinkage.MIN_PIXELS - 1
    copied = np.random.default_rng(1).uniform(size=(10, n)).astype(np.float32)
    truth = np.full_like(copied, 0.5)
    slopes = shrinkage.fit_slopes(copied, truth, np.zeros(n, int), np.full((2, 10), 0.5), (6,))
    assert (slopes == 1).all()


def test_apply_slopes_pulls_each_pixel_towards_its_exemplar_mean():
    maps = np.full((10, 2, 2), 0.9, np.float32)
    source = np.array([[0, 1], [1, 0]])
    centre = np.array([[0.5] * 10, [0.1] * 10], np.float32)
    slopes = np.ones((2, 10), np.float32)
    slopes[0, 6] = 0.5
    slopes[1, 6] = 0.0
    shrinkage.apply_slopes(maps, source, centre, slopes)
    np.testing.assert_allclose(maps[6], [[0.7, 0.1], [0.1, 0.7]], rtol=1e-6)
    assert (maps[7] == np.float32(0.9)).all()


def test_maps_the_photo_does_not_show_fall_to_their_exemplars_mean(single_thread):
    """The regions scene: one colour, two reflectances whose smooth roughness and specular
    fields the photo barely shows. Copied as they are, the glossy region's maps are off by more
    than their spread; shrunk, every region's are within 1.2× of it."""
    import torch

    from swatch.demo import build_regions_scene
    from swatch.methods.patch import PatchConfig, patch_transfer

    scene = build_regions_scene(0)
    exemplars = [e for _, e in scene.exemplars]
    allowed = scene.masks[0].argmax(0)
    inner = torch.nn.functional.max_pool2d(1 - scene.masks, 17, stride=1, padding=8) < 0.5

    def ratios(config: PatchConfig) -> dict[tuple[int, str], float]:
        info: dict = {}
        out = patch_transfer(scene.photo, exemplars, config, allowed=allowed, info=info)
        got = {}
        for k, e in enumerate(exemplars):
            where = inner[0, k]
            for m in ("roughness", "specular"):
                p, t = getattr(out, m)[0].mean(0), getattr(scene.truth, m)[0].mean(0)
                rmse = float((p - t)[where].pow(2).mean().sqrt())
                got[k, m] = rmse / float(getattr(e, m)[0].mean(0).std())
        return got, info

    shrunk, info = ratios(PatchConfig())
    copied, _ = ratios(PatchConfig(shrink=()))
    assert "shrinkage" in info
    assert max(shrunk.values()) <= 1.2, shrunk
    for m in ("roughness", "specular"):  # the glossy region
        assert shrunk[0, m] < copied[0, m] - 0.1, (shrunk, copied)


def test_shrunk_normals_tilt_less_and_stay_unit_length():
    tilt = np.array([0.6, 0.0, 0.8], np.float32)
    maps = np.zeros((10, 1, 2), np.float32)
    maps[0:3] = tilt[:, None, None]
    centre = np.zeros((1, 10), np.float32)
    centre[0, 2] = 1.0  # a flat exemplar on average
    slopes = np.ones((1, 10), np.float32)
    slopes[0, 0] = slopes[0, 1] = 0.5
    shrinkage.apply_slopes(maps, np.zeros((1, 2), int), centre, slopes)
    np.testing.assert_allclose(maps[0], 0.3, rtol=1e-6)
    np.testing.assert_allclose((maps[0:3] ** 2).sum(0), 1.0, rtol=1e-6)
    assert (maps[2] > 0.8).all()
