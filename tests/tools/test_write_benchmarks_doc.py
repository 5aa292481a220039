"""tools/write_benchmarks_doc.py builds docs/benchmarks.md from the benchmark JSON files.

Small synthetic JSON files of each kind, with numbers chosen so that every figure the page
derives (ratios, gains, extrapolations, the memory fit, PASS/FAIL) has one known right value
and a recognisably different wrong one (an inverted ratio, a swapped verdict).
"""

from __future__ import annotations

import copy
import json
import re
from pathlib import Path

import pytest

from swatch.defaults import DEFAULT_ITERATIONS as DEFAULT


@pytest.fixture(scope="module")
def wd():
    from tools import write_benchmarks_doc

    return write_benchmarks_doc


def facts(load: float = 0.02, cpu: str = "Test CPU 9000", threads: int = 2) -> dict:
    return {
        "cpu": cpu,
        "nproc": 2,
        "affinity": 2,
        "memory_gb": 23.5,
        "load_avg_1m": load,
        "python": "3.11.7",
        "torch": "2.13.0+cpu",
        "torch_threads": threads,
        "mkldnn": True,
        "cuda": None,
        "platform": "Linux-test",
        "date": "2026-01-01 00:00",
        "swatch": "0.1.0",
    }


def net_row(preset, size, compile_, forward, train, first, rss_train, params=3.59):
    return {
        "preset": preset,
        "size": size,
        "compile": compile_,
        "reps": 2,
        "params_m": params,
        "forward_s": forward,
        "train_step_s": train,
        "first_step_s": first,
        "forward_rss_mb": rss_train / 2,
        "train_rss_mb": rss_train,
        "compile_fell_back": False,
    }


MIB = 2**20


def memory_rows(preset: str, fixed_mb: float, bytes_per_px: float, bend: float = 0.0):
    """Rows following ``fixed + slope × pixels`` exactly, plus ``bend`` × pixels² (MB/MP²)."""
    rows = []
    for side in (1024, 2048, 4096, 8192):
        px = side * side
        peak = fixed_mb + bytes_per_px * px / MIB + bend * (px / 1e6) ** 2
        rows.append(
            {"preset": preset, "side": side, "pixels": px, "peak_rss_mb": peak, "process_s": 3.0}
        )
    return rows


def transfer_row(w, h, iterations, batch, total, inference, finetune=0.0, rss=800.0):
    return {
        "width": w,
        "height": h,
        "mp": w * h / 1e6,
        "iterations": iterations,
        "tile_batch": batch,
        "tiles": 20,
        "finetune_s": finetune,
        "step_s": finetune / iterations if iterations else None,
        "inference_s": inference,
        "inference_mp_per_s": w * h / 1e6 / inference,
        "tiles_per_s": 20 / inference,
        "total_s": total,
        "process_s": total + 4.0,
        "peak_rss_mb": rss,
        "preset": "compact",
    }


def base_results() -> dict[str, dict]:
    argv = {n: [f"benchmarks/bench_{n}.py", "--json", f"out/{n}.json"] for n in ("net", "ops")}
    return {
        "net": {
            "facts": facts(0.02),
            "argv": argv["net"],
            "rows": [
                net_row("compact", 256, False, 0.10, 0.50, 0.60, 700),
                net_row("compact", 256, True, 0.10, 0.25, 30.0, 700),
                net_row("paper", 256, False, 1.50, 4.00, 4.50, 2100, params=57.30),
                net_row("paper", 256, True, 1.50, 3.00, 60.0, 2100, params=57.30),
            ],
        },
        "finetune": {
            "facts": facts(0.03),
            "argv": ["benchmarks/bench_finetune.py", "--presets", "compact", "paper"],
            "rows": [
                {
                    "preset": p,
                    "steps": 10,
                    "compile": True,
                    "exemplar_size": 512,
                    "params_m": m,
                    "first_step_s": first,
                    "step_s": step,
                    "step_min_s": step * 0.9,
                    "step_max_s": step * 1.1,
                    "compile_fell_back": False,
                }
                for p, m, first, step in (("compact", 3.59, 2.0, 0.4), ("paper", 57.3, 10.0, 3.2))
            ],
        },
        "transfer": {
            "facts": facts(0.04),
            "argv": ["benchmarks/bench_transfer.py", "--megapixels", "1", "4"],
            "weights": "shipped weights/ambient.safetensors",
            "rows": [
                transfer_row(1155, 866, DEFAULT, 1, 250.0, 6.0, finetune=240.0),
                transfer_row(1155, 866, 0, 1, 12.0, 10.0),
                transfer_row(1155, 866, 0, 4, 6.0, 4.0, rss=1100.0),
                transfer_row(2309, 1732, DEFAULT, 1, 500.0, 25.0, finetune=470.0),
            ],
        },
        "memory": {
            "facts": facts(0.05),
            "argv": ["benchmarks/bench_memory.py", "--presets", "compact", "paper"],
            "baseline_mb": 260.0,
            "rows": memory_rows("compact", 500.0, 160.0) + memory_rows("paper", 900.0, 160.0),
        },
        "synth": {
            "facts": facts(0.01, threads=1),
            "argv": ["benchmarks/bench_synth.py"],
            "clock": "CPU",
            "reps": 5,
            "tileable": False,
            "sizes": [256],
            "mean_ms": [21.0],
            "weighted_ms": [20.0],
            "rows": [{"family": "stone", "ms": [17.5]}, {"family": "bricks", "ms": [24.5]}],
        },
        "ops": {
            "facts": facts(0.02),
            "argv": argv["ops"],
            "size": 256,
            "reps": 20,
            "compiled": True,
            "rows": [
                {
                    "operation": "normalise a normal map (forward)",
                    "before_s": 0.2,
                    "after_s": 0.05,
                    "speedup": 4.0,
                    "max_abs_diff": 6e-8,
                },
                {
                    "operation": "eager loss + backward: MS-SSIM on 9 → 3 views",
                    "before_s": 0.9,
                    "after_s": 0.3,
                    "speedup": 3.0,
                    "max_abs_diff": None,
                },
            ],
        },
    }


def write_results(folder: Path, results: dict[str, dict]) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for name, doc in results.items():
        (folder / f"{name}.json").write_text(json.dumps(doc))
    return folder


def build(wd, tmp_path: Path, results: dict[str, dict]) -> str:
    bench = write_results(tmp_path / "bench", results)
    out = tmp_path / "benchmarks.md"
    assert wd.main(["--bench-dir", str(bench), "--out", str(out)]) == 0
    return out.read_text()


def section(doc: str, title: str) -> str:
    """The text of one ``## title`` section."""
    match = re.search(rf"^## {re.escape(title)}.*?$(.*?)(?=^## |\Z)", doc, re.M | re.S)
    assert match, f"no section {title!r}"
    return match.group(1)


def test_ratios_are_other_over_compact_and_measured_in_the_same_run(wd, tmp_path):
    doc = build(wd, tmp_path, base_results())
    net = section(doc, "Network")
    assert "- forward, 256², eager: paper/compact = 15.00×" in net
    assert "- train step, 256², eager: paper/compact = 8.00×" in net
    assert "- train step, 256², compiled: paper/compact = 12.00×" in net
    assert "- peak RSS train, 256², eager: paper/compact = 3.00×" in net
    # An inverted ratio (compact/paper) would read 0.07×, 0.12×, 0.08×, 0.33×.
    for wrong in ("0.07×", "0.12×", "0.08×", "0.33×", "compact/paper"):
        assert wrong not in net
    ft = section(doc, "Fine-tuning")
    assert "- s/step, compiled: paper/compact = 8.00×" in ft
    assert "0.12×" not in ft
    # first + (N − 1) × median: 2 + 499 × 0.4 = 201.6 (default 500) and 2 + 999 × 0.4 = 401.6.
    assert DEFAULT == 500
    assert "| compact | 3.59 M | on | 2.00 | 0.400 | 0.360–0.440 | 202 | 402 |" in ft


def test_tables_and_exact_commands(wd, tmp_path):
    doc = build(wd, tmp_path, base_results())
    net = section(doc, "Network")
    assert "python benchmarks/bench_net.py --json out/net.json" in net
    # forward MP/s = 256² / 1e6 / 0.1 s = 0.66
    assert "| paper | 57.30 M | 256² | on | 1.500 | 0.04 | 3.000 | 60.00 | 1050 | 2100 |" in net
    assert "| compact | 3.59 M | 256² | off | 0.100 | 0.66 | 0.500 | 0.60 | 350 | 700 |" in net
    assert "medium" not in net  # not in the JSON: no row, no TBD
    assert "TBD" not in doc
    tr = section(doc, "A default transfer")
    assert "| 1155×866 | 1.00 | 0 | 4 | 20 | — | — | 4.0 | 0.250 | 5.00 | 6.0 | 10.0 | 1100 |" in tr
    assert "python benchmarks/bench_transfer.py --megapixels 1 4" in tr
    assert "Weights: shipped weights/ambient.safetensors" in tr


def test_targets_pass_and_fail_from_the_totals(wd, tmp_path):
    results = base_results()
    doc = build(wd, tmp_path, results)
    targets = section(doc, "Targets")
    assert re.search(
        r"- \*\*PASS\*\*: default transfer of a 1-megapixel .*250\.0 s ≤ 300 s", targets
    )
    assert re.search(
        r"- \*\*FAIL\*\*: default transfer of a 4-megapixel .*500\.0 s > 480 s", targets
    )
    assert "2309×1732, 4.00 MP at 4:3" in targets
    # Swap the totals: the verdicts follow the numbers, not the order of the lines.
    rows = results["transfer"]["rows"]
    rows[0]["total_s"], rows[3]["total_s"] = 301.0, 470.0
    targets = section(build(wd, tmp_path / "swapped", results), "Targets")
    assert re.search(r"\*\*FAIL\*\*: default transfer of a 1-megapixel .*301\.0 s > 300 s", targets)
    assert re.search(r"\*\*PASS\*\*: default transfer of a 4-megapixel .*470\.0 s ≤ 480 s", targets)


def test_targets_need_a_default_row(wd, tmp_path):
    results = base_results()
    for r in results["transfer"]["rows"]:
        if r["iterations"]:
            r["iterations"] = 2  # a smoke run: not a default transfer
    targets = section(build(wd, tmp_path, results), "Targets")
    assert targets.count("**NOT MEASURED**") == 2
    assert "PASS" not in targets and "FAIL" not in targets


def test_transfer_says_how_the_loss_ran(wd, tmp_path):
    results = base_results()
    results["transfer"]["compile_loss"] = False
    tr = " ".join(section(build(wd, tmp_path / "eager", results), "A default transfer").split())
    assert "loss eager (the default)" in tr
    results["transfer"]["compile_loss"] = True
    doc = build(wd, tmp_path / "compiled", results)
    assert "loss compiled (not the default)" in " ".join(section(doc, "A default").split())
    assert "loss compile setting not the default" in section(doc, "Targets")
    del results["transfer"]["compile_loss"]  # a file from before eager became the default
    tr = section(build(wd, tmp_path / "old", results), "A default transfer")
    assert "loss compiled (the default)" in " ".join(tr.split())


def test_memory_fit_and_flatness(wd, tmp_path):
    doc = build(wd, tmp_path, base_results())
    mem = section(doc, "Memory")
    assert "- compact: fixed 500 MB, slope 160.0 bytes/pixel" in mem
    assert "- paper: fixed 900 MB, slope 160.0 bytes/pixel" in mem
    assert "paper/compact fixed part 1.80×, slope 1.00×" in mem
    assert "- compact: **memory is flat apart from the output buffers**" in mem
    # 8192² row: 500 + 160 × 67.1 M / 2²⁰ = 10740 MB; RSS − baseline 10480; residual +0.
    assert "| compact | 8192² | 67.1 | 10740 | 10480 | 160 | +0 | 3.0 |" in mem

    results = base_results()
    results["memory"]["rows"] = memory_rows("compact", 500.0, 160.0, bend=5.0)
    mem = section(build(wd, tmp_path / "bent", results), "Memory")
    assert "**memory is not flat apart from the output buffers**" in mem
    assert "faster than linearly" in mem

    results["memory"]["rows"] = memory_rows("compact", 500.0, 4000.0)  # an untiled net
    mem = section(build(wd, tmp_path / "steep", results), "Memory")
    assert "**memory is not flat apart from the output buffers**" in mem
    assert "slope is 4000 bytes/pixel" in mem


def test_speedups_kept(wd, tmp_path):
    doc = build(wd, tmp_path, base_results())
    kept = section(doc, "Speed-ups kept (and candidates measured)")
    assert "| normalise a normal map (forward) | ops (256²) | 200 ms | 50 ms | 4.00× |" in kept
    assert "max abs difference 6.0e-08" in kept
    assert "a different loss" in kept  # the MS-SSIM row has no difference to show
    assert re.search(r"^\| normalise a normal map \(forward\) \|.*\| yes \|$", kept, re.M)
    assert re.search(r"^\| `torch.compile` of the loss: .*\| no: renders only", kept, re.M)
    # eager / compiled train step: compact 0.5 / 0.25, paper 4 / 3.
    assert re.search(
        r"loss: train step, compact 256² \| net \| 500 ms \| 250 ms .*\| 2\.00× \|", kept
    )
    assert re.search(
        r"loss: train step, paper 256² \| net \| 4\.00 s \| 3\.00 s .*\| 1\.33× \|", kept
    )
    # tile batch 1 → 4: 10 s → 4 s of inference.
    assert re.search(
        r"tile batch 1 → 4, 1155×866 \| transfer \| 10\.00 s \| 4\.00 s .*\| 2\.50× \|", kept
    )
    assert "0.40×" not in kept and "0.50×" not in kept


def test_machine_header_once_or_per_file_with_warnings(wd, tmp_path):
    doc = build(wd, tmp_path, base_results())
    machine = section(doc, "Machine")
    assert machine.count("machine: Test CPU 9000, nproc 2") == 1
    assert "Warning" not in machine
    assert "- `memory.json`: load 0.05, 2 thread(s)" in machine

    results = base_results()
    results["ops"]["facts"] = facts(0.02, cpu="Other CPU")
    results["memory"]["facts"]["load_avg_1m"] = 1.7
    machine = section(build(wd, tmp_path / "mixed", results), "Machine")
    assert machine.count("machine: ") == 6  # each file's header
    assert "different machines or software (cpu differ)" in machine
    assert "load averages at start differ by 1.69" in machine
    assert "not an idle machine" in machine and "memory 1.7" in machine


def test_missing_sections_say_so_with_the_command(wd, tmp_path):
    results = base_results()
    del results["memory"], results["ops"]
    doc = build(wd, tmp_path, results)
    mem = section(doc, "Memory")
    assert "Not measured in this version" in mem
    assert wd.COMMANDS["memory"] in mem
    assert "`ops.json`" in section(doc, "Speed-ups kept (and candidates measured)")
    assert "TBD" not in doc


def test_output_is_not_replaced_unless_generated_or_forced(wd, tmp_path, capsys):
    bench = write_results(tmp_path / "bench", base_results())
    out = tmp_path / "benchmarks.md"
    out.write_text("# Benchmarks\n\nhand-written\n")
    args = ["--bench-dir", str(bench), "--out", str(out)]
    assert wd.main(args) == 2
    assert "--force" in capsys.readouterr().err
    assert out.read_text() == "# Benchmarks\n\nhand-written\n"
    assert wd.main([*args, "--force"]) == 0
    first = out.read_text()
    assert wd.main(args) == 0  # its own output is regenerated without --force
    assert out.read_text() == first
    assert not list(tmp_path.glob(".*.tmp"))


def test_bad_json_is_one_line_error(wd, tmp_path, capsys):
    results = copy.deepcopy(base_results())
    bench = write_results(tmp_path / "bench", results)
    (bench / "net.json").write_text("{not json")
    assert wd.main(["--bench-dir", str(bench), "--out", str(tmp_path / "b.md")]) == 2
    err = capsys.readouterr().err.strip()
    assert "net.json" in err and "rerun" in err and "\n" not in err
    assert not (tmp_path / "b.md").exists()


def test_profile_shares_and_inference_split(wd, tmp_path):
    stages = dict.fromkeys(wd.PROFILE_STAGES, 0.01)
    stages["backward"] = 0.13  # 0.2 s in all: backward is 65 % of the step
    results = base_results()
    results["profile"] = {
        "facts": facts(0.02),
        "argv": ["benchmarks/bench_profile.py", "--json", "out/profile.json"],
        "rows": [{"exemplars": 1, "stage_s": stages, "step_s": 0.2}],
        "inference": {
            "photo_px": 1024,
            "tile": 512,
            "overlap": 256,
            "tile_batch": 1,
            "runtime": "onnx",
            "mp_per_s": 0.25,
            "mp_per_cpu_s": 0.125,
            "stages_wall_cpu_s": {"network": [3.0, 6.0], "write": [1.0, 2.0]},
            "total_s": 4.0,
            "total_cpu_s": 8.0,
        },
    }
    doc = section(build(wd, tmp_path, results), "Where the time goes")
    assert "python benchmarks/bench_profile.py --json out/profile.json" in doc
    assert (
        "| 1 | 10 (5 %) | 10 (5 %) | 10 (5 %) | 10 (5 %) | 10 (5 %) | 10 (5 %) | 130 (65 %) |"
        in doc
    )
    assert "| 0.200 | 100 |" in doc  # step s, 500 steps s
    assert "| network | 3.00 | 75 % | 6.00 | 75 % |" in doc
    assert "| total | 4.00 |  | 8.00 |  |" in doc
    assert "0.250 MP/s wall" in doc
