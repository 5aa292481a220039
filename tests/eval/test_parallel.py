"""``swatch evaluate --jobs N``: worker processes give the report a sequential run gives."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from PIL import Image

from swatch.cli import main
from swatch.eval.config import EvalConfig
from swatch.eval.runner import evaluate

CONDITIONS = ["ours", "random_init", "mean"]


@pytest.fixture
def eager_loss(monkeypatch):
    """Fine-tune with the eager loss in this process and in spawned workers alike.

    Compiling the loss costs every fresh process ~10 s (minutes on a cold inductor cache), and
    a compiled and an eager loss round differently: both runs must use the same one.
    """
    import swatch.train.losses as losses

    monkeypatch.setitem(losses._COMPILED, "loss", losses.svbrdf_loss)
    monkeypatch.setenv("TORCHDYNAMO_DISABLE", "1")  # read by torch in each spawned worker


@pytest.fixture
def two_materials(tmp_path):
    from swatch.materials import save_material
    from swatch.synth.procedural import generate

    paths = []
    for name, seed in (("a", 2), ("b", 5)):
        save_material(generate(seed, size=128), tmp_path / name)
        paths.append(tmp_path / name)
    return paths


def _without_seconds(value):
    if isinstance(value, dict):
        return {k: _without_seconds(v) for k, v in value.items() if k != "seconds"}
    if isinstance(value, list):
        return [_without_seconds(v) for v in value]
    return value


def _assert_close(a, b, where="doc"):
    if isinstance(a, dict):
        assert list(a) == list(b), where  # same keys in the same (sequential) order
        for k in a:
            _assert_close(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _assert_close(x, y, f"{where}[{i}]")
    elif isinstance(a, float):
        assert b == pytest.approx(a, abs=1e-6), where
    else:
        assert a == b, where


def test_jobs_2_writes_the_sequential_report(
    tmp_path, tiny_weights, single_thread, eager_loss, two_materials
):
    cfg = EvalConfig(
        photo_size=160,
        iterations=2,
        conditions=CONDITIONS,
        convergence_steps=[0],
        tile=256,
        overlap=128,
        weights=str(tiny_weights()),
    )
    seq = evaluate(two_materials, tmp_path / "seq", cfg, log=lambda m: None)
    lines: list[str] = []
    cfg = dataclasses.replace(cfg, jobs=2)
    par = evaluate(two_materials, tmp_path / "par", cfg, log=lines.append)
    assert par == json.loads((tmp_path / "par" / "metrics.json").read_text())

    assert par["config"]["jobs"] == 2 and seq["config"]["jobs"] == 1
    assert list(par["per_material"]) == ["a_s0", "b_s0"]  # the order of the arguments
    for key in ("per_material", "summary", "convergence"):
        _assert_close(_without_seconds(seq[key]), _without_seconds(par[key]), key)
    assert par["convergence_steps"] == seq["convergence_steps"] == [0, 2]
    # The fine-tunes did run, and the two materials differ: the comparison can fail.
    row, curve = par["per_material"]["a_s0"], par["convergence"]["a_s0"]["prior"]
    assert row["ours"]["diffuse"] != curve[0]["diffuse"]
    assert row["ours"]["diffuse"] != par["per_material"]["b_s0"]["ours"]["diffuse"]
    assert all(r["seconds"] > 0 for r in row.values())
    # The workers' progress reached the parent's log, each line led by its material.
    assert any(line.startswith("a_s0 ours step 2: ") for line in lines)
    assert sum(line.startswith("b_s0 mean: ") for line in lines) == 1
    assert all(line.startswith(("a_s0 ", "b_s0 ")) for line in lines)

    files = sorted(p.name for p in (tmp_path / "seq").iterdir())
    assert files == sorted(p.name for p in (tmp_path / "par").iterdir())
    assert {"grid_a_s0.png", "grid_b_s0.png", "prior_vs_random.md", "convergence.png"} <= set(files)
    for name in ("convergence.md", "prior_vs_random.md"):
        assert (tmp_path / "seq" / name).read_text() == (tmp_path / "par" / name).read_text()
    for name in ("grid_a_s0.png", "grid_b_s0.png"):
        a, b = (np.asarray(Image.open(tmp_path / d / name), np.int16) for d in ("seq", "par"))
        assert a.shape == b.shape and np.abs(a - b).max() <= 1
    # Only the report is left: no grids scratch folder, no staging folder.
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "b", "par", "seq"]


def test_jobs_2_worker_error_is_the_sequential_one_line_error(
    tmp_path, tiny_weights, single_thread, eager_loss, two_materials, capsys
):
    bad = tmp_path / "not_a_material"
    bad.mkdir()
    codes, errors = [], []
    for jobs in ("1", "2"):
        args = ["evaluate", str(bad), str(two_materials[0]), "-o", str(tmp_path / f"r{jobs}")]
        args += ["--photo-size", "160", "--iterations", "1", "--conditions", "ours,mean"]
        args += ["--convergence", "", "--weights", str(tiny_weights()), "--jobs", jobs]
        codes.append(main(args))
        errors.append(capsys.readouterr().err.strip())
    assert codes == [2, 2]
    assert errors[0].startswith(f"error: {bad}: ") and "\n" not in errors[0]
    # The worker's error as the parent would have raised it (a progress line of the other
    # worker may precede it); no traceback.
    assert [e for e in errors[1].splitlines() if e.startswith("error:")] == [errors[0]]
    assert "Traceback" not in errors[1]
    args[-1] = "0"
    assert main(args) == 2
    assert "--jobs must be ≥ 1" in capsys.readouterr().err
    # Neither a report nor a hidden staging / grids folder is left behind.
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "b", "not_a_material"]
