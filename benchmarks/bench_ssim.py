"""Fine-tune step time with pytorch-msssim's blur against swatch.train.ssim's banded blur.

    python benchmarks/bench_ssim.py --threads 2 --steps 25

Runs :func:`swatch.train.finetune.finetune` from the shipped ambient prior on one procedural 512²
exemplar for each variant (MS-SSIM on 3 or 9 of the 9 loss views, either blur; and 3 render
views) and prints the median seconds per step after three warm-up steps. Run it on an idle
machine: other jobs change the figures, not their order.
"""

from __future__ import annotations

import argparse
import time

import pytorch_msssim
import torch

import swatch.train.losses as losses_module
from swatch.methods.net import load_network
from swatch.synth import generate
from swatch.train.finetune import FinetuneConfig, finetune


def library_ms_ssim(x, y, data_range=1.0):
    return pytorch_msssim.ms_ssim(x, y, data_range=data_range, size_average=True)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--steps", type=int, default=25)
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    exemplar = [generate(3, 512)]
    banded = losses_module.ms_ssim
    variants = [
        ("library blur, MS-SSIM on 3 views", library_ms_ssim, {}),
        ("banded blur, MS-SSIM on 3 views (default)", banded, {}),
        ("banded blur, MS-SSIM on 9 views", banded, {"ssim_views": 9}),
        ("library blur, MS-SSIM on 9 views", library_ms_ssim, {"ssim_views": 9}),
        ("banded blur, 3 render views (1 + 2)", banded, {"n_diffuse": 1, "n_specular": 2}),
    ]
    print(f"threads {args.threads}, {args.steps} steps per variant, median after 3 warm-ups")
    for name, ms_ssim, overrides in variants:
        losses_module.ms_ssim = ms_ssim
        model, _ = load_network(None, "prior", 0, "cpu")
        stamps: list[float] = [time.perf_counter()]
        cfg = FinetuneConfig(iterations=args.steps).updated(**overrides)
        finetune(model, exemplar, cfg, lambda step, loss, s=stamps: s.append(time.perf_counter()))
        steady = sorted(b - a for a, b in zip(stamps[3:], stamps[4:], strict=False))
        print(f"{name}: {steady[len(steady) // 2]:.3f} s/step", flush=True)
    losses_module.ms_ssim = banded


if __name__ == "__main__":
    main()
