"""``swatch evaluate`` end to end: the report folder, its rows and curves."""

import json

import pytest

from swatch.cli import main


@pytest.fixture
def count_finetunes(monkeypatch):
    """Wrap both entry points of fine-tuning (pipeline's and the snapshot runner's) and record
    the number of steps of every call."""
    import swatch.pipeline
    import swatch.train.finetune as ft

    calls: list[int] = []
    real = ft.finetune

    def counted(model, exemplars, cfg, *a, **kw):
        calls.append(cfg.iterations)
        return real(model, exemplars, cfg, *a, **kw)

    monkeypatch.setattr(ft, "finetune", counted)
    monkeypatch.setattr(swatch.methods.net, "finetune", counted)
    return calls


def test_evaluate_tiny_material_writes_report(
    tmp_path, tiny_weights, single_thread, count_finetunes
):
    from swatch.materials import save_material
    from swatch.synth.procedural import generate

    save_material(generate(2, size=128), tmp_path / "gt")
    out = tmp_path / "report"
    args = [
        "evaluate",
        str(tmp_path / "gt"),
        "-o",
        str(out),
        "--photo-size",
        "160",
        "--iterations",
        "2",
        "--conditions",
        "pretrained,ours,mean,lookup",
        "--convergence",
        "0,1",
        "--weights",
        str(tiny_weights()),
    ]
    assert main(args) == 0
    assert count_finetunes == [2]  # 'ours' fine-tuned once, for both the row and the curve
    doc = json.loads((out / "metrics.json").read_text())
    assert set(doc["summary"]) == {"pretrained", "ours", "mean", "lookup"}
    assert doc["summary"]["mean"]["render_rmse"] > 0
    assert doc["convergence_steps"] == [0, 1, 2]  # `iterations` is recorded too
    curve = doc["convergence"]["gt_s0"]["prior"]
    assert [r["step"] for r in curve] == [0, 1, 2] and "random" not in doc["convergence"]["gt_s0"]
    row = doc["per_material"]["gt_s0"]["ours"]
    assert row == {k: v for k, v in curve[2].items() if k != "step"}  # the row is step 2
    # step 0 is the untouched prior: the same maps as the pretrained condition
    pre = doc["per_material"]["gt_s0"]["pretrained"]
    assert curve[0]["diffuse"] == pre["diffuse"] and curve[0]["seam_ratio"] == pre["seam_ratio"]
    assert curve[1]["diffuse"] != curve[2]["diffuse"]
    assert (out / "table.md").read_text().startswith("| | pretrained | ours | mean | lookup |")
    assert (out / "convergence.png").exists() and list(out.glob("grid_*.png"))
    assert (out / "convergence.md").read_text().startswith("| steps | Normals (prior) |")
    assert not (out / "prior_vs_random.md").exists()
    from swatch.net.weights import file_sha256

    # The networks used are identified, so a page can tell stale results from fresh ones.
    assert doc["weights_sha256"]["ambient"] == file_sha256(tiny_weights())
    assert main(args) == 2  # no overwrite without --force


def test_evaluate_prior_vs_random(tmp_path, tiny_weights, single_thread, count_finetunes):
    from swatch.eval.config import EvalConfig
    from swatch.eval.runner import evaluate
    from swatch.materials import save_material
    from swatch.synth.procedural import generate

    save_material(generate(4, size=128), tmp_path / "gt")
    cfg = EvalConfig(
        photo_size=160,
        iterations=1,
        conditions=["ours", "random_init"],
        convergence_steps=[0, 2],
        tile=256,
        overlap=128,
        weights=str(tiny_weights()),
    )
    doc = evaluate([tmp_path / "gt"], tmp_path / "r", cfg, log=lambda m: None)
    assert sorted(count_finetunes) == [2, 2]  # one run per init, up to max(iterations, steps)
    by_init = doc["convergence"]["gt_s0"]
    assert set(by_init) == {"prior", "random"}
    assert [r["step"] for r in by_init["random"]] == [0, 1, 2]
    for cond, init in (("ours", "prior"), ("random_init", "random")):
        at = next(r for r in by_init[init] if r["step"] == 1)
        assert doc["per_material"]["gt_s0"][cond]["roughness"] == at["roughness"]
    text = (tmp_path / "r" / "prior_vs_random.md").read_text()
    assert "| steps | Normals (prior) | Normals (random) |" in text
    assert "| gt_s0 |" in text and text.count("\n| 2 |") == 1


def test_materials_are_recorded_relative_to_the_working_directory(tmp_path, monkeypatch):
    from swatch.eval.runner import recorded_path

    monkeypatch.chdir(tmp_path)
    assert recorded_path(tmp_path / "runs" / "m1") == "runs/m1"
    assert recorded_path("../shared/data/bark") == "../shared/data/bark"  # as given
    assert recorded_path("/elsewhere/bark") == "/elsewhere/bark"  # outside: as given
