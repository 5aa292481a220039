"""Patch-method variants on the Table-1 protocol, one setting of PatchConfig at a time.

    python examples/experiments/patch_variants.py MATERIAL_DIR [...] \
        --field query_stride --values 2 4 8 [--set coherence=0.5 ...] [--seeds 0] \
        [--photo-size 768] [--lightings ambient mixed] [--scale 1 0.5]

A photo of each ground-truth material (long side ``--photo-size``) under each lighting, one
256-px ground-truth exemplar (resampled by ``--scale``: 0.5 gives a 2× close-up, which the
method must find at the photo's scale), :func:`swatch.methods.patch.patch_transfer` with
``--field`` set to each of ``--values`` (JSON literals). Prints one JSON line per (material,
seed, lighting, scale, value) and a mean per (lighting, scale, value) at the end. Pick
materials that no evaluation uses (the quality bar's six stay out of design decisions).
"""

from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict

KEYS = ("normal", "diffuse", "roughness", "specular", "render_rmse")


def one(path: str, size: int, seed: int, lighting: str, scale: float, cfg) -> dict:
    from swatch.eval.metrics import all_metrics
    from swatch.eval.protocol import make_case
    from swatch.methods.patch import patch_transfer
    from swatch.methods.patch.library import scaled
    from swatch.readers import load_material

    gt = load_material(path)
    name = path.rstrip("/").split("/")[-1]
    case = make_case(name, gt, size, seed=seed, lighting=lighting)
    exemplars = [scaled(e, 1 / scale) for e in case.exemplars]
    info: dict = {}
    t = time.perf_counter()
    pred = patch_transfer(case.photo, exemplars, cfg, info=info)
    seconds = time.perf_counter() - t
    m = all_metrics(pred, case.gt)
    row = {"material": name, "seed": seed, "lighting": lighting, "scale": scale}
    row |= {k: round(v, 5) for k, v in m.items()} | {"seconds": round(seconds, 2)}
    row["scales_found"] = info.get("exemplar_scales")
    return row


def main() -> None:
    import torch

    from swatch.methods.patch import PatchConfig

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("materials", nargs="+")
    p.add_argument("--field", default="seed", help="a PatchConfig field")
    p.add_argument("--values", nargs="+", default=["0"], help="JSON literals: 4, true, null")
    p.add_argument("--set", nargs="*", default=[], metavar="FIELD=JSON", help="fixed fields")
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--photo-size", type=int, default=768)
    p.add_argument("--lightings", nargs="+", default=["ambient"])
    p.add_argument(
        "--scale", type=float, nargs="+", default=[1.0], help="exemplar close-up factor⁻¹"
    )
    p.add_argument("--threads", type=int, default=2)
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    fixed = {k: json.loads(v) for k, v in (s.split("=", 1) for s in args.set)}
    means: dict = defaultdict(list)
    for value in [json.loads(v) for v in args.values]:
        cfg = PatchConfig(**{**fixed, args.field: value})
        for lighting in args.lightings:
            for scale in args.scale:
                for path in args.materials:
                    for seed in args.seeds:
                        row = one(path, args.photo_size, seed, lighting, scale, cfg)
                        row[args.field] = value
                        print(json.dumps(row), flush=True)
                        means[(lighting, scale, json.dumps(value))].append(row)
    print("\n| lighting | scale | value | normal | diffuse | roughness | specular | render | s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for (lighting, scale, value), rows in means.items():
        avg = {k: sum(r[k] for r in rows) / len(rows) for k in rows[0] if k in KEYS + ("seconds",)}
        cells = " | ".join(f"{avg[k]:.4f}" for k in KEYS)
        print(f"| {lighting} | {scale} | {value} | {cells} | {avg['seconds']:.1f} |")


if __name__ == "__main__":
    main()
