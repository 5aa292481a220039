"""Compare generated and real material statistics (:mod:`swatch.synth.stats`) as a Markdown
table. Tune the generator on ``shared/data`` only (``shared/eval`` is reserved for evaluation).

Usage, from the repository root::

    python -m tools.synth_stats --real ../shared/data --generated 64 --size 256
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

from swatch.synth.stats import compare_table, load_real, map_statistics


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Compare generated and real material statistics.")
    parser.add_argument("--real", type=Path, default=None, help="folder of real materials")
    parser.add_argument("--generated", type=int, default=64, help="number of procedural materials")
    parser.add_argument("--size", type=int, default=256)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--family", default=None)
    parser.add_argument("--tileable", action="store_true")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)

    from swatch.synth.procedural import generate

    columns: dict[str, dict] = {}
    if args.real is not None:
        mats, names = load_real(args.real, args.size)
        if not mats:
            print(f"error: no readable material under {args.real}", file=sys.stderr)
            return 2
        print(f"real materials ({len(mats)}): {', '.join(names)}\n")
        columns["real"] = map_statistics(mats)
    gen = [
        generate(args.seed + i, args.size, args.family, args.tileable)
        for i in range(args.generated)
    ]
    columns["generated"] = map_statistics(gen)
    print(compare_table(columns))
    return 0


if __name__ == "__main__":
    sys.exit(main())
