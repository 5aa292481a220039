import pytest
import torch

from swatch.capture import capture, photo_error, prepare_flash_photo, refine
from swatch.errors import SwatchError
from swatch.render.scenes import render_flash_input
from swatch.synth.procedural import generate


def test_refinement_reduces_photo_error(single_thread):
    gt = generate(3, size=64)
    photo = render_flash_input(gt, torch.Generator().manual_seed(0), augment=False, noise=False)
    start = gt.map(lambda t: t.mean((2, 3), keepdim=True).expand_as(t).clone())
    start.normal = torch.zeros_like(gt.normal)
    start.normal[:, 2] = 1
    before = photo_error(start, photo)
    after = photo_error(refine(start, photo, steps=60, lr=0.05), photo)
    assert after < 0.6 * before


def test_capture_end_to_end_and_scene_check(tiny_weights, single_thread):
    photo = torch.rand(1, 3, 300, 400)
    r = capture(photo, weights=tiny_weights("flash"), refine_steps=3)
    assert (r.svbrdf.height, r.svbrdf.width) == (256, 256)
    assert "photo_rmse_refined" in r.info
    with pytest.raises(SwatchError, match="not flash"):
        capture(photo, weights=tiny_weights("ambient"))


def test_prepare_centre_crops_to_square():
    x = torch.zeros(1, 3, 256, 512)
    x[..., :, 128:384] = 1
    assert prepare_flash_photo(x).min() == 1
