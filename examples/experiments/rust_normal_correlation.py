"""Correlation of a prior's predicted normals with the true ones on the rusty_metal materials of
the 64-material prior report (weights/MODEL_CARD.md).

    python examples/experiments/rust_normal_correlation.py weights/ambient.safetensors ambient
    python examples/experiments/rust_normal_correlation.py weights/ambient.safetensors ambient \
        --no-rust-relief   # only the rust patches' step over the bare metal is left

Prints, per material, the mean correlation of predicted and true normal x / y. Lights are drawn
per rusty material only, so they differ from the report's. Since 2026-12-16 the generator sinks
the rust patches into pits (docs/decisions.md, "Rust on bare steel lies in pits"); figures made
before that were on raised patches.
"""

from __future__ import annotations

import argparse

import torch

import swatch.synth.procedural as procedural
from swatch.eval.prior import REPORT_SEED_OFFSET
from swatch.net.weights import load_weights
from swatch.train.pretrain.data import VALIDATION_SEED_BASE, render_scene


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("weights")
    ap.add_argument("scene", choices=("ambient", "flash"))
    ap.add_argument("--family", default="rusty_metal")
    ap.add_argument("--no-rust-relief", action="store_true", help="zero the rust's own relief")
    args = ap.parse_args()
    if args.no_rust_relief:
        original = procedural._rust_layer

        def flat_rust(c, coverage):
            mask, albedo, relief = original(c, coverage)
            return mask, albedo, relief * 0

        procedural._rust_layer = flat_rust
    model, _ = load_weights(args.weights)
    g = torch.Generator().manual_seed(0)
    for i in range(64):
        seed = VALIDATION_SEED_BASE + REPORT_SEED_OFFSET + i
        if procedural.sample_family(seed) != args.family:
            continue
        gt = procedural.generate(seed, size=256)
        with torch.no_grad():
            pred = model.predict(render_scene(args.scene, gt, g, jitter=False))
        t, p = gt.normal[0, :2].flatten(1), pred.normal[0, :2].flatten(1)
        corr = [float(torch.corrcoef(torch.stack([t[k], p[k]]))[0, 1]) for k in range(2)]
        print(f"material {i}: corr x {corr[0]:+.2f} y {corr[1]:+.2f}")


if __name__ == "__main__":
    main()
