"""Test-time choices of the fine-tuned net on the demo wall: tiles vs one pass, and the exposure.

    python examples/experiments/net_test_time.py --steps 200 [--set lr=1e-3 ...] \
        [--cache runs/demo_net.pt] [--out runs/net_test_time.jsonl]

Fine-tunes the ambient prior on the exemplars of :func:`swatch.demo.build_scene` with the
default :class:`~swatch.train.finetune.FinetuneConfig` (``--set SETTING=JSON`` changes one;
``--cache`` keeps the weights, so a second call only scores), then scores the whole photo
(``swatch.eval.metrics.all_metrics``) for each of:

* the inference: 512-px tiles with 256 px overlap (the default), 768-px tiles with 256 px
  overlap, and one pass over the whole 768×1024 photo;
* the exposure gain applied to the photo first: 1 (the truth: the demo photo is rendered at the
  exemplars' exposure), ``exposure="auto"``'s (``swatch.pipeline.exposure_gain``), and that
  gain corrected by the exposure the patch method fits with its light
  (``swatch.methods.patch.fit_light``).

Prints and appends one JSON line per (inference, exposure).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import torch

from swatch.color import log_encode
from swatch.demo import build_scene
from swatch.eval.metrics import all_metrics
from swatch.methods.net import load_network
from swatch.methods.patch import fit_light
from swatch.pipeline import exposure_gain
from swatch.tiling import predict_tiled
from swatch.train.finetune import FinetuneConfig, finetune


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--set", nargs="*", default=[], metavar="SETTING=JSON")
    p.add_argument("--cache", default=None, help="weights file of the fine-tuned net")
    p.add_argument("--out", default="runs/net_test_time.jsonl")
    args = p.parse_args()
    torch.set_num_threads(1)
    settings = {k: json.loads(v) for k, v in (item.split("=", 1) for item in args.set)}
    scene = build_scene(args.seed)
    ex = [e for _, e in scene.exemplars]
    model, _ = load_network(None, "prior", args.seed, "cpu")
    if args.cache and Path(args.cache).exists():
        model.load_state_dict(torch.load(args.cache))
    else:
        torch.manual_seed(args.seed)
        cfg = FinetuneConfig(iterations=args.steps, seed=args.seed).updated(**settings)
        finetune(model, ex, cfg)
        if args.cache:
            Path(args.cache).parent.mkdir(parents=True, exist_ok=True)
            torch.save(model.state_dict(), args.cache)
    model.eval()
    auto = exposure_gain("auto", scene.photo, ex)
    log_exposure = fit_light((scene.photo * auto).clamp(0, 1), ex).log_exposure
    gains = {"truth (1)": 1.0, "auto": auto, "auto / patch fit": auto * math.exp(-log_exposure)}
    inferences = {
        "tiles 512/256": lambda enc: predict_tiled(model.predict, enc, 512, 256),
        "tiles 768/256": lambda enc: predict_tiled(model.predict, enc, 768, 256),
        "whole image": model.predict,
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    for gname, gain in gains.items():
        encoded = log_encode((scene.photo * gain).clamp(0, 1))
        for iname, infer in inferences.items():
            if gname != "truth (1)" and iname == "tiles 768/256":
                continue
            with torch.no_grad():
                metrics = all_metrics(infer(encoded), scene.truth)
            row = {"steps": args.steps, "set": settings, "inference": iname, "exposure": gname}
            row |= {"gain": round(gain, 4)} | {k: round(v, 5) for k, v in metrics.items()}
            print(json.dumps(row), flush=True)
            with out.open("a") as f:
                f.write(json.dumps(row) + "\n")


if __name__ == "__main__":
    main()
