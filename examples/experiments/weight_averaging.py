"""Does averaging the fine-tuned weights (EMA) steady the final iterate? (docs/decisions.md)

    python examples/experiments/weight_averaging.py --decays 0.98 0.995 --steps 100 250 500 \
        --jobs 2 MATERIAL_DIR [...]

Table-1 protocol (1024-px ambient render, one 256-px GT exemplar), the default fine-tune
config. One fine-tune per material; after each of ``--steps`` the whole photo is predicted with
the raw weights and with each exponential moving average of them (bias-corrected, as Adam's
moments), and scored. Prints one JSON line per (material, step, weights). Nothing in the
library changes: the average is kept by an ``on_step`` hook. Materials from ``../shared/data``
only.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp


def one(job: tuple[str, list[float], list[int]]) -> None:
    import copy

    import torch

    from swatch.color import log_encode
    from swatch.eval.metrics import all_metrics
    from swatch.eval.protocol import make_case
    from swatch.materials import load_material
    from swatch.pipeline import load_network
    from swatch.tiling import predict_tiled
    from swatch.train.finetune import FinetuneConfig, finetune

    torch.set_num_threads(1)
    path, decays, steps = job
    case = make_case(path.rstrip("/").split("/")[-1], load_material(path), 1024)
    cfg = FinetuneConfig(iterations=max(steps), seed=0)
    model, _ = load_network(None, "prior", cfg.seed, "cpu")
    encoded = log_encode(case.photo.clamp(0, 1))  # exposure "none", as the evaluation
    params = [p for p in model.parameters()]
    averages = {d: [p.detach().clone() for p in params] for d in decays}
    shadow = copy.deepcopy(model).eval()

    def on_step(step: int, loss: float) -> None:
        with torch.no_grad():
            for d, avg in averages.items():
                for a, p in zip(avg, params, strict=True):
                    a.mul_(d).add_(p.detach(), alpha=1 - d)

    def score(step: int, name: str, net) -> None:
        with torch.no_grad():
            pred = predict_tiled(net.predict, encoded, 512, 256)
        m = all_metrics(pred, case.gt)
        row = {"material": case.name, "step": step, "weights": name}
        print(json.dumps(row | {k: round(v, 5) for k, v in m.items()}), flush=True)

    def on_checkpoint(step: int, net) -> None:
        score(step, "raw", net)
        for d, avg in averages.items():
            # Bias correction: the average started from the prior, weight d**step on it.
            w0 = d**step
            with torch.no_grad():
                for s, a, p0 in zip(shadow.parameters(), avg, start, strict=True):
                    s.copy_((a - w0 * p0) / (1 - w0))
                for s, b in zip(shadow.buffers(), net.buffers(), strict=True):
                    s.copy_(b)
            score(step, f"ema {d}", shadow)

    start = [p.detach().clone() for p in params]
    finetune(
        model,
        [e.index(i) for e in case.exemplars for i in range(e.batch)],
        cfg,
        on_step=on_step,
        checkpoints=tuple(steps),
        on_checkpoint=on_checkpoint,
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("materials", nargs="+")
    p.add_argument("--decays", type=float, nargs="+", default=[0.98, 0.995])
    p.add_argument("--steps", type=int, nargs="+", default=[100, 250, 500])
    p.add_argument("--jobs", type=int, default=2)
    args = p.parse_args()
    jobs = [(m, args.decays, sorted(args.steps)) for m in args.materials]
    with mp.get_context("spawn").Pool(args.jobs) as pool:
        pool.map(one, jobs, chunksize=1)


if __name__ == "__main__":
    main()
