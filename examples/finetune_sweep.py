"""Fine-tuning convergence for a few learning rates (used to pick FinetuneConfig defaults).

    python examples/finetune_sweep.py --weights W --lr 1e-4 3e-4 --steps 0 50 100 200 400 \\
        ../shared/data/ambientcg_via_simonwadsack/bark ...
"""

import argparse
import json

import torch

from swatch.eval.cases import convergence_curve
from swatch.eval.config import EvalConfig
from swatch.eval.protocol import make_case
from swatch.readers import load_material

KEYS = ("normal", "diffuse", "roughness", "specular", "render_rmse")

ap = argparse.ArgumentParser()
ap.add_argument("materials", nargs="+")
ap.add_argument("--weights", required=True)
ap.add_argument("--lr", type=float, nargs="+", default=[1e-4])
ap.add_argument("--steps", type=int, nargs="+", default=[0, 50, 100, 200, 400])
ap.add_argument("--photo-size", type=int, default=512)
ap.add_argument("--threads", type=int, default=1)
ap.add_argument("--init", nargs="+", default=["prior"], choices=["prior", "random"])
ap.add_argument("--json")
args = ap.parse_args()
torch.set_num_threads(args.threads)
out = {}
for path in args.materials:
    case = make_case(path, load_material(path), args.photo_size, 256, 1, 0)
    for lr in args.lr:
        cfg = EvalConfig(weights=args.weights, convergence_steps=args.steps)
        rows = convergence_curve(case, cfg, 0, lr=lr)
        out[f"{path}|{lr}"] = rows
        for r in rows:
            print(
                path.rstrip("/").split("/")[-1],
                lr,
                r["step"],
                " ".join(f"{k} {r[k]:.4f}" for k in KEYS),
                flush=True,
            )
if args.json:
    with open(args.json, "w") as f:
        json.dump(out, f, indent=2)
