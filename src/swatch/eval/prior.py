"""Is a pre-trained prior measurably useful?

On procedural validation materials (seeds ≥ :data:`VALIDATION_SEED_BASE`, never drawn by
training), compare the network on renders of its own scene with two trivial predictors:

* ``mean``: the per-image mean of the *true* material (an oracle for the average reflectance,
  flat normals);
* ``constant``: mid-grey diffuse, specular 0.04, roughness 0.5, flat.

The result also breaks the network and the ``mean`` predictor down by procedural family
(:func:`~swatch.synth.procedural.sample_family` of each seed), which shows where a prior loses
to flat normals.

``python -m tools.prior_report`` (from the repository root) prints these tables.
"""

from __future__ import annotations

import torch

from swatch.eval.metrics import all_metrics
from swatch.maps import Svbrdf
from swatch.net.weights import load_weights
from swatch.train.pretrain.data import VALIDATION_SEED_BASE, render_scene

KEYS = ("normal", "diffuse", "roughness", "specular", "render_rmse")
# Validation materials for this report start past the pre-training run's own validation seeds.
REPORT_SEED_OFFSET = 10_000


def mean_predictor(gt: Svbrdf) -> Svbrdf:
    out = gt.map(lambda t: t.mean((2, 3), keepdim=True).expand_as(t).clone())
    out.normal = torch.zeros_like(gt.normal)
    out.normal[:, 2] = 1
    return out


def constant_predictor(gt: Svbrdf) -> Svbrdf:
    return Svbrdf.constant(1, gt.height, gt.width, diffuse=0.5, specular=0.04, roughness=0.5)


@torch.no_grad()
def evaluate_prior(
    weights: str, scene: str, count: int = 64, size: int = 256, seed: int = 0
) -> dict:
    from swatch.synth.procedural import generate, sample_family

    model, info = load_weights(weights)
    g = torch.Generator().manual_seed(seed)
    sums: dict[str, dict[str, float]] = {"network": {}, "mean": {}, "constant": {}}
    # Per family: sums of each predictor's metrics, divided by the family's count at the end.
    families: dict[str, dict] = {}
    for i in range(count):
        material_seed = VALIDATION_SEED_BASE + REPORT_SEED_OFFSET + i
        gt = generate(material_seed, size=size)
        pred = model.predict(render_scene(scene, gt, g, jitter=False))
        fam = families.setdefault(
            sample_family(material_seed), {"count": 0, "network": {}, "mean": {}}
        )
        fam["count"] += 1
        for name, p in (
            ("network", pred),
            ("mean", mean_predictor(gt)),
            ("constant", constant_predictor(gt)),
        ):
            for k, v in all_metrics(p, gt).items():
                sums[name][k] = sums[name].get(k, 0.0) + v / count
                if name in fam:
                    fam[name][k] = fam[name].get(k, 0.0) + v
    for fam in families.values():
        for name in ("network", "mean"):
            fam[name] = {k: v / fam["count"] for k, v in fam[name].items()}
    return {
        "weights": str(weights),
        "scene": scene,
        "count": count,
        "size": size,
        "steps": info.get("total_steps", info.get("steps")),
        "metrics": sums,
        "by_family": dict(sorted(families.items())),
    }


def markdown(result: dict) -> str:
    lines = [
        f"| {result['scene']} prior ({result['count']} materials) | " + " | ".join(KEYS) + " |",
        "|---|" + "---|" * len(KEYS),
    ]
    for name, m in result["metrics"].items():
        lines.append(f"| {name} | " + " | ".join(f"{m[k]:.4f}" for k in KEYS) + " |")
    return "\n".join(lines)


def markdown_by_family(result: dict, keys: tuple[str, ...] = ("normal", "render_rmse")) -> str:
    """Network vs the ``mean`` predictor per family; a family's share of the mean gap is its
    count × its gap / the total count (the column that says which family costs the most)."""
    count = result["count"]
    head = " | ".join(f"{k} net / mean | {k} share of gap" for k in keys)
    lines = [f"| family | n | {head} |", "|---|---|" + "---|---|" * len(keys)]
    for name, fam in result["by_family"].items():
        cells = []
        for k in keys:
            net, mean = fam["network"][k], fam["mean"][k]
            better = "**" if net < mean else ""
            cells.append(f"{better}{net:.4f}{better} / {mean:.4f}")
            cells.append(f"{fam['count'] * (net - mean) / count:+.4f}")
        lines.append(f"| {name} | {fam['count']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
