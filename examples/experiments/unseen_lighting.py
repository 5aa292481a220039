"""The patch method under the evaluation's lightings, beside the mean material and lookup.

    python examples/experiments/unseen_lighting.py MATERIAL_DIR [...] --out rows.jsonl \
        [--lightings ambient mixed raking overcast soft] [--conds mean lookup] \
        [--variants 'name={"fit_gradient": false}' ...] [--size 768] [--seeds 0]

For each material × lighting × seed: the photo of :func:`swatch.eval.protocol.make_case` (one
256-px ground-truth exemplar), then each of ``--conds`` (:func:`swatch.eval.protocol.run_condition`)
and :func:`swatch.methods.patch.patch_transfer` with each ``--variants`` PatchConfig (JSON
fields; ``name={}`` is the default), scored by :func:`swatch.eval.metrics.all_metrics`. Appends
one JSON line per run to ``--out`` and prints the mean re-render RMSE per lighting and condition.
Pick materials that no evaluation uses.
"""

from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict
from pathlib import Path


def main() -> None:
    import torch

    from swatch.eval.metrics import all_metrics
    from swatch.eval.protocol import make_case, run_condition
    from swatch.methods.patch import PatchConfig, patch_transfer
    from swatch.readers import load_material

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("materials", nargs="+")
    p.add_argument("--out", required=True, type=Path, help="JSON lines, appended")
    p.add_argument("--variants", nargs="*", default=["patch={}"], metavar="NAME=JSON")
    p.add_argument(
        "--lightings", nargs="+", default=["ambient", "mixed", "raking", "overcast", "soft"]
    )
    p.add_argument("--conds", nargs="*", default=["mean", "lookup"])
    p.add_argument("--size", type=int, default=768)
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--threads", type=int, default=1)
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    variants = [(v.split("=", 1)[0], json.loads(v.split("=", 1)[1])) for v in a.variants]
    means: dict = defaultdict(list)
    with a.out.open("a") as out:
        for path in a.materials:
            name = Path(path).name
            gt = load_material(path)
            for lighting in a.lightings:
                for seed in a.seeds:
                    case = make_case(name, gt, a.size, seed=seed, lighting=lighting)
                    runs = [(c, None) for c in a.conds] + variants
                    for label, fields in runs:
                        t = time.perf_counter()
                        if fields is None:
                            pred, _, _ = run_condition(case, label, 0, seed=seed)
                        else:
                            cfg = PatchConfig(seed=seed, **fields)
                            pred = patch_transfer(case.photo, case.exemplars, cfg)
                        m = all_metrics(pred, case.gt)
                        row = {"mat": name, "lighting": lighting, "seed": seed, "cond": label}
                        row |= {k: round(v, 5) for k, v in m.items()}
                        row["s"] = round(time.perf_counter() - t, 1)
                        print(json.dumps(row), file=out, flush=True)
                        means[(lighting, label)].append(row["render_rmse"])
    print("| lighting | condition | re-render RMSE | rows |")
    print("|---|---|---|---|")
    for (lighting, label), v in means.items():
        print(f"| {lighting} | {label} | {sum(v) / len(v):.4f} | {len(v)} |")


if __name__ == "__main__":
    main()
