"""Time the procedural material generator (docs/design.md §5.1): ms per material, per family.

Training streams these materials on the fly, so one 256×256 material should take ≲ 30 ms on
one core. Run: ``python benchmarks/bench_synth.py [--sizes 256 512] [--reps 5] [--threads 1]
[--json FILE]``; ``--quick`` is a smoke run (64², 1 seed) whose figures mean nothing.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import torch
from bench_net import format_facts, machine_facts, quick_defaults, write_json

from swatch.synth.procedural import _WEIGHTS, FAMILIES, generate


def time_family(family: str, size: int, reps: int, tileable: bool, clock) -> float:
    generate(10_000, size, family, tileable)  # warm-up (caches, allocator)
    times = []
    for s in range(reps):
        t0 = clock()
        generate(s, size, family, tileable)
        times.append(clock() - t0)
    return statistics.median(times) * 1000


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", type=int, nargs="+", default=[256, 512])
    p.add_argument("--reps", type=int, default=5)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--tileable", action="store_true")
    p.add_argument(
        "--wall",
        action="store_true",
        help="wall-clock time (default: process CPU time, robust to a busy machine)",
    )
    p.add_argument("--json", help="also write the results to this JSON file")
    p.add_argument("--quick", action="store_true", help="smoke run: 64², 1 seed (unless given)")
    args = p.parse_args()
    if args.quick:
        quick_defaults(args, sizes=[64], reps=1)
    torch.set_num_threads(args.threads)
    clock = time.perf_counter if args.wall else time.process_time
    kind = "wall" if args.wall else "CPU"
    facts = machine_facts(args.threads)
    print(format_facts(facts))
    print(f"command: {' '.join([Path(sys.executable).name, *sys.argv])}")
    print(
        f"{args.threads} thread(s), {kind} time, median of {args.reps} seeds, "
        f"tileable={args.tileable}\n"
    )
    print("| family | " + " | ".join(f"{s}² ms" for s in args.sizes) + " |")
    print("|---|" + "---|" * len(args.sizes))
    rows = {
        f: [time_family(f, s, args.reps, args.tileable, clock) for s in args.sizes]
        for f in FAMILIES
    }
    for f, t in rows.items():
        print(f"| {f} | " + " | ".join(f"{x:.1f}" for x in t) + " |")
    mean = [sum(rows[f][i] for f in FAMILIES) / len(FAMILIES) for i in range(len(args.sizes))]
    weighted = [
        sum(w * rows[f][i] for f, w in zip(FAMILIES, _WEIGHTS, strict=True))
        for i in range(len(args.sizes))
    ]
    print("| **mean** | " + " | ".join(f"**{x:.1f}**" for x in mean) + " |")
    print("| **weighted by sampling** | " + " | ".join(f"**{x:.1f}**" for x in weighted) + " |")
    doc = {"facts": facts, "argv": sys.argv, "clock": kind, "reps": args.reps}
    doc |= {
        "tileable": args.tileable,
        "sizes": args.sizes,
        "mean_ms": mean,
        "weighted_ms": weighted,
    }
    doc["rows"] = [{"family": f, "ms": t} for f, t in rows.items()]
    write_json(args.json, doc)


if __name__ == "__main__":
    main()
