import pytest
import torch

from swatch.net.unet import PRESETS, NetConfig, SvbrdfUNet, count_parameters


def test_paper_preset_matches_reference_parameter_count():
    # The network of Deschaintre et al. 2018 has 57,301,209 trainable values (docs/design.md §4.2).
    assert count_parameters(SvbrdfUNet(PRESETS["paper"])) == 57_301_209


def test_compact_is_smaller_and_outputs_nine_tanh_channels():
    net = SvbrdfUNet(NetConfig(ngf=4)).eval()
    out = net(torch.randn(2, 3, 256, 512))
    assert out.shape == (2, 9, 256, 512)
    assert out.abs().max() <= 1
    assert count_parameters(SvbrdfUNet(PRESETS["compact"])) < count_parameters(
        SvbrdfUNet(PRESETS["medium"])
    )


def test_inference_is_deterministic_and_training_uses_dropout():
    torch.manual_seed(0)
    net = SvbrdfUNet(NetConfig(ngf=4))
    x = torch.randn(1, 3, 256, 256)
    net.eval()
    assert torch.equal(net(x), net(x))
    net.train()
    assert not torch.equal(net(x), net(x))


def test_rejects_sizes_that_are_not_multiples_of_256():
    net = SvbrdfUNet(NetConfig(ngf=4)).eval()
    with pytest.raises(ValueError, match="multiples of 256"):
        net(torch.zeros(1, 3, 200, 256))
    with pytest.raises(ValueError, match=r"\[B, 3, H, W\]"):
        net(torch.zeros(1, 4, 256, 256))


def test_global_track_sees_the_whole_image():
    # A change far from a pixel must reach it through the global features.
    torch.manual_seed(0)
    net = SvbrdfUNet(NetConfig(ngf=4)).eval()
    x = torch.zeros(1, 3, 256, 256)
    y = x.clone()
    y[..., 200:, 200:] = 1
    assert not torch.allclose(net(x)[..., :8, :8], net(y)[..., :8, :8])


def test_scale_relief_scales_only_the_pre_tanh_normal_channels():
    torch.manual_seed(0)
    net = SvbrdfUNet(NetConfig(ngf=4)).eval()
    x = torch.randn(1, 3, 256, 256)
    with torch.no_grad():
        before = net(x).double()
        after = net.scale_relief_(0.5)(x).double()
    assert torch.allclose(after[:, 2:], before[:, 2:])
    assert torch.allclose(torch.atanh(after[:, :2]), 0.5 * torch.atanh(before[:, :2]), atol=1e-5)
    assert not torch.allclose(after[:, :2], before[:, :2])


def test_scale_relief_zero_gives_flat_normals_and_rejects_bad_gains():
    net = SvbrdfUNet(NetConfig(ngf=4)).eval()
    with torch.no_grad():
        normal = net.scale_relief_(0.0).predict(torch.randn(1, 3, 256, 256)).normal
    assert torch.equal(normal[:, 2], torch.ones_like(normal[:, 2]))
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="relief gain"):
            net.scale_relief_(bad)
