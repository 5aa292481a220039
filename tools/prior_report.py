"""Is a pre-trained prior measurably useful? The network on procedural validation materials
against two trivial predictors (:mod:`swatch.eval.prior`), as a Markdown table.

Usage, from the repository root::

    python -m tools.prior_report --weights weights/ambient.safetensors --scene ambient --count 64
    python -m tools.prior_report ... --by-family   # also print the per-family table
"""

from __future__ import annotations

import argparse
import json

from swatch.eval.prior import evaluate_prior, markdown, markdown_by_family


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--weights", required=True)
    ap.add_argument("--scene", choices=("ambient", "flash"), required=True)
    ap.add_argument("--count", type=int, default=64)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--json", help="also write the result here")
    ap.add_argument("--by-family", action="store_true", help="also print the per-family table")
    args = ap.parse_args(argv)
    result = evaluate_prior(args.weights, args.scene, args.count, args.size)
    print(markdown(result))
    if args.by_family:
        print()
        print(markdown_by_family(result))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2)


if __name__ == "__main__":
    main()
