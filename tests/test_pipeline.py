import json

import pytest
import torch

import swatch.methods.net as net_method
from swatch.cli import main
from swatch.maps import Svbrdf
from swatch.pipeline import exposure_gain, run_transfer, transfer
from swatch.render.scenes import render_input
from swatch.synth.procedural import generate
from swatch.train.finetune import FinetuneConfig


@pytest.fixture
def scene():
    gt = generate(7, size=(96, 160))
    photo = render_input(gt, torch.Generator().manual_seed(0), augment=False)
    return gt, photo, [gt.crop(0, 0, 64, 64).clone()]


def test_transfer_api_returns_full_size_svbrdf(scene, tiny_weights, single_thread):
    gt, photo, ex = scene
    out = transfer(
        photo, ex, iterations=2, method="net", weights=tiny_weights(), tile=256, overlap=128
    )
    assert isinstance(out, Svbrdf) and (out.height, out.width) == (96, 160)
    out.validate()


def test_lookup_and_pretrained_normals(scene, tiny_weights, single_thread):
    gt, photo, ex = scene
    look = run_transfer(photo, ex, method="lookup")
    assert (look.svbrdf.height, look.svbrdf.width) == (96, 160)
    cfg = FinetuneConfig(iterations=1)
    r = run_transfer(
        photo,
        ex,
        finetune=cfg,
        method="net",
        weights=tiny_weights(),
        tile=256,
        overlap=128,
        keep_pretrained_normals="on",
    )
    assert r.info["normals_from"] == "pretrained"
    base = run_transfer(
        photo, ex, do_finetune=False, method="net", weights=tiny_weights(), tile=256, overlap=128
    )
    assert torch.allclose(r.svbrdf.normal, base.svbrdf.normal, atol=1e-6)


def test_patch_method_uses_its_config_and_refuses_bad_settings(scene, single_thread):
    from swatch.errors import SwatchError
    from swatch.methods.patch import PatchConfig

    gt, photo, ex = scene
    calls = []
    r = run_transfer(
        photo,
        ex,
        method="patch",
        patch=PatchConfig(seed=4, library_size=20_000),
        on_progress=lambda d, t: calls.append((d, t)),
    )
    assert (r.svbrdf.height, r.svbrdf.width) == (96, 160)
    assert r.info["method"] == "patch" and r.info["patch"]["seed"] == 4
    assert r.info["patch"]["library_size"] == 20_000 and "fitted_light" in r.info["patch"]
    assert calls and calls[-1][0] == calls[-1][1]
    with pytest.raises(SwatchError, match="patch_size"):
        run_transfer(photo, ex, method="patch", patch=PatchConfig(patch_size=4))


def test_a_collapsed_fine_tune_is_reported(scene, tiny_weights, single_thread, monkeypatch):
    from swatch.train.finetune import FinetuneHistory

    def collapsed(model, exemplars, cfg, **kw):
        return FinetuneHistory(losses=[0.5, 9.0], rollbacks=[420])

    monkeypatch.setattr(net_method, "finetune", collapsed)
    gt, photo, ex = scene
    r = run_transfer(photo, ex, method="net", weights=tiny_weights(), tile=256, overlap=128)
    assert r.info["finetune"]["rollbacks"] == [420]
    assert any("collapsed at step(s) [420]" in n for n in r.info["notices"])


def test_exposure_modes(scene):
    gt, photo, ex = scene
    assert exposure_gain("none", photo, ex) == 1.0
    assert exposure_gain("1", photo, ex) == pytest.approx(2.0)
    # auto undoes a global gain applied to the photo (to within the estimator's accuracy)
    g1 = exposure_gain("auto", photo, ex)
    g2 = exposure_gain("auto", photo * 0.5, ex)
    assert g2 / g1 == pytest.approx(2.0, rel=0.05)


def test_cli_transfer_writes_complete_folder(scene, tiny_weights, tmp_path, single_thread):
    from swatch.color import linear_to_srgb
    from swatch.materials import save_material
    from swatch.outputs import write_image

    gt, photo, ex = scene
    write_image(linear_to_srgb(photo[0]), tmp_path / "photo.png")
    save_material(ex[0], tmp_path / "ex")
    out = tmp_path / "out"
    args = [
        "transfer",
        str(tmp_path / "photo.png"),
        "-e",
        str(tmp_path / "ex"),
        "--method",
        "net",
        "-o",
        str(out),
        "--iterations",
        "1",
        "--weights",
        str(tiny_weights()),
        "--tile",
        "256",
        "--overlap",
        "128",
        "--save-finetuned",
        str(tmp_path / "ft.safetensors"),
    ]
    assert main(args) == 0
    for name in (
        "normal.png",
        "diffuse.png",
        "specular.png",
        "roughness.png",
        "basecolor.png",
        "metallic.png",
        "preview.png",
        "render_top.png",
        "material.json",
    ):
        assert (out / name).exists(), name
    meta = json.loads((out / "material.json").read_text())["metadata"]
    assert meta["seed"] == 0 and meta["weights"]["sha256"] and "gain" in meta["exposure"]
    assert (tmp_path / "ft.safetensors").exists()
    # an existing result is never overwritten without --force, and stays intact
    before = (out / "diffuse.png").read_bytes()
    assert main(args) == 2
    assert (out / "diffuse.png").read_bytes() == before
    # reuse of the fine-tuned weights without fine-tuning
    args2 = [
        "transfer",
        str(tmp_path / "photo.png"),
        "-e",
        str(tmp_path / "ex"),
        "-o",
        str(tmp_path / "out2"),
        "--weights",
        str(tmp_path / "ft.safetensors"),
        "--no-finetune",
        "--tile",
        "256",
        "--overlap",
        "128",
    ]
    assert main(args2) == 0


def test_transfer_maps_flat_fine_tune_keywords_into_the_groups(scene, tiny_weights, monkeypatch):
    from swatch.train.finetune import FinetuneHistory

    seen = []

    def capture(model, exemplars, cfg, **kw):
        seen.append(cfg)
        return FinetuneHistory(losses=[0.5])

    monkeypatch.setattr(net_method, "finetune", capture)
    gt, photo, ex = scene
    kw = {"method": "net", "weights": tiny_weights(), "tile": 256, "overlap": 128}
    transfer(photo, ex, iterations=3, seed=7, augment=False, exemplar_scale=1.5, lr=1e-3, **kw)
    cfg = seen[-1]
    assert (cfg.iterations, cfg.seed, cfg.optim.lr) == (3, 7, 1e-3)
    assert cfg.sampling.augment is False and cfg.sampling.exemplar_scale == 1.5
    assert cfg.loss == FinetuneConfig().loss and cfg.guard == FinetuneConfig().guard
    # Dotted paths, and flat keywords on top of a given config.
    base = FinetuneConfig(iterations=2).updated(map_weight=0.5)
    transfer(photo, ex, finetune=base, **{"optim.beta1": 0.9}, **kw)
    cfg = seen[-1]
    assert (cfg.iterations, cfg.loss.map_weight, cfg.optim.beta1) == (2, 0.5, 0.9)


LIBRARY_ERRORS = {
    "tile": {"tile": 100},
    "overlap": {"overlap": 512},
    "tile_batch": {"tile_batch": 0},
    "gamma": {"gamma": 0.0},
    "method": {"method": "magic"},
    "device": {"device": "gpu"},
    "init": {"init": "pretrained"},
    "exposure": {"exposure": "bright"},
    "iterations": {"iterations": -1},
    "exemplar_scale": {"exemplar_scale": 0.0},
    "crop_size": {"crop_size": 300},
}


@pytest.mark.parametrize("parameter", sorted(LIBRARY_ERRORS))
def test_library_errors_name_the_python_parameter_not_a_flag(
    scene, tiny_weights, monkeypatch, parameter
):
    from swatch.errors import ParameterError

    def no_work(*a, **k):
        raise AssertionError("fine-tuning started despite a bad option")

    monkeypatch.setattr(net_method, "finetune", no_work)
    gt, photo, ex = scene
    with pytest.raises(ParameterError) as caught:
        kw = {"method": "net", "weights": tiny_weights(), **LIBRARY_ERRORS[parameter]}
        transfer(photo, ex, **kw)
    e = caught.value
    assert isinstance(e, ValueError) and e.parameter == parameter
    assert str(e).startswith(f"{parameter} "), str(e)
    assert "--" not in str(e), str(e)


def test_keep_pretrained_normals_modes():
    from swatch.methods.net import resolve_keep_pretrained_normals as keep

    assert keep("auto", 2, 2) and not keep("auto", 1, 2) and not keep("auto", 2, 2, "random")
    assert keep("ON", 0, 2) and not keep("off", 2, 2) and keep(True, 0, 1) and not keep(False, 1, 1)
    with pytest.raises(ValueError, match="keep_pretrained_normals"):
        keep("maybe", 0, 1)
    with pytest.raises(ValueError, match="keep_pretrained_normals"):
        keep(1, 0, 1)


def test_a_photo_above_the_pixel_limit_is_refused_as_image_files_are():
    """The photo limit and the image-file guard are one constant, stated alike."""
    from swatch.defaults import MAX_PIXELS_LABEL
    from swatch.errors import SwatchError
    from swatch.pipeline import _as_photo

    over = torch.zeros(1, 3, 1, 1).expand(1, 3, 16385, 16384)  # a view: no memory
    with pytest.raises(SwatchError, match="16384x16385 px, above the limit of 16384² px"):
        _as_photo(over, None)
    assert MAX_PIXELS_LABEL == "16384² px (268 MP)"
