"""Why the priors' normals lose to flat ones: per-material correlation.

    python examples/experiments/normal_correlation.py weights/ambient.safetensors ambient --count 24

On the prior report's validation materials (same seeds as ``swatch.eval.prior``), prints per
material the Pearson correlation of the predicted and true normal x and y components, the normal
RMSE of the net and of a flat map, and the spread (std of x, y) of both. A negative correlation
on x and y together is a relief read inside out (bumps as dents).
"""

from __future__ import annotations

import argparse
import statistics

import torch

from swatch.eval.prior import REPORT_SEED_OFFSET
from swatch.net.weights import load_weights
from swatch.synth.procedural import generate
from swatch.train.pretrain.data import VALIDATION_SEED_BASE, render_scene


def corr(a: torch.Tensor, b: torch.Tensor) -> float:
    a, b = a - a.mean(), b - b.mean()
    return float((a * b).mean() / (a.std() * b.std() + 1e-9))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("weights")
    ap.add_argument("scene", choices=("ambient", "flash"))
    ap.add_argument("--count", type=int, default=24)
    args = ap.parse_args()
    torch.set_num_threads(1)
    model, _ = load_weights(args.weights)
    g = torch.Generator().manual_seed(0)  # as swatch.eval.prior
    flat = torch.tensor([0.0, 0.0, 1.0]).view(3, 1, 1)
    rows = []
    print("| material | corr x | corr y | RMSE net | RMSE flat | std net | std GT |")
    print("|---|---|---|---|---|---|---|")
    for i in range(args.count):
        gt = generate(VALIDATION_SEED_BASE + REPORT_SEED_OFFSET + i, size=256)
        with torch.no_grad():
            pred = model.predict(render_scene(args.scene, gt, g, jitter=False))
        p, t = pred.normal[0], gt.normal[0]
        # RMSE of the [0, 1] encodings, as the evaluation scores normals.
        r = (corr(p[0], t[0]), corr(p[1], t[1]))
        e = float(((p - t) * 0.5).square().mean().sqrt())
        f = float(((flat - t) * 0.5).square().mean().sqrt())
        rows.append((*r, e, f))
        print(
            f"| {i} | {r[0]:+.2f} | {r[1]:+.2f} | {e:.4f} | {f:.4f} "
            f"| {float(p[:2].std()):.3f} | {float(t[:2].std()):.3f} |"
        )
    inverted = sum(1 for cx, cy, _, _ in rows if cx < -0.1 and cy < -0.1)
    print(
        f"\nmean corr x {statistics.mean(r[0] for r in rows):+.3f}, "
        f"y {statistics.mean(r[1] for r in rows):+.3f}; mean RMSE net "
        f"{statistics.mean(r[2] for r in rows):.4f}, flat {statistics.mean(r[3] for r in rows):.4f}; "
        f"inverted relief (both corr < -0.1) on {inverted}/{len(rows)}"
    )


if __name__ == "__main__":
    main()
