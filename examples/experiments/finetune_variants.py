"""Fine-tune variants on the Table-1 protocol, one setting of FinetuneConfig at a time (docs/decisions.md).

    python examples/experiments/finetune_variants.py MATERIAL_DIR [...] \
        --field optim.lr --values 1e-4 3e-4 1e-3 --steps 0 250 500 --jobs 2 \
        [--set loss.ssim_views=9 ...] [--seeds 0 1 2] [--weights runs/candidate.safetensors] \
        [--conditions ours random_init]

1024-px ambient render, one 256-px GT exemplar, the default fine-tune config with ``--field``
set to each of ``--values`` (JSON literals). A setting is a dotted path (``optim.lr``,
``loss.map_weight``, ``sampling.scale_range``) or its bare name (``lr``); see
``FinetuneConfig.settings()``. One fine-tune per (material, value), scored after
each of ``--steps`` on the whole photo. Prints one JSON line per (material, seed, value, step);
a seed sets the crop position, the photo light and the fine-tune's draws, as in ``swatch evaluate``.
A MATERIAL ending in ``.png`` is read as a Deschaintre-style strip (``swatch.readers.load_exemplars``).
Pick materials that no evaluation uses (the quality bar's six stay out of design decisions).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp


def one(job: tuple) -> None:
    import torch

    from swatch.eval.metrics import all_metrics
    from swatch.eval.protocol import make_case, run_snapshots
    from swatch.readers import load_exemplars, load_material

    torch.set_num_threads(1)
    path, field, value, steps, size, fixed, seed, weights, condition, lighting = job
    # A .png is a Deschaintre-style strip of renderings and maps (its first material).
    gt = load_exemplars(path)[0] if path.endswith(".png") else load_material(path)
    name = path.rstrip("/").split("/")[-1].removesuffix(".png")
    case = make_case(name, gt, size, seed=seed, lighting=lighting)

    def on_snapshot(snap) -> None:
        m = all_metrics(snap.pred, case.gt)
        row = {"material": case.name, "seed": seed, "condition": condition, "lighting": lighting}
        row[field] = value
        row |= {**fixed, "step": snap.step}
        row |= {k: round(v, 5) for k, v in m.items()} | {"seconds": round(snap.seconds, 1)}
        print(json.dumps(row), flush=True)

    run_snapshots(case, condition, steps, on_snapshot, seed, weights, **{**fixed, field: value})


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("materials", nargs="+")
    p.add_argument(
        "--field", required=True, help="a FinetuneConfig setting, e.g. optim.lr or loss.map_weight"
    )
    p.add_argument("--values", nargs="+", required=True, help="JSON literals: 0.2, true, ...")
    p.add_argument("--steps", type=int, nargs="+", default=[0, 250, 500])
    p.add_argument(
        "--set", nargs="*", default=[], metavar="FIELD=JSON", help="other fields, fixed for all"
    )
    p.add_argument("--photo-size", type=int, default=1024)
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--weights", default=None, help="ambient weights (default: shipped)")
    p.add_argument(
        "--conditions", nargs="+", default=["ours"], help="ours (from the prior), random_init"
    )
    p.add_argument(
        "--lightings",
        nargs="+",
        default=["ambient"],
        help="photo lightings (swatch.eval.protocol.LIGHTINGS)",
    )
    p.add_argument("--jobs", type=int, default=2)
    args = p.parse_args()
    values = [json.loads(v) for v in args.values]
    fixed = {k: json.loads(v) for k, v in (item.split("=", 1) for item in args.set)}
    from swatch.train.finetune import FinetuneConfig

    for value in values:  # a typo or a bad value fails here, not in every worker
        FinetuneConfig().updated(**{**fixed, args.field: value})
    jobs = [
        (m, args.field, v, sorted(args.steps), args.photo_size, fixed, seed, args.weights, c, light)
        for light in args.lightings
        for c in args.conditions
        for m in args.materials
        for seed in args.seeds
        for v in values
    ]
    with mp.get_context("spawn").Pool(args.jobs) as pool:
        pool.map(one, jobs, chunksize=1)


if __name__ == "__main__":
    main()
