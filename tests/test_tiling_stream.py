"""Streamed tiling: blend_rows gives predict_tiled's maps row band by row band."""

import numpy as np
import pytest
import torch

from swatch.maps import Svbrdf
from swatch.net.unet import NetConfig, SvbrdfUNet
from swatch.tiling import (
    BoxDownsampler,
    blend_rows,
    grid_indices,
    pad_image,
    plan_grid,
    predict_tiled,
    tensor_rows,
)


def _pointwise(batch: torch.Tensor) -> Svbrdf:
    x = (batch + 1) / 2
    n = torch.stack([x[:, 0] - 0.5, x[:, 1] - 0.5, torch.ones_like(x[:, 0])], 1)
    return Svbrdf(torch.nn.functional.normalize(n, dim=1), x, x[:, 1:2], x.flip(1))


def _channels(s: Svbrdf) -> np.ndarray:
    return torch.cat([s.normal, s.diffuse, s.roughness, s.specular], 1)[0].numpy()


@pytest.mark.parametrize("h, w", [(1, 1), (1, 9), (5, 3), (300, 517), (700, 260)])
@pytest.mark.parametrize("shift", [0, 64])
def test_grid_indices_gather_what_pad_image_pads(h, w, shift):
    img = torch.rand(1, 3, h, w)
    grid = plan_grid(h, w, 256, 128, shift)
    rows, cols = grid_indices(grid)
    assert torch.equal(img[:, :, rows][..., cols], pad_image(img, grid))


@pytest.mark.parametrize("h, w, overlap", [(300, 517, 128), (700, 300, 192), (600, 400, 0)])
def test_rows_are_the_whole_image_maps_bit_for_bit(h, w, overlap, single_thread):
    torch.manual_seed(0)
    net = SvbrdfUNet(NetConfig(ngf=4)).eval()
    img = torch.rand(1, 3, h, w) * 2 - 1
    whole = _channels(predict_tiled(net.predict, img, 256, overlap))
    got = np.zeros_like(whole)
    seen = 0
    kept = []
    for y0, block in blend_rows(net.predict, tensor_rows(img), h, w, 256, overlap):
        assert y0 == seen and block.shape[0] == 10 and block.shape[2] == w
        assert block.shape[1] <= 256  # one band of accumulators, never the whole image
        got[:, y0 : y0 + block.shape[1]] = block
        kept.append((y0, block))
        seen = y0 + block.shape[1]
    assert seen == h
    np.testing.assert_array_equal(got, whole)
    # Each block is the caller's: the maker does not touch it once yielded (a writer holds it
    # while the next one is made).
    for y0, block in kept:
        np.testing.assert_array_equal(block, whole[:, y0 : y0 + block.shape[1]])


def test_rows_reach_the_writer_before_the_last_tile_is_run():
    calls = []

    def predict(batch):
        calls.append(len(batch))
        return _pointwise(batch)

    img = torch.rand(1, 3, 1000, 300) * 2 - 1
    rows = blend_rows(predict, tensor_rows(img), 1000, 300, 256, 128)
    next(rows)
    total = plan_grid(1000, 300, 256, 128).count
    assert 0 < sum(calls) < total / 2


@pytest.mark.parametrize("h, w, factor, strip", [(64, 48, 4, 16), (37, 23, 5, 7), (10, 10, 1, 3)])
def test_box_downsampler_averages_boxes_from_any_strips(h, w, factor, strip):
    rng = np.random.default_rng(0)
    img = rng.random((2, h, w), dtype=np.float32)
    box = BoxDownsampler(2, h, w, factor)
    for y in range(0, h, strip):
        box.add(y, img[:, y : y + strip])
    out = box.result()
    assert out.shape == (2, -(-h // factor), -(-w // factor))
    for i in range(out.shape[1]):
        for j in range(out.shape[2]):
            ref = img[:, i * factor : (i + 1) * factor, j * factor : (j + 1) * factor].mean((1, 2))
            np.testing.assert_allclose(out[:, i, j], ref, rtol=1e-5)
