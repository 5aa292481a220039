"""What each default of fine-tuning costs and buys in quality (for the model card).

    python examples/design_choices.py --json docs/results/design_choices.json \\
        ../shared/data/ambientcg_via_renderer_rs/Bricks102_1K-JPG ../shared/data/ambientcg_via_simonwadsack/bark

For each material (Table-1 protocol: ambient render of the GT, one 256-px GT exemplar) it runs
one fine-tune per variant of the defaults and records the metrics at a few step counts and the
seconds per step, then prints a markdown table (mean over materials) with the default first.
Variants change one thing each: the fine-tune crop (512 instead of 256), MS-SSIM on all 9 loss
views instead of 3, the paper's map-term weight 0.1 instead of 1.0, and fewer render views
(1 diffuse + 2 mirror instead of 3 + 6), and a narrow exemplar scale range (0.8–1.25 instead of
0.5–2) for photos whose pixel scale matches the exemplars'.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch

from swatch.eval.cases import convergence_curve
from swatch.eval.config import EvalConfig
from swatch.eval.protocol import make_case
from swatch.readers import load_material

KEYS = ("normal", "diffuse", "roughness", "specular", "render_rmse")
VARIANTS: dict[str, dict] = {
    "default (crop 256, 9 views, SSIM on 3, map weight 1.0)": {},
    "crop 512": {"crop_size": 512},
    "MS-SSIM on all 9 views": {"ssim_views": 9},
    "map weight 0.1 (paper)": {"map_weight": 0.1},
    "3 render views (1 + 2)": {"n_diffuse": 1, "n_specular": 2, "ssim_views": 3},
    "scale range 0.8-1.25": {"scale_range": (0.8, 1.25)},
}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("materials", nargs="+")
    ap.add_argument("--steps", type=int, nargs="+", default=[100, 250], help="at least two")
    ap.add_argument("--photo-size", type=int, default=512)
    ap.add_argument(
        "--exemplar-size",
        type=int,
        default=256,
        help="GT exemplar crop (512 for the crop-512 variant, which would upsample a 256 one)",
    )
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--variants", nargs="*", help="subset of variant names (default: all)")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    chosen = {k: v for k, v in VARIANTS.items() if not args.variants or k in args.variants}
    results: dict[str, dict] = {}
    for path in args.materials:
        case = make_case(
            Path(path).name, load_material(path), args.photo_size, args.exemplar_size, 1, 0
        )
        for name, overrides in chosen.items():
            cfg = EvalConfig(convergence_steps=sorted(set(args.steps)))
            t = time.perf_counter()
            rows = convergence_curve(case, cfg, 0, **overrides)
            wall = time.perf_counter() - t
            results.setdefault(name, {})[case.name] = {"rows": rows, "wall_s": wall}
            last = rows[-1]
            print(
                f"{case.name} | {name} | "
                + " ".join(f"{k} {last[k]:.4f}" for k in KEYS)
                + f" | {last['seconds']:.0f} s to step {last['step']}",
                flush=True,
            )
    lines = [
        "| variant | steps | " + " | ".join(KEYS) + " | s per step |",
        "|---|---|" + "---|" * (len(KEYS) + 1),
    ]
    steps = sorted(set(args.steps))
    for name, per in results.items():
        # Seconds per step from the difference of two snapshots: excludes the compile of the
        # loss for a new shape (minutes on a busy machine) and the one-off setup.
        rate = sum(
            (m["rows"][-1]["seconds"] - m["rows"][0]["seconds"]) / max(1, steps[-1] - steps[0])
            for m in per.values()
        ) / len(per)
        for step in steps:
            vals = {
                k: sum(r[k] for m in per.values() for r in m["rows"] if r["step"] == step)
                / len(per)
                for k in KEYS
            }
            lines.append(
                f"| {name} | {step} | "
                + " | ".join(f"{vals[k]:.4f}" for k in KEYS)
                + f" | {rate:.2f} |"
            )
    table = "\n".join(lines)
    print(table)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        doc = {
            "command": "python examples/design_choices.py "
            + " ".join(args.materials)
            + f" --steps {' '.join(map(str, args.steps))} --photo-size {args.photo_size}"
            + f" --exemplar-size {args.exemplar_size} --threads {args.threads}"
            + (" --variants " + " ".join(f'"{v}"' for v in args.variants) if args.variants else ""),
            "results": results,
            "table": table,
        }
        tmp = args.json.with_suffix(".tmp")
        tmp.write_text(json.dumps(doc, indent=1))
        tmp.replace(args.json)


if __name__ == "__main__":
    main()
