"""tools/results (``python -m tools.make_results``): the commands of each section and the page's
notes on them."""

from __future__ import annotations

import json

import pytest
import tools.make_results
import tools.results.formatters as fm
import tools.results.runner as runner
import tools.results.sections as sec

from swatch.eval.cache import finetune_defaults


def test_make_results_passes_jobs_and_ignores_it_in_records(tmp_path):
    old = sec.build_sections(sec.Settings(tmp_path, quick=True, jobs=1))
    new = sec.build_sections(sec.Settings(tmp_path, quick=True, jobs=3))
    evaluates = [c for sec in new.values() for c in sec.commands if c[:2] == ["swatch", "evaluate"]]
    assert len(evaluates) == 9 and all(c[c.index("--jobs") + 1] == "3" for c in evaluates)
    # A section recorded with another job count is not reported as made by another command,
    st = sec.Settings(tmp_path, quick=True, jobs=3)
    record = sec.record_path(st, "quality")
    record.parent.mkdir(parents=True)
    record.write_text(json.dumps({"commands": old["quality"].commands}))
    assert not any("would run" in line for line in fm.command_block(st, new["quality"]))
    # ... but any other change of the command still is.
    changed = [[*c[:-1], "--seeds", "1", c[-1]] for c in old["quality"].commands]
    record.write_text(json.dumps({"commands": changed}))
    assert any("would run" in line for line in fm.command_block(st, new["quality"]))


def test_results_page_flags_sections_run_with_other_fine_tune_defaults():
    now = finetune_defaults()
    assert fm.finetune_note({"finetune_defaults": now}) == ""
    other = {**now, "optim": {**now["optim"], "lr": now["optim"]["lr"] * 2}}
    assert "lr" in fm.finetune_note({"finetune_defaults": other})
    # Records from before the settings were grouped stored them flat; they still compare.
    flat = {"lr": now["optim"]["lr"], "lr_final_ratio": 1.0, "map_weight": 0.1}
    assert "map_weight 0.1 (now 1.0)" in fm.finetune_note({"finetune_defaults": flat})
    assert "lr" not in fm.finetune_note({"finetune_defaults": {"lr": now["optim"]["lr"]}})
    # Records from before the defaults were stored are compared with the legacy defaults.
    legacy = {**now, **fm.LEGACY_FINETUNE_DEFAULTS}
    legacy_note = fm.finetune_note({"finetune_defaults": legacy})
    # ... plus a line on how those older runs differ (the MS-SSIM blur they were made with).
    assert fm.finetune_note({}).startswith(legacy_note) and "blur" in fm.finetune_note({})


def test_quality_bar_is_on_the_mean_over_seeds_and_shows_each_seed():
    def row(pre, ours):
        keys = ("diffuse", "roughness", "render_rmse", "seam_ratio")
        return {"pretrained": dict.fromkeys(keys, pre), "ours": dict.fromkeys(keys, ours)}

    # Seed 0 cuts 1.5x, seed 1 3x: the mean over all cases (0.09 -> 0.04) is 2.25x.
    per = {"a_s0": row(0.06, 0.04), "b_s0": row(0.06, 0.04), "a_s1": row(0.12, 0.04)}
    per["b_s1"] = row(0.12, 0.04)
    summary = {
        c: {k: sum(r[c][k] for r in per.values()) / 4 for k in per["a_s0"][c]} for c in per["a_s0"]
    }
    q = {"config": {"seeds": [0, 1]}, "summary": summary, "per_material": per}
    assert fm.per_seed_cut(q, "diffuse", 0) == pytest.approx(1.5)
    assert fm.per_seed_cut(q, "diffuse", 1) == pytest.approx(3.0)
    assert fm.per_seed_cut(q, "diffuse", 2) is None
    line = next(x for x in fm.quality_bar(q) if " diffuse RMSE" in x)
    assert (
        line.startswith("- **PASS**") and "= 2.25× (2 seeds; per seed s0 1.50×, s1 3.00×)" in line
    )
    q["config"]["seeds"] = [0]  # one seed: no breakdown
    assert "per seed" not in next(x for x in fm.quality_bar(q) if " diffuse RMSE" in x)


def test_unseen_lighting_sections_run_patch_beside_the_network():
    sections = sec.build_sections(sec.Settings(sec.ROOT / "docs" / "results", quick=True))
    for name in ("mixed", "raking", "overcast", "soft"):
        (cmd,) = sections[name].commands
        assert cmd[cmd.index("--conditions") + 1].split(",")[-1] == "patch"
        assert cmd[cmd.index("--lighting") + 1] == name


def test_per_case_table_bolds_the_lowest_and_counts_the_network_s_wins():
    def row(**values):
        return {c: {"render_rmse": v} for c, v in values.items()}

    doc = {
        "config": {"conditions": ["pretrained", "ours", "patch"]},
        "per_material": {
            "a_s0": row(pretrained=0.1, ours=0.02, patch=0.03),
            "b_s0": row(pretrained=0.1, ours=0.05, patch=0.04),
        },
    }
    lines = fm.per_case_table(doc)
    assert "| material | ours | patch |" in lines  # pretrained is not a method a user picks
    assert "| a_s0 | **0.0200** | 0.0300 |" in lines and "| b_s0 | 0.0500 | **0.0400** |" in lines
    assert "ours is lowest on 1 of 2 rows." in lines


def test_expanded_material_folders_are_relative_to_the_repository(monkeypatch):
    """The procedural section's ``*`` argument expands to folders the results then record: they
    must be named from the repository, not by this machine's absolute path."""
    ran = []
    monkeypatch.setattr(runner.subprocess, "run", lambda argv, **kw: ran.append(argv))
    runner.run(["swatch", "evaluate", "src/swatch/read*", "-o", "out"], threads=None)
    assert ran[0][-3:] == ["src/swatch/readers", "-o", "out"]


def test_make_results_is_the_runner_s_entry_point(tmp_path, capsys):
    assert tools.make_results.main is runner.main
    runner.main(["--quick", "--dry-run", "--out", str(tmp_path), "--only", "quality,regions"])
    out = capsys.readouterr().out
    assert out.startswith("quality: would run") and "regions: would run" in out


def test_regions_table_holds_the_patch_method_to_the_tighter_bar():
    def run(ratio):
        row = {"rmse": ratio * 0.05, "exemplar_std": 0.05, "ratio": ratio}
        row |= {"pred_mean": 0.5, "truth_mean": 0.5}
        maps = {"roughness": row, "specular": row}
        timings = {"total_s": 4.0, "patch_s": 2.0, "regions_s": 0.1, "finetune_s": 300.0}
        return {"regions": {"a": maps}, "timings": timings, "assignment_accuracy": 1.0}

    doc = {"method": "patch", "erode_px": 8, "runs": {"plain": run(3.0), "regions": run(1.3)}}
    patch = "\n".join(fm.regions_table(doc))
    assert "RMSE ≤ 1.2 × spread" in patch and "FAIL" in patch and "`--method patch`" in patch
    net = "\n".join(fm.regions_table({**doc, "method": "net", "iterations": 150}))
    assert "RMSE ≤ 1.5 × spread" in net and "PASS" in net and "150 fine-tune steps" in net


def test_fit_section_diagnoses_tuning_materials_at_the_default_steps(tmp_path):
    from swatch.defaults import DEFAULT_ITERATIONS

    st = sec.Settings(tmp_path, quick=False)
    (cmd,) = sec.build_sections(st)["fit"].commands
    assert cmd[:3] == ["python", "examples/experiments/fit_diagnosis.py", "demo"]
    assert cmd[cmd.index("--steps") + 1] == str(DEFAULT_ITERATIONS)
    scenes = cmd[3 : cmd.index("--steps")]
    assert len(scenes) == len(sec.FIT)
    assert not any(q.split("/")[-1] in s for q in sec.QUALITY for s in scenes)
    # Its tables go on the page as the tool wrote them, under the command.
    (tmp_path / "fit.jsonl").write_text("{}\n")
    (tmp_path / "fit.md").write_text("| scene, exemplar, variant | map |\n|---|---|\n")
    lines = fm.section_block(st, sec.build_sections(st)["fit"], tmp_path, {}, {}, None)
    assert fm.FIT_INTRO in lines and "| scene, exemplar, variant | map |" in lines
