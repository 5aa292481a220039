import json

import pytest
import torch

from swatch.errors import SwatchError
from swatch.net.unet import NetConfig, SvbrdfUNet
from swatch.net.weights import load_weights, save_weights


def test_round_trip_fp32_and_fp16(tmp_path):
    torch.manual_seed(0)
    net = SvbrdfUNet(NetConfig(ngf=4)).eval()
    x = torch.randn(1, 3, 256, 256)
    p = save_weights(net, tmp_path / "w.safetensors", metadata={"scene": "ambient"})
    back, info = load_weights(p)
    assert info["scene"] == "ambient" and info["net"]["ngf"] == 4
    assert torch.equal(back(x), net(x))
    p16 = save_weights(net, tmp_path / "h.safetensors", half=True)
    back16, _ = load_weights(p16)
    assert (back16(x) - net(x)).abs().max() < 1e-2
    assert p16.stat().st_size < p.stat().st_size * 0.6


def test_truncated_file_is_one_line_error(tmp_path):
    net = SvbrdfUNet(NetConfig(ngf=4))
    p = save_weights(net, tmp_path / "w.safetensors")
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    with pytest.raises(SwatchError, match="corrupt or truncated") as e:
        load_weights(p)
    assert "\n" not in str(e.value) and str(p) in str(e.value)


def test_other_preset_is_refused(tmp_path):
    p = save_weights(SvbrdfUNet(NetConfig(ngf=4)), tmp_path / "w.safetensors")
    with pytest.raises(SwatchError, match="ngf=4, expected ngf=8"):
        load_weights(p, expect=NetConfig(ngf=8))
    # a sidecar that lies about the architecture is caught by the shape check
    side = tmp_path / "w.json"
    info = json.loads(side.read_text())
    info["net"]["ngf"] = 8
    side.write_text(json.dumps(info))
    with pytest.raises(SwatchError, match="shape"):
        load_weights(p)


def test_missing_files(tmp_path):
    with pytest.raises(SwatchError, match="not found"):
        load_weights(tmp_path / "nope.safetensors")
    p = save_weights(SvbrdfUNet(NetConfig(ngf=4)), tmp_path / "w.safetensors")
    (tmp_path / "w.json").unlink()
    with pytest.raises(SwatchError, match="sidecar is missing"):
        load_weights(p)
