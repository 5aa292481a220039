import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from swatch.errors import SwatchError
from swatch.maps import Svbrdf
from swatch.net.unet import NetConfig, SvbrdfUNet
from swatch.tiling import gaussian_window, pad_image, plan_grid, predict_tiled, seam_ratio


def _pointwise(batch: torch.Tensor) -> Svbrdf:
    """A fake network whose output at a pixel depends only on that pixel (exactly blendable)."""
    x = (batch + 1) / 2
    n = torch.stack([x[:, 0] - 0.5, x[:, 1] - 0.5, torch.ones_like(x[:, 0])], 1)
    return Svbrdf(torch.nn.functional.normalize(n, dim=1), x, x[:, 1:2], x.flip(1))


def test_window_values():
    w = gaussian_window(512)
    assert w.max() == pytest.approx(1.0, abs=1e-4)
    # The plain Gaussian is 0.044 at the edge (docs/design.md §7.2); ours is lowered to reach 0
    # there so a tile's share of the blend grows continuously from its border.
    assert float(w[0, 256]) == pytest.approx(1e-4, rel=1e-3) and float(w[256, 0]) == pytest.approx(
        1e-4, rel=1e-3
    )
    g = torch.exp(-0.5 * ((torch.linspace(0, 1, 512, dtype=torch.float64) - 0.5) / 0.2) ** 2)
    expected = ((g - g[0]) / (1 - g[0])).clamp_min(1e-4)
    assert torch.allclose(w[256].double(), expected * expected[256], atol=1e-6)
    assert float(w[1, 256]) > 0


@settings(max_examples=25, deadline=None)
@given(h=st.integers(1, 700), w=st.integers(1, 700))
def test_any_size_round_trips_in_shape_and_pointwise_values(h, w):
    img = torch.rand(1, 3, h, w) * 2 - 1
    out = predict_tiled(_pointwise, img, tile=256, overlap=128, batch_size=3)
    assert (out.height, out.width) == (h, w)
    expected = _pointwise(img)
    assert torch.allclose(out.diffuse, expected.diffuse, atol=1e-5)
    assert torch.allclose(out.normal, expected.normal, atol=1e-5)


@settings(max_examples=10, deadline=None)
@given(
    h=st.integers(1, 600),
    w=st.integers(1, 600),
    value=st.floats(-1, 1, width=32, allow_subnormal=False),
    bs=st.integers(1, 5),
)
def test_constant_image_is_reproduced_exactly_with_any_batch(h, w, value, bs):
    img = torch.full((1, 3, h, w), value)
    out = predict_tiled(_pointwise, img, tile=256, overlap=128, batch_size=bs)
    ref = _pointwise(img[:, :, :1, :1])
    assert torch.allclose(out.diffuse, ref.diffuse.expand_as(out.diffuse), atol=1e-6)


def test_real_network_independent_of_tile_batch_and_deterministic():
    torch.manual_seed(0)
    net = SvbrdfUNet(NetConfig(ngf=4)).eval()
    img = torch.rand(1, 3, 300, 520) * 2 - 1
    a = predict_tiled(net.predict, img, tile=256, overlap=128, batch_size=1)
    b = predict_tiled(net.predict, img, tile=256, overlap=128, batch_size=4)
    assert torch.allclose(a.diffuse, b.diffuse, atol=1e-5)
    assert torch.allclose(a.normal.norm(dim=1), torch.ones(1, 300, 520), atol=1e-5)


def test_memmap_path_matches_in_memory():
    img = torch.rand(1, 3, 70, 90) * 2 - 1
    a = predict_tiled(_pointwise, img, tile=256, overlap=128)
    b = predict_tiled(_pointwise, img, tile=256, overlap=128, memmap_pixels=10)
    assert torch.allclose(a.specular, b.specular)


def test_grid_covers_with_margin_and_pads_tiny_images():
    g = plan_grid(1000, 700, 512, 256)
    assert g.padded_height >= 1000 + 256 and (g.padded_height - 512) % 256 == 0
    assert pad_image(torch.rand(1, 3, 1, 1), plan_grid(1, 1, 256, 128)).shape[-2:] == (256, 256)
    assert pad_image(torch.rand(1, 3, 2, 3), plan_grid(2, 3, 256, 128)).shape[-2:] == (256, 256)


@pytest.mark.parametrize("tile,overlap", [(500, 256), (0, 0), (512, 512), (512, -1)])
def test_bad_tiling_is_refused(tile, overlap):
    with pytest.raises(SwatchError):
        plan_grid(100, 100, tile, overlap)


def test_seam_ratio_detects_seams():
    smooth = torch.rand(1, 3, 1, 1).expand(1, 3, 600, 600) + torch.linspace(0, 1, 600)
    assert seam_ratio(smooth, 256, 128) == pytest.approx(1.0, abs=0.05)
    g = plan_grid(600, 600, 256, 128)
    seamy = smooth.clone()
    edge = 128 + 256 - g.pad_left  # a tile edge column inside the image
    seamy[..., :, edge:] += 0.5
    assert seam_ratio(seamy, 256, 128) > 2


def test_shifted_grid_moves_tile_edges_by_the_shift():
    base, moved = plan_grid(1000, 700, 256, 128), plan_grid(1000, 700, 256, 128, shift=64)
    edges = lambda g, pad, n: {i * g.stride - pad for i in range(n)}  # noqa: E731
    ex_base = edges(base, base.pad_left, base.nx)
    ex_moved = edges(moved, moved.pad_left, moved.nx)
    assert {e % base.stride for e in ex_moved} == {(e + 64) % base.stride for e in ex_base}
    for g in (base, moved):  # every image pixel is covered with margin on both sides
        assert g.pad_left >= 64 and g.padded_width - g.pad_left - 700 >= 64
        assert g.pad_top >= 64 and g.padded_height - g.pad_top - 1000 >= 64


def test_shifted_grid_predicts_the_same_for_a_pointwise_net():
    photo = torch.rand(1, 3, 300, 410)
    a = predict_tiled(_pointwise, photo, 256, 128)
    b = predict_tiled(_pointwise, photo, 256, 128, shift=64)
    assert torch.allclose(a.diffuse, b.diffuse, atol=1e-5)


def test_seam_ratio_with_shifted_reference_ignores_grid_aligned_content():
    # Content whose edges fall exactly on the tile borders (a facade repeating every stride).
    pad = plan_grid(512, 512, 256, 128).pad_left
    x = torch.arange(512).float()
    stripes = (((x + pad) // 128) % 2)[None, None, None, :].expand(1, 3, 512, 512).contiguous()
    assert seam_ratio(stripes, 256, 128) > 5  # the raw ratio calls the content a seam
    assert seam_ratio(stripes, 256, 128, reference=stripes) == pytest.approx(1.0)
    seamy = stripes.clone()
    grid = plan_grid(512, 512, 256, 128)
    edge = grid.stride - grid.pad_left + 256
    seamy[..., :, edge:] += 0.3
    assert seam_ratio(seamy, 256, 128, reference=stripes) > 1.1  # above the goal of 1.1


def test_no_overlap_still_weights_every_pixel():
    photo = torch.rand(1, 3, 300, 520)
    out = predict_tiled(_pointwise, photo, 256, 0)
    assert torch.allclose(out.diffuse, _pointwise(photo).diffuse, atol=1e-5)
