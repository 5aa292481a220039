"""Time the procedural material generator (DESIGN §5): ms per material, per family.

Training streams these materials on the fly, so one 256×256 material should take ≲ 30 ms on
one core. Run: ``python benchmarks/bench_synth.py [--sizes 256 512] [--reps 5] [--threads 1]``.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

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
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    clock = time.perf_counter if args.wall else time.process_time
    kind = "wall" if args.wall else "CPU"
    print(
        f"torch {torch.__version__}, {args.threads} thread(s), {kind} time, median of {args.reps} seeds, "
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


if __name__ == "__main__":
    main()
