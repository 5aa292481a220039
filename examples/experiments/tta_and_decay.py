"""Two cheap candidates for the last few per cent of fine-tuned quality (docs/decisions.md):

* test-time augmentation — average the tiles' predictions over 1 / 2 / 4 / 8 dihedral copies
  (:mod:`swatch.tta`; inference cost only);
* a cosine learning-rate decay to ``lr · ratio`` over the fine-tune instead of a constant rate.

    python examples/experiments/tta_and_decay.py --ratios 1.0 0.1 --tta 1 2 4 8 \
        --steps 250 500 --jobs 1 MATERIAL_DIR [...]

Table-1 protocol (1024-px ambient render, one 256-px GT exemplar), default fine-tune config
otherwise. One fine-tune per (material, ratio); after each of ``--steps`` the photo is predicted
with each TTA count and scored. Prints one JSON line per (material, ratio, step, tta). Pick
materials that no evaluation uses (the quality bar's six stay out of design decisions).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import time


def one(job: tuple[str, float, list[int], list[int]]) -> None:
    import torch

    from swatch.color import log_encode
    from swatch.eval.metrics import all_metrics
    from swatch.eval.protocol import make_case
    from swatch.materials import load_material
    from swatch.pipeline import load_network
    from swatch.tiling import predict_tiled
    from swatch.train.finetune import FinetuneConfig, finetune
    from swatch.tta import dihedral_predict

    torch.set_num_threads(1)
    path, ratio, steps, counts = job
    case = make_case(path.rstrip("/").split("/")[-1], load_material(path), 1024)
    cfg = FinetuneConfig(iterations=max(steps), lr_final_ratio=ratio, seed=0)
    model, _ = load_network(None, "prior", cfg.seed, "cpu")
    encoded = log_encode(case.photo.clamp(0, 1))  # exposure "none", as the evaluation

    def on_checkpoint(step: int, net) -> None:
        for count in counts:
            t0 = time.perf_counter()
            with torch.no_grad():
                pred = predict_tiled(dihedral_predict(net.predict, count), encoded, 512, 256)
            seconds = time.perf_counter() - t0
            m = all_metrics(pred, case.gt)
            row = {"material": case.name, "lr_final_ratio": ratio, "step": step, "tta": count}
            row |= {k: round(v, 5) for k, v in m.items()} | {"infer_s": round(seconds, 2)}
            print(json.dumps(row), flush=True)

    finetune(
        model,
        [e.index(i) for e in case.exemplars for i in range(e.batch)],
        cfg,
        checkpoints=tuple(steps),
        on_checkpoint=on_checkpoint,
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("materials", nargs="+")
    p.add_argument("--ratios", type=float, nargs="+", default=[1.0, 0.1])
    p.add_argument("--tta", type=int, nargs="+", default=[1, 2, 4, 8])
    p.add_argument("--steps", type=int, nargs="+", default=[250, 500])
    p.add_argument("--jobs", type=int, default=1)
    args = p.parse_args()
    jobs = [(m, r, sorted(args.steps), args.tta) for m in args.materials for r in args.ratios]
    with mp.get_context("spawn").Pool(args.jobs) as pool:
        pool.map(one, jobs, chunksize=1)


if __name__ == "__main__":
    main()
