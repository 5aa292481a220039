"""Fine-tuning cost per preset: seconds per step and the extrapolated 1000 (and default 500) steps.

Each preset runs :func:`swatch.train.finetune.finetune` — exemplar sampling with augmentation,
the ambient render, forward, loss, backward, Adam: the real step ``swatch transfer`` takes — on
two procedural 512² exemplars, in its own subprocess. The first step is reported on its own (it
includes ``torch.compile`` of the loss when that is on); the steady state is the median of the
remaining steps, and the extrapolation is ``first + (N − 1) × median``. The fine-tune always runs
the loss eager; ``--compile on`` swaps in the compiled loss (pre-training's ``compile_loss``) to
time what it would buy.

Run::

    python benchmarks/bench_finetune.py                          # compact, medium, paper; 20 steps
    python benchmarks/bench_finetune.py --quick                  # seconds: tiny + compact, 3 steps
    python benchmarks/bench_finetune.py --presets compact paper --steps 30 --compile off
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
import warnings
from pathlib import Path

from bench_net import (
    emit,
    fmt,
    format_facts,
    machine_facts,
    quick_defaults,
    run_worker,
    separator,
    write_json,
)

from swatch.defaults import DEFAULT_ITERATIONS


def worker(spec: dict) -> dict:
    import torch

    import swatch.train.finetune as finetune_module
    from swatch.net.unet import PRESETS, SvbrdfUNet
    from swatch.synth.procedural import generate
    from swatch.train.finetune import FinetuneConfig, finetune
    from swatch.train.losses import make_loss

    if spec.get("threads"):
        torch.set_num_threads(spec["threads"])
    torch.manual_seed(0)
    model = SvbrdfUNet(PRESETS[spec["preset"]])
    exemplars = [generate(s, spec["exemplar_size"]) for s in (11, 12)]
    cfg = FinetuneConfig(iterations=spec["steps"], seed=0)
    if spec["compile"]:
        finetune_module.make_loss = lambda: make_loss(compile_loss=True)
    stamps = [time.perf_counter()]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        finetune(model, exemplars, cfg, on_step=lambda i, loss: stamps.append(time.perf_counter()))
    steps = [b - a for a, b in zip(stamps, stamps[1:], strict=False)]
    rest = steps[1:] or steps
    return {
        "params_m": sum(p.numel() for p in model.parameters()) / 1e6,
        "first_step_s": steps[0],
        "step_s": statistics.median(rest),
        "step_min_s": min(rest),
        "step_max_s": max(rest),
        # Our own fallback warning (losses.make_loss), not e.g. torch.jit deprecation notices
        # that also mention torch.compile.
        "compile_fell_back": any(
            "torch.compile of the loss failed" in str(w.message) for w in caught
        ),
    }


def extrapolate(r: dict, n: int) -> float:
    return r["first_step_s"] + (n - 1) * r["step_s"]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--presets", nargs="+", default=["compact", "medium", "paper"])
    p.add_argument("--steps", type=int, default=20, help="fine-tuning steps measured per preset")
    p.add_argument("--compile", choices=["both", "off", "on"], default="both", help="of the loss")
    p.add_argument("--exemplar-size", type=int, default=512)
    p.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    p.add_argument("--timeout", type=float, default=7200, help="seconds per preset")
    p.add_argument("--json", help="also write the results to this JSON file")
    p.add_argument("--quick", action="store_true", help="a smoke run: tiny + compact, 3 steps")
    p.add_argument("--worker", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.worker:
        emit(worker(json.loads(args.worker)))
        return
    if args.quick:
        quick_defaults(args, presets=["tiny", "compact"], steps=3, compile="off", exemplar_size=256)
    compiles = {"both": [False, True], "off": [False], "on": [True]}[args.compile]

    facts = machine_facts(args.threads or None)
    print(format_facts(facts))
    print(f"command: {' '.join([Path(sys.executable).name, *sys.argv])}")
    print(
        f"{args.steps} steps of finetune() per row (crop 256, two {args.exemplar_size}² procedural "
        "exemplars, augmentation on), wall clock, one subprocess per row\n"
    )
    header = (
        "| preset | params | loss compile | first step s | s/step (median) | min–max s "
        f"| {DEFAULT_ITERATIONS} steps s | 1000 steps s |"
    )
    print(header)
    print(separator(header))
    rows = []
    for preset in args.presets:
        for comp in compiles:
            spec = {
                "preset": preset,
                "steps": max(2, args.steps),
                "compile": comp,
                "exemplar_size": args.exemplar_size,
                "threads": args.threads or None,
            }
            r = {**spec, **run_worker(__file__, spec, args.threads or None, args.timeout)}
            rows.append(r)
            on = "on" if comp else "off"
            if "error" in r:
                print(f"| {preset} | | {on} | failed: {r['error']} |")
                continue
            r["extrapolated_default_s"] = extrapolate(r, DEFAULT_ITERATIONS)
            r["extrapolated_1000_s"] = extrapolate(r, 1000)
            fell = " (fell back to eager)" if r.get("compile_fell_back") else ""
            print(
                f"| {preset} | {r['params_m']:.2f} M | {on}{fell} | {r['first_step_s']:.2f} "
                f"| {r['step_s']:.3f} | {r['step_min_s']:.3f}–{r['step_max_s']:.3f} "
                f"| {r['extrapolated_default_s']:.0f} | {r['extrapolated_1000_s']:.0f} |"
            )
    ref = "compact" if "compact" in args.presets else args.presets[0]
    lines = []
    for r in rows:
        base = next(
            (
                s
                for s in rows
                if s["preset"] == ref and s["compile"] == r["compile"] and "step_s" in s
            ),
            None,
        )
        if r["preset"] != ref and base is not None and "step_s" in r:
            lines.append(
                f"- s/step, loss compile {'on' if r['compile'] else 'off'}: {r['preset']}/{ref} = "
                f"{r['step_s'] / base['step_s']:.2f}× ({fmt(r['step_s'])} vs {fmt(base['step_s'])})"
            )
    if lines:
        print("\nside by side (same run):")
        print("\n".join(lines))
    write_json(args.json, {"facts": facts, "argv": sys.argv, "rows": rows})


if __name__ == "__main__":
    main()
