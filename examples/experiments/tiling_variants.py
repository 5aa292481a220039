"""Tile size and overlap for a fine-tuned net: maps, re-rendering and seams per tiling.

    python examples/experiments/tiling_variants.py MATERIAL_DIR [...] \
        --tilings 512/256 1024/256 768/256 whole --steps 500 --photo-size 1024 --jobs 2

The Table-1 protocol of ``swatch evaluate`` (ambient render of the ground truth, one 256-px
exemplar), one fine-tune per material at the default settings, then the same network predicts
the photo with each tiling (and on a grid shifted by half a stride, the seam reference of
:func:`swatch.tiling.seam_ratio`); ``whole`` is one pass over the whole photo
(:func:`swatch.tiling.predict_whole`, no seams to score). Prints one JSON line per (material,
tiling). Pick materials that no evaluation uses.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp


def one(job: tuple) -> None:
    import torch

    from swatch.color import log_encode
    from swatch.eval.metrics import all_metrics
    from swatch.eval.protocol import make_case
    from swatch.methods.net import load_network
    from swatch.readers import load_material
    from swatch.tiling import predict_tiled, predict_whole, seam_ratio
    from swatch.train.finetune import FinetuneConfig, finetune

    torch.set_num_threads(1)
    path, tilings, steps, size, seed = job
    gt = load_material(path)
    name = path.rstrip("/").split("/")[-1]
    case = make_case(name, gt, size, seed=seed)
    encoded = log_encode(case.photo.clamp(0, 1))
    exemplars = [e.index(i) for e in case.exemplars for i in range(e.batch)]
    model, _ = load_network(None, "prior", seed, "cpu")
    finetune(model, exemplars, FinetuneConfig(iterations=steps, seed=seed))
    model.eval()
    for spec in tilings:
        if spec == "whole":
            with torch.no_grad():
                pred = predict_whole(model.predict, encoded)
            row = {"material": name, "seed": seed, "tile": "whole", "steps": steps}
            row |= {k: round(v, 5) for k, v in all_metrics(pred, case.gt).items()}
            print(json.dumps(row), flush=True)
            continue
        tile, overlap = (int(v) for v in spec.split("/"))
        with torch.no_grad():
            pred = predict_tiled(model.predict, encoded, tile, overlap)
            shifted = predict_tiled(
                model.predict, encoded, tile, overlap, shift=(tile - overlap) // 2
            )
        row = {"material": name, "seed": seed, "tile": tile, "overlap": overlap, "steps": steps}
        row |= {k: round(v, 5) for k, v in all_metrics(pred, case.gt).items()}
        for m in ("normal", "diffuse", "roughness"):
            row[f"seam_{m}"] = round(
                seam_ratio(getattr(pred, m), tile, overlap, reference=getattr(shifted, m)), 4
            )
        print(json.dumps(row), flush=True)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("materials", nargs="+")
    p.add_argument(
        "--tilings", nargs="+", default=["512/256", "1024/256"], help="TILE/OVERLAP or whole"
    )
    p.add_argument("--steps", type=int, default=500)
    p.add_argument("--photo-size", type=int, default=1024)
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--jobs", type=int, default=1)
    a = p.parse_args()
    jobs = [(m, a.tilings, a.steps, a.photo_size, s) for m in a.materials for s in a.seeds]
    if a.jobs > 1:
        with mp.get_context("spawn").Pool(a.jobs) as pool:
            pool.map(one, jobs)
    else:
        for j in jobs:
            one(j)


if __name__ == "__main__":
    main()
