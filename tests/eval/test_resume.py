"""``swatch evaluate`` resumes a killed run: finished cases are kept and not run again."""

from __future__ import annotations

import dataclasses
import json

import pytest

import swatch.eval.runner as runner
from swatch.eval.cache import (
    cache_paths,
    case_key,
    case_name,
    finetune_defaults,
    source_sha256,
    weights_hashes,
)
from swatch.eval.config import EvalConfig
from swatch.eval.runner import evaluate


@pytest.fixture
def two_materials(tmp_path):
    from swatch.materials import save_material
    from swatch.synth.procedural import generate

    paths = []
    for name, seed in (("a", 2), ("b", 5)):
        save_material(generate(seed, size=96), tmp_path / name)
        paths.append(tmp_path / name)
    return paths


@pytest.fixture
def cfg(tiny_weights):
    return EvalConfig(
        photo_size=128,
        iterations=2,
        conditions=["ours", "mean"],
        convergence_steps=[0],
        tile=256,
        overlap=128,
        weights=str(tiny_weights()),
    )


def _numbers(doc: dict) -> str:
    """The report less wall times and the resume count: what must not depend on resuming."""

    def strip(v):
        if isinstance(v, dict):
            return {k: strip(x) for k, x in v.items() if k not in ("seconds", "resumed_cases")}
        if isinstance(v, list):
            return [strip(x) for x in v]
        return v

    return json.dumps(strip(doc), sort_keys=True)


def test_killed_run_resumes_with_the_report_of_an_uninterrupted_one(
    tmp_path, monkeypatch, cfg, two_materials, single_thread
):
    clean = evaluate(two_materials, tmp_path / "clean", cfg, log=lambda m: None)
    assert clean["resumed_cases"] == 0
    assert not (tmp_path / ".clean.cases").exists()  # removed once the report is written

    run = runner.evaluate_case
    calls: list[str] = []

    def dies_on_b(material, seed, *args, **kwargs):
        calls.append(case_name(material, seed))
        if calls[-1] == "b_s0":
            raise KeyboardInterrupt  # the process is stopped mid-run (Ctrl-C)
        return run(material, seed, *args, **kwargs)

    monkeypatch.setattr(runner, "evaluate_case", dies_on_b)
    lines: list[str] = []
    with pytest.raises(KeyboardInterrupt):
        evaluate(two_materials, tmp_path / "out", cfg, log=lines.append)
    assert not (tmp_path / "out").exists()  # no half-written report
    kept = sorted(p.name for p in (tmp_path / ".out.cases").iterdir())
    assert len(kept) == 2 and kept[0].startswith("a_s0-") and kept[0].endswith(".json")
    assert any("run the same command again to resume" in line for line in lines)

    monkeypatch.setattr(runner, "evaluate_case", run)
    calls.clear()

    def counts(material, seed, *args, **kwargs):
        calls.append(case_name(material, seed))
        return run(material, seed, *args, **kwargs)

    monkeypatch.setattr(runner, "evaluate_case", counts)
    lines.clear()
    resumed = evaluate(two_materials, tmp_path / "out", cfg, log=lines.append)
    assert calls == ["b_s0"]  # a_s0 was not fine-tuned again
    assert "resuming: 1 of 2 case(s) kept from an earlier run" in lines
    assert resumed["resumed_cases"] == 1
    assert _numbers(resumed) == _numbers(clean)
    assert (tmp_path / "out" / "grid_a_s0.png").is_file()
    assert not (tmp_path / ".out.cases").exists()


def test_a_cached_case_is_not_reused_by_another_protocol_or_code(tmp_path, cfg, two_materials):
    context = {"weights_sha256": {}, "finetune_defaults": {}, "source_sha256": "x"}
    key = case_key(two_materials[0], 0, cfg, context)
    # Only what changes results changes the key...
    assert key != case_key(two_materials[0], 1, cfg, context)
    assert key != case_key(two_materials[1], 0, cfg, context)
    assert key != case_key(two_materials[0], 0, cfg, {**context, "source_sha256": "y"})
    other = EvalConfig(**{**cfg.__dict__, "iterations": 3})
    assert key != case_key(two_materials[0], 0, other, context)
    # ...not the other seeds of the run, nor the number of workers.
    same = EvalConfig(**{**cfg.__dict__, "seeds": [0, 1, 2], "jobs": 2})
    assert key == case_key(two_materials[0], 0, same, context)


def test_an_unreadable_cached_case_is_run_again(tmp_path, monkeypatch, cfg, two_materials):
    cfg = dataclasses.replace(cfg, conditions=["mean"])  # no fine-tune: fast
    first = evaluate(two_materials[:1], tmp_path / "out", cfg, log=lambda m: None)
    # Plant a truncated result where the next run looks for it (as if killed while writing).
    context = {
        "weights_sha256": weights_hashes(cfg),
        "finetune_defaults": finetune_defaults(),
        "source_sha256": source_sha256(),
    }
    result, grid = cache_paths(
        tmp_path / ".out2.cases", two_materials[0], 0, case_key(two_materials[0], 0, cfg, context)
    )
    result.parent.mkdir()
    result.write_text('{"rows": {"mean": ')
    grid.write_bytes(b"")
    again = evaluate(two_materials[:1], tmp_path / "out2", cfg, log=lambda m: None)
    assert again["resumed_cases"] == 0
    assert _numbers(again) == _numbers(first)
