"""The user workflows (docs/design.md §1) through the CLI, with tiny networks (about a second each).

``tests/test_pipeline.py`` checks one transfer's folder; here: the on-site workflow
(``capture`` → ``transfer``), ``demo`` end to end, the flat-normal hint, ``--no-augment``,
determinism of a whole run, the provenance in ``material.json``, the preview files, and the
``swatch.transfer`` Python API.
"""

from __future__ import annotations

import json
import shlex
from pathlib import Path

import pytest
import torch
from PIL import Image

import swatch
import swatch.demo
import swatch.methods.net
import swatch.pipeline
import swatch.train.finetune
from swatch.cli import main
from swatch.color import linear_to_srgb
from swatch.maps import Svbrdf
from swatch.materials import save_material
from swatch.outputs import write_image
from swatch.readers import load_material
from swatch.render import render_flash_input, render_input
from swatch.synth.procedural import generate
from swatch.train.losses import make_loss

pytestmark = pytest.mark.usefixtures("single_thread", "eager_loss")

SIZE = 64


@pytest.fixture
def eager_loss(monkeypatch):
    """Fine-tune with the eager loss: compiling its renders costs more than these runs."""
    monkeypatch.setattr(swatch.train.finetune, "make_loss", lambda **kw: make_loss())


@pytest.fixture
def scene(tmp_path) -> tuple[Path, Path, Svbrdf]:
    """A photo of a procedural material and an exemplar folder of the same material."""
    material = generate(3, SIZE)
    photo = render_input(material, torch.Generator().manual_seed(0))
    photo_path = write_image(linear_to_srgb(photo[0]), tmp_path / "photo.png")
    return photo_path, save_material(material, tmp_path / "exemplar"), material


def _run(capsys, *args) -> tuple[int, str, str]:
    rc = main([str(a) for a in args])
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return rc, out, err


def _transfer_args(photo, exemplar, out, weights, *extra) -> list:
    return [
        "transfer",
        photo,
        "-e",
        exemplar,
        "-o",
        out,
        "--method",
        "net",
        "--weights",
        weights,
        *extra,
    ]


def _meta(folder: Path) -> dict:
    return json.loads((folder / "material.json").read_text())["metadata"]


# ---------------------------------------------------------------------- on-site workflow
def test_capture_then_transfer(capsys, tiny_weights, tmp_path, scene):
    photo, _, material = scene
    flash = render_flash_input(material, torch.Generator().manual_seed(1))
    flash_path = write_image(linear_to_srgb(flash[0]), tmp_path / "closeup.png")
    exemplar = tmp_path / "captured"
    rc, out, err = _run(
        capsys,
        "capture",
        flash_path,
        "-o",
        exemplar,
        "--refine",
        "--refine-steps",
        "2",
        "--weights",
        tiny_weights("flash"),
    )
    assert rc == 0, err
    meta = _meta(exemplar)
    assert meta["workflow"] == "capture" and meta["refine_steps"] == 2
    before, after = meta["photo_rmse_network"], meta["photo_rmse_refined"]
    assert (
        f"{before:.4f} → {after:.4f} after 2 refinement steps" in out
    )  # reported, not only stored
    captured = load_material(exemplar)
    assert (captured.height, captured.width) == (256, 256)
    assert (exemplar / "preview.png").is_file()
    result = tmp_path / "result"
    args = _transfer_args(photo, exemplar, result, tiny_weights(), "--iterations", "1")
    rc, _, err = _run(capsys, *args)
    assert rc == 0, err
    assert load_material(result).height == SIZE


# ---------------------------------------------------------------------- demo
def test_demo_end_to_end(capsys, tmp_path, monkeypatch):
    # The real wall is 1024×768; a smaller one exercises the same code (exemplars stay 256 px).
    monkeypatch.setattr(swatch.demo, "DEMO_SIZE", (256, 320))
    out = tmp_path / "not" / "yet" / "demo"  # as on a fresh clone: parents are created
    rc, text, err = _run(capsys, "demo", "-o", out)
    assert rc == 0, err
    # stderr is not a terminal here: progress comes as plain lines, not a live bar.
    assert "bands: " in err and "fine-tune" not in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["size"] == [320, 256] and summary["method"] == "patch"
    assert set(summary["metrics"]) == {"mean", "lookup", "patch"}
    for name, metrics in summary["metrics"].items():
        assert f"| {name} | {metrics['normal']:.4f} |" in text  # the printed RMSE table
    for name in ("lookup", "patch"):
        assert (out / name / "preview.png").is_file()
        assert load_material(out / name).width == 320
    # the default method beats the floor on this wall
    assert summary["metrics"]["patch"]["render_rmse"] < summary["metrics"]["lookup"]["render_rmse"]
    assert len(list((out / "exemplars").iterdir())) == len(swatch.demo.DEMO_MATERIALS)
    assert load_material(out / "truth").height == 256
    with Image.open(out / "photo.png") as im:
        assert im.size == (320, 256)


def test_demo_with_the_network(capsys, tiny_weights, tmp_path, monkeypatch):
    monkeypatch.setattr(swatch.demo, "DEMO_SIZE", (256, 320))
    out = tmp_path / "demo"
    args = ("demo", "-o", out, "--method", "net", "--iterations", "1", "--weights", tiny_weights())
    rc, text, err = _run(capsys, *args)
    assert rc == 0, err
    assert "fine-tune: 1/1" in err and "tiles: " in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["iterations"] == 1 and set(summary["metrics"]) == {"pretrained", "finetuned"}
    for name in summary["metrics"]:
        assert (out / name / "preview.png").is_file()


# ---------------------------------------------------------------------- transfer options
def test_flat_exemplar_normals_suggest_keep_pretrained_normals(
    capsys, tiny_weights, tmp_path, scene
):
    photo, exemplar, material = scene
    flat = material.clone()
    flat.normal = torch.zeros_like(flat.normal)
    flat.normal[:, 2] = 1
    flat_dir = save_material(flat, tmp_path / "flat")
    common = ("--iterations", "0")
    rc, _, err = _run(
        capsys, *_transfer_args(photo, flat_dir, tmp_path / "a", tiny_weights(), *common)
    )
    assert rc == 0 and "hint:" not in err, err  # every exemplar flat: auto keeps the prior's
    meta = _meta(tmp_path / "a")
    assert meta["normals_from"] == "pretrained"
    assert meta["keep_pretrained_normals"] == {"mode": "auto", "kept": True, "flat_exemplars": [1]}
    # One flat exemplar beside a bumpy one: auto fine-tunes the normals and hints.
    rc, _, err = _run(
        capsys,
        *_transfer_args(photo, flat_dir, tmp_path / "b", tiny_weights(), *common),
        *("-e", exemplar),
    )
    assert rc == 0, err
    assert "hint: exemplar(s) [1] have flat normals: consider --keep-pretrained-normals on" in err
    assert "normals_from" not in _meta(tmp_path / "b")
    args = _transfer_args(photo, flat_dir, tmp_path / "c", tiny_weights(), *common)
    rc, _, err = _run(capsys, *args, "--keep-pretrained-normals", "OFF")
    assert rc == 0 and "normals_from" not in _meta(tmp_path / "c")
    rc, _, err = _run(capsys, *args, "--keep-pretrained-normals", "sometimes", "--force")
    assert rc == 2 and "'sometimes' is not one of 'auto', 'on', 'off'" in err


def test_no_augment_fine_tunes_on_plain_crops(capsys, tiny_weights, tmp_path, scene, monkeypatch):
    photo, exemplar, _ = scene
    seen = []
    real = swatch.methods.net.finetune

    def spy(model, exemplars, cfg, **kw):
        seen.append(cfg.sampling.augment)
        return real(model, exemplars, cfg, **kw)

    monkeypatch.setattr(swatch.methods.net, "finetune", spy)
    for flag, out in (([], "aug"), (["--no-augment"], "plain")):
        args = _transfer_args(photo, exemplar, tmp_path / out, tiny_weights(), "--iterations", "1")
        rc, _, err = _run(capsys, *args, *flag)
        assert rc == 0, err
    assert seen == [True, False]
    assert _meta(tmp_path / "plain")["finetune"]["sampling"]["augment"] is False


def _spy_on(monkeypatch, name: str, record) -> None:
    """Wrap ``swatch.train.finetune.<name>`` so that each call first shows ``record`` its
    arguments."""
    real = getattr(swatch.train.finetune, name)
    monkeypatch.setattr(
        swatch.train.finetune, name, lambda *a, **k: record(*a, **k) or real(*a, **k)
    )


def test_crop_size_reaches_the_fine_tune_and_bad_sizes_are_one_line(
    capsys, monkeypatch, tiny_weights, tmp_path, scene
):
    photo, exemplar, _ = scene
    seen = []
    _spy_on(monkeypatch, "exemplar_sample", lambda ex, size, *a, **k: seen.append(size))
    args = _transfer_args(photo, exemplar, tmp_path / "c512", tiny_weights(), "--iterations", "1")
    rc, _, err = _run(capsys, *args, "--crop-size", "512")
    assert rc == 0, err
    assert seen == [512] and _meta(tmp_path / "c512")["finetune"]["sampling"]["crop_size"] == 512
    args = _transfer_args(photo, exemplar, tmp_path / "bad", tiny_weights())
    rc, _, err = _run(capsys, *args, "--crop-size", "300")
    assert rc != 0 and "multiple of 256" in err and "--crop-size" in err
    assert not (tmp_path / "bad").exists()


def test_photo_lighting_reaches_the_fine_tune_and_is_recorded(
    capsys, monkeypatch, tiny_weights, tmp_path, scene
):
    photo, exemplar, _ = scene
    lit = []
    _spy_on(monkeypatch, "render_photo_lighting", lambda *a, **k: lit.append(1))
    args = _transfer_args(photo, exemplar, tmp_path / "lit", tiny_weights(), "--iterations", "4")
    rc, _, err = _run(capsys, *args, "--photo-lighting", "1")
    assert rc == 0, err
    assert len(lit) == 4  # share 1: every step under a photo lighting
    assert _meta(tmp_path / "lit")["finetune"]["lighting"]["photo_lighting"] == 1.0


def test_same_seed_same_result_files(capsys, tiny_weights, tmp_path, scene):
    """Fine-tuning and tiled inference together are deterministic (dropout off at inference)."""
    photo, exemplar, _ = scene
    for out in ("one", "two"):
        args = _transfer_args(photo, exemplar, tmp_path / out, tiny_weights(), "--iterations", "2")
        rc, _, err = _run(capsys, *args, "--seed", "5", "--bits", "16")
        assert rc == 0, err
    for name in ("normal.png", "diffuse.png", "roughness.png", "specular.png"):
        assert (tmp_path / "one" / name).read_bytes() == (tmp_path / "two" / name).read_bytes()


def test_material_json_records_provenance(capsys, tiny_weights, tmp_path, scene):
    photo, exemplar, _ = scene
    args = [str(a) for a in _transfer_args(photo, exemplar, tmp_path / "o", tiny_weights())]
    args += ["--iterations", "1", "--seed", "3"]
    rc, _, err = _run(capsys, *args)
    assert rc == 0, err
    meta = _meta(tmp_path / "o")
    # The command line as given to main(), also when not started as the `swatch` console script
    # (here: inside pytest, where sys.argv is pytest's).
    assert meta["command"] == shlex.join(["swatch", *args])
    assert meta["seed"] == 3 and meta["finetune"]["seed"] == 3
    assert len(meta["weights"]["sha256"]) == 64
    timings = meta["timings"]
    assert {"load_s", "finetune_s", "inference_s", "total_s"} <= set(timings)
    assert timings["total_s"] >= timings["finetune_s"] + timings["inference_s"]
    assert meta["exposure"]["mode"] == "auto" and meta["exposure"]["gain"] > 0


def test_previews_three_lights_and_the_sheet(capsys, tiny_weights, tmp_path, scene):
    photo, exemplar, _ = scene
    out = tmp_path / "o"
    rc, _, err = _run(
        capsys, *_transfer_args(photo, exemplar, out, tiny_weights(), "--iterations", "0")
    )
    assert rc == 0, err
    renders = sorted(p.name for p in out.glob("render_*.png"))
    assert renders == ["render_left.png", "render_top.png", "render_top_right.png"]
    assert sorted(_meta(out)["previews"]) == sorted([*renders, "preview.png"])
    with Image.open(out / "preview.png") as im:
        # photo | normal | diffuse | roughness | specular | re-render: six square panels of 256
        # px (the photo is square) with 4-px gaps.
        assert im.size == (6 * 256 + 5 * 4, 256)


# ---------------------------------------------------------------------- Python API
def test_swatch_transfer_is_the_python_api(tiny_weights, scene):
    _, exemplar, material = scene
    photo = render_input(material, torch.Generator().manual_seed(0))
    assert swatch.transfer is swatch.pipeline.transfer and "transfer" in swatch.__all__
    out = swatch.transfer(photo, [exemplar], iterations=0, method="net", weights=tiny_weights())
    assert isinstance(out, Svbrdf) and (out.height, out.width) == (SIZE, SIZE)
    out.validate()


# ---------------------------------------------------------------------- CLI basics
def test_version_and_short_help(capsys):
    rc, text, _ = _run(capsys, "--version")
    assert rc == 0 and text.strip() == f"swatch {swatch.__version__}"
    rc, text, _ = _run(capsys, "-h")
    assert rc == 0 and "transfer" in text and "--version" in text


def test_plain_progress_lines_are_rate_limited(capsys, monkeypatch):
    from swatch.cli.progress import PlainProgress

    clock = iter([0.0, 0.0, 1.0, 2.0, 7.0, 8.0, 9.0])
    monkeypatch.setattr("time.monotonic", lambda: next(clock))
    bar = PlainProgress(every_s=5.0)
    task = bar.add_task("fine-tune", total=10, extra="")
    for step in (1, 2, 5, 9, 10):  # at t = 0, 1, 2, 7, 8 (s)
        bar.update(task, completed=step, extra=f"loss {step / 10:.3f}")
    lines = capsys.readouterr().err.splitlines()
    assert [line.split(",")[0] for line in lines] == [
        "fine-tune: 1/10",
        "fine-tune: 9/10",
        "fine-tune: 10/10",
    ]
    assert "ETA" in lines[1] and "loss 0.900" in lines[1] and "ETA" not in lines[2]


def test_method_patch_writes_a_material_and_records_its_settings(capsys, tmp_path, scene):
    photo, exemplar, _ = scene
    out = tmp_path / "o"
    rc, out_text, err = _run(
        capsys, "transfer", photo, "-e", exemplar, "-o", out, "--method", "patch", "--seed", "2"
    )
    assert rc == 0, err
    assert "patch" in out_text and "fine-tune" not in out_text
    loaded = load_material(out)
    assert (loaded.height, loaded.width) == (SIZE, SIZE)
    meta = _meta(out)
    assert meta["method"] == "patch" and "finetune" not in meta
    assert meta["patch"]["seed"] == 2 and meta["patch"]["patch_size"] == 7
    assert meta["patch"]["index"] in ("faiss", "kdtree")
    assert "weights" not in meta and meta["timings"]["patch_s"] > 0


def test_plain_progress_eta_counts_from_a_tasks_first_update(capsys, monkeypatch):
    from swatch.cli.progress import PlainProgress

    clock = iter([0.0, 100.0, 106.0])  # added at 0; its first tile only after 100 s of other work
    monkeypatch.setattr("time.monotonic", lambda: next(clock))
    bar = PlainProgress(every_s=5.0)
    task = bar.add_task("tiles", total=None, extra="")
    bar.update(task, completed=1, total=12)
    bar.update(task, completed=2, total=12)
    lines = capsys.readouterr().err.splitlines()
    assert lines[0].startswith("tiles: 1/12") and "ETA" not in lines[0]
    assert lines[1].endswith("ETA 1m00s")  # 10 tiles at one per 6 s, not at one per 53 s
