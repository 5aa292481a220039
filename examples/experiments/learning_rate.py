"""Fine-tune learning-rate experiment (docs/decisions.md).

    python examples/experiments/learning_rate.py --lrs 1e-4 3e-4 1e-3 --steps 100 250 400 \
        --jobs 2 MATERIAL_DIR [...]

Table-1 protocol (1024-px ambient render of each material, one 256-px GT exemplar, condition
``ours``); one fine-tune per (material, learning rate), scored at each of ``--steps``. Prints one
JSON line per snapshot. Materials from ``../shared/data`` only: ``eval/`` is not for tuning.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp


def one(job: tuple[str, float, list[int]]) -> list[dict]:
    import torch

    from swatch.eval.metrics import all_metrics
    from swatch.eval.protocol import make_case, run_snapshots
    from swatch.materials import load_material

    torch.set_num_threads(1)
    path, lr, steps = job
    case = make_case(path.rstrip("/").split("/")[-1], load_material(path), 1024)
    rows: list[dict] = []

    def on_snapshot(s) -> None:
        m = all_metrics(s.pred, case.gt)
        row = {"material": case.name, "lr": lr, "step": s.step, "seconds": round(s.seconds, 1)}
        rows.append(row | {k: round(v, 5) for k, v in m.items()})
        print(json.dumps(rows[-1]), flush=True)

    run_snapshots(case, "ours", steps, on_snapshot, lr=lr)
    return rows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("materials", nargs="+")
    p.add_argument("--lrs", type=float, nargs="+", default=[1e-4, 3e-4, 1e-3])
    p.add_argument("--steps", type=int, nargs="+", default=[100, 250, 400])
    p.add_argument("--jobs", type=int, default=2)
    args = p.parse_args()
    jobs = [(m, lr, args.steps) for m in args.materials for lr in args.lrs]
    with mp.get_context("spawn").Pool(args.jobs) as pool:
        pool.map(one, jobs, chunksize=1)


if __name__ == "__main__":
    main()
