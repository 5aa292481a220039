import pytest
import torch

from swatch.maps import Svbrdf
from swatch.net.unet import NetConfig, SvbrdfUNet
from swatch.train.calibration import CALIBRATED_CHANNELS, calibrate_readout_, solve_tanh_offset


def _constant_material(size: int = 256) -> Svbrdf:
    one = torch.ones(1, 1, size, size)
    normal = torch.cat([0 * one, 0 * one, one], 1)
    diffuse = torch.cat([0.6 * one, 0.3 * one, 0.1 * one], 1)
    return Svbrdf(normal, diffuse, 0.8 * one, 0.04 * one.expand(1, 3, size, size))


def test_offset_gives_the_wanted_tanh_means():
    z = torch.randn(4, 500, generator=torch.Generator().manual_seed(0)) * 2 + 1
    goal = torch.tensor([0.3, -0.5, 0.0, 0.9])
    b = solve_tanh_offset(z, goal)
    assert torch.allclose(torch.tanh(z + b[:, None]).mean(1), goal, atol=1e-5)


def test_offset_refuses_mismatched_shapes():
    with pytest.raises(ValueError, match="pre_tanh"):
        solve_tanh_offset(torch.zeros(3, 10), torch.zeros(2))


def test_calibration_matches_the_exemplar_means_and_leaves_normals_alone():
    torch.manual_seed(0)
    net = SvbrdfUNet(NetConfig(ngf=4)).eval()
    material = _constant_material()
    want = material.to_network()[0, CALIBRATED_CHANNELS].mean((1, 2))
    b = calibrate_readout_(net, [material], 256, torch.Generator().manual_seed(1))
    assert b.shape == (7,)
    assert torch.equal(net.output_shift[:2], torch.zeros(2))
    from swatch.images import log_encode
    from swatch.render.scenes import render_input

    # Fresh renders of the same exemplar: the calibrated means land on the exemplar's.
    with torch.no_grad():
        x = log_encode(render_input(material, torch.Generator().manual_seed(7)))
        got = net(x)[0, CALIBRATED_CHANNELS].mean((1, 2))
    assert torch.allclose(got, want, atol=0.05), (got, want)
    net.output_shift.zero_()
    with torch.no_grad():
        uncalibrated = net(x)[0, CALIBRATED_CHANNELS].mean((1, 2))
    assert (uncalibrated - want).abs().max() > 0.2


def test_the_shift_is_not_part_of_the_saved_state():
    net = SvbrdfUNet(NetConfig(ngf=4))
    assert "output_shift" not in net.state_dict()
    assert torch.equal(net.output_shift, torch.zeros(9))
