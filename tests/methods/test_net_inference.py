"""The net method's inference: one whole-image pass when the photo fits, tiles above."""

import pytest
import torch

import swatch.methods.net as net_method
from swatch.errors import ParameterError
from swatch.methods.net import resolve_inference
from swatch.pipeline import run_transfer
from swatch.render.scenes import render_input
from swatch.synth.procedural import generate
from swatch.tiling import predict_tiled, predict_whole, whole_image_grid, whole_image_pixels

MAPS = ("normal", "diffuse", "roughness", "specular")


@pytest.fixture(scope="module")
def tiny_net():
    from swatch.net.unet import NetConfig, SvbrdfUNet

    torch.manual_seed(0)
    return SvbrdfUNet(NetConfig(ngf=4)).eval()


@pytest.fixture
def scene():
    gt = generate(7, size=(96, 160))
    photo = render_input(gt, torch.Generator().manual_seed(0), augment=False)
    return photo, [gt.crop(0, 0, 64, 64).clone()]


def test_auto_is_whole_up_to_the_threshold_of_padded_pixels(monkeypatch):
    assert whole_image_pixels(768, 1024) == 768 * 1024
    assert whole_image_pixels(257, 1) == 512 * 256  # padded up to multiples of 256
    monkeypatch.setattr(net_method, "WHOLE_IMAGE_PIXELS", 768 * 1024)
    assert resolve_inference("auto", 768, 1024) == "whole"
    assert resolve_inference("auto", 769, 1024) == "tiles"  # pads to 1024 × 1024
    assert resolve_inference("whole", 4000, 4000) == "whole"
    assert resolve_inference("tiles", 10, 10) == "tiles"
    with pytest.raises(ParameterError, match="inference"):
        resolve_inference("tile", 10, 10)


def test_whole_grid_pads_evenly_to_multiples():
    g = whole_image_grid(300, 513)
    assert (g.padded_height, g.padded_width) == (512, 768)
    assert (g.pad_top, g.pad_left) == (106, 127)


def test_whole_pass_is_the_network_on_the_photo_cropped_back(tiny_net):
    gen = torch.Generator().manual_seed(1)
    x = torch.rand(1, 3, 256, 512, generator=gen) * 2 - 1
    calls = []
    out = predict_whole(tiny_net.predict, x, on_tile=lambda d, t: calls.append((d, t)))
    with torch.no_grad():
        ref = tiny_net.predict(x)
    assert calls == [(1, 1)]
    for name in MAPS:
        assert torch.allclose(getattr(out, name), getattr(ref, name), atol=1e-6), name
    y = torch.rand(1, 3, 100, 301, generator=gen) * 2 - 1
    small = predict_whole(tiny_net.predict, y)
    assert (small.height, small.width) == (100, 301)
    small.validate()
    assert torch.allclose(small.normal.norm(dim=1), torch.ones(1, 100, 301), atol=1e-5)


def test_small_photos_take_one_pass_and_record_it(scene, tiny_weights, single_thread):
    photo, ex = scene
    kw = dict(do_finetune=False, method="net", weights=tiny_weights(), runtime="torch")
    r = run_transfer(photo, ex, **kw)
    assert r.info["inference"] == "whole"
    model, _ = net_method.load_network(tiny_weights(), "prior", 0, "cpu")
    from swatch.color import log_encode

    ref = predict_whole(model.eval().predict, log_encode(r.photo))
    for name in MAPS:
        assert torch.allclose(getattr(r.svbrdf, name), getattr(ref, name), atol=1e-6), name


def test_above_the_threshold_photos_are_tiled(scene, tiny_weights, single_thread, monkeypatch):
    photo, ex = scene
    monkeypatch.setattr(net_method, "WHOLE_IMAGE_PIXELS", 0)
    kw = dict(do_finetune=False, method="net", weights=tiny_weights(), runtime="torch")
    r = run_transfer(photo, ex, tile=256, overlap=128, **kw)
    assert r.info["inference"] == "tiles"
    model, _ = net_method.load_network(tiny_weights(), "prior", 0, "cpu")
    from swatch.color import log_encode

    ref = predict_tiled(model.eval().predict, log_encode(r.photo), 256, 128)
    for name in MAPS:
        assert torch.allclose(getattr(r.svbrdf, name), getattr(ref, name), atol=1e-6), name


def test_kept_pretrained_normals_come_from_the_same_inference(scene, tiny_weights, single_thread):
    from swatch.train.finetune import FinetuneConfig

    photo, ex = scene
    kw = dict(method="net", weights=tiny_weights(), runtime="torch")
    tuned = run_transfer(
        photo, ex, finetune=FinetuneConfig(iterations=1), keep_pretrained_normals="on", **kw
    )
    base = run_transfer(photo, ex, do_finetune=False, **kw)
    assert tuned.info["inference"] == base.info["inference"] == "whole"
    assert tuned.info["normals_from"] == "pretrained"
    assert torch.allclose(tuned.svbrdf.normal, base.svbrdf.normal, atol=1e-6)


def test_whole_onnx_pass_gives_the_torch_maps_within_one_level(scene, tiny_weights):
    pytest.importorskip("onnxruntime")
    pytest.importorskip("onnx")
    photo, ex = scene
    kw = dict(do_finetune=False, method="net", weights=tiny_weights())
    a = run_transfer(photo, ex, runtime="torch", **kw)
    b = run_transfer(photo, ex, runtime="onnx", **kw)
    assert b.info["runtime"] == "onnx" and b.info["inference"] == "whole"
    assert "export_s" in b.info["timings"]
    for name in MAPS:
        diff = (getattr(a.svbrdf, name) - getattr(b.svbrdf, name)).abs().max()
        assert float(diff) < 1 / 255, name


def test_a_bad_inference_setting_is_refused_before_fine_tuning(scene):
    from swatch.methods.base import MethodOptions

    photo, ex = scene
    method = net_method.NetMethod(MethodOptions(settings={"inference": "half"}))
    with pytest.raises(ParameterError, match="inference"):
        method.prepare(ex, {}, {})
