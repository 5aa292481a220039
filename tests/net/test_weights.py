import errno
import json
import os
import stat
from pathlib import Path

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


@pytest.mark.parametrize("mask", [0o022, 0o002])
def test_weights_files_get_the_users_umask(tmp_path, mask):
    # Weights are shared files (shipped, copied to other machines): not owner-only.
    before = os.umask(mask)
    try:
        p = save_weights(SvbrdfUNet(NetConfig(ngf=4)), tmp_path / "w.safetensors")
    finally:
        os.umask(before)
    assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~mask
    assert stat.S_IMODE(p.with_suffix(".json").stat().st_mode) == 0o666 & ~mask
    assert sorted(q.name for q in tmp_path.iterdir()) == ["w.json", "w.safetensors"]


def test_full_disk_leaves_neither_file(tmp_path, monkeypatch):
    import swatch.net.weights as weights

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    net = SvbrdfUNet(NetConfig(ngf=4))
    monkeypatch.setattr(weights, "save_file", full)
    with pytest.raises(SwatchError, match=r"could not write the weights: No space left"):
        save_weights(net, tmp_path / "w.safetensors")
    assert list(tmp_path.iterdir()) == []
    monkeypatch.undo()
    real_write_text = Path.write_text

    def full_text(self, *args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(Path, "write_text", full_text)
    with pytest.raises(SwatchError, match=r"could not write the weights sidecar"):
        save_weights(net, tmp_path / "w.safetensors")
    monkeypatch.setattr(Path, "write_text", real_write_text)
    assert list(tmp_path.iterdir()) == []  # tensors without their sidecar are removed too
