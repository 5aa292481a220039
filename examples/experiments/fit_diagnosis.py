"""Does the fine-tuned net fit its own exemplars? Per-map error on its training renders vs the photo.

    python examples/experiments/fit_diagnosis.py demo MATERIAL_DIR [...] --steps 100 \
        [--variant default --variant lr=1.5e-3,collapse_factor=0 ...] [--photo-size 512] \
        [--seed 0] [--renders 8] [--out runs/fit.jsonl] [--weights W] [--whole-image]

A scene is ``demo`` (the wall of :func:`swatch.demo.build_scene`: its 768×1024 photo and three
256-px exemplars) or a material folder (the Table-1 protocol of ``swatch.eval.protocol``: a
``--photo-size`` ambient render and one 256-px ground-truth exemplar). Each (scene, variant) is
fine-tuned once from the ambient prior for ``--steps`` steps; a variant is ``default`` or
comma-separated ``SETTING=JSON`` pairs of :class:`~swatch.train.finetune.FinetuneConfig`
(``lr=1e-3,map_weight=3.0``) plus the tool's own ``dropout=P`` (the rate of the net's dropout
layers while fine-tuning). Then, per exemplar:

* ``train``: per-map RMSE of the fine-tuned net on ``--renders`` fresh crops of that exemplar
  alone, drawn and rendered as the fine-tune draws its single-exemplar targets (random scale,
  crop, rotation; the input scene) with a generator the fine-tune never used;
* ``photo``: per-map RMSE of the tiled (512 px, overlap 256) prediction of the whole photo,
  over the pixels where that exemplar's material lies (the demo's masks; the whole photo for a
  material), and the re-render RMSE of the whole photo;
* ``spread``: each map's standard deviation over the exemplar, and ``mean_baseline``: the RMSE
  of predicting the exemplar's mean map on the photo's pixels of that material.

Maps are scored as ``swatch.eval.metrics.map_rmse`` does (normals as (n + 1)/2, linear albedos,
roughness). ``specular_high`` is the specular RMSE over the pixels whose true specular exceeds
0.3 (bare metal; ``share_high`` says how many there are, in the exemplar and in the training
crops). ``saturated`` is the share of each map's tanh outputs beyond ±0.95 on the training
renders (where tanh's slope is below 0.1), ``bias`` the mean signed error of each map there.
Each row also holds the loss of every step and the
guard's rollbacks. One JSON line per (scene, variant, seed) is appended to ``--out``; rows
already there are skipped, so an interrupted sweep resumes. ``--whole-image`` also scores one
pass of the net over the whole photo (when its sides are multiples of 256) and
``photo_whole``. ``--report`` prints the rows of ``--out`` as tables, ``--markdown PATH`` writes
them there after the run. Pick tuning materials,
never the quality bar's.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import torch

from swatch.color import log_encode
from swatch.demo import build_scene
from swatch.eval.metrics import all_metrics
from swatch.eval.protocol import make_case
from swatch.maps import Svbrdf
from swatch.methods.net import load_network
from swatch.readers import load_material
from swatch.render.scenes import render_input
from swatch.tiling import predict_tiled
from swatch.train.finetune import FinetuneConfig, finetune, prepare_exemplars

MAPS = ("normal", "diffuse", "roughness", "specular")
HIGH_SPECULAR = 0.3


def encoded_maps(s: Svbrdf) -> dict[str, torch.Tensor]:
    """Each map in the encoding ``map_rmse`` scores it in."""
    return {
        "normal": (s.normal + 1) / 2,
        "diffuse": s.diffuse,
        "roughness": s.roughness,
        "specular": s.specular,
    }


def masked_rmse(pred: Svbrdf, gt: Svbrdf, mask: torch.Tensor | None) -> dict[str, float]:
    """Per-map RMSE over the pixels where ``mask`` (``[1, 1, H, W]`` booleans) is set."""
    out = {}
    p, t = encoded_maps(pred), encoded_maps(gt)
    for name in MAPS:
        d = (p[name].double() - t[name].double()) ** 2
        m = torch.ones_like(d[:, :1], dtype=torch.bool) if mask is None else mask
        out[name] = math.sqrt(float(d.mean(1, keepdim=True)[m].mean()))
    high = gt.specular.mean(1, keepdim=True) > HIGH_SPECULAR
    if mask is not None:
        high = high & mask
    if bool(high.any()):
        d = ((pred.specular.double() - gt.specular.double()) ** 2).mean(1, keepdim=True)
        out["specular_high"] = math.sqrt(float(d[high].mean()))
    return out


def spreads(e: Svbrdf) -> dict[str, float]:
    """Each map's standard deviation over the exemplar (pooled over its channels' means)."""
    out = {}
    for name, t in encoded_maps(e).items():
        mu = t.double().mean((2, 3), keepdim=True)
        out[name] = math.sqrt(float(((t.double() - mu) ** 2).mean()))
    out["share_high"] = float((e.specular.mean(1) > HIGH_SPECULAR).double().mean())
    return out


def mean_baseline(e: Svbrdf, gt: Svbrdf, mask: torch.Tensor | None) -> dict[str, float]:
    """RMSE of the exemplar's constant mean map on ``gt``'s pixels under ``mask``."""
    const = Svbrdf(
        **{n: t.mean((2, 3), keepdim=True).expand_as(getattr(gt, n)) for n, t in e.items()}
    )
    return masked_rmse(const, gt, mask)


@torch.no_grad()
def train_render_scores(
    net, exemplar: Svbrdf, cfg: FinetuneConfig, renders: int, seed: int
) -> dict[str, float]:
    """Per-map RMSE of ``net`` on fresh single-exemplar training renders of ``exemplar``."""
    from swatch.augment import random_transform

    s = cfg.sampling
    (ex,) = prepare_exemplars([exemplar], s.crop_size)
    g = torch.Generator().manual_seed(10_000 + seed)  # not a stream the fine-tune used
    sums = dict.fromkeys(MAPS, 0.0)
    bias = dict.fromkeys(MAPS, 0.0)
    sat = dict.fromkeys(MAPS, 0.0)
    high = high_err = 0.0
    channels = {"normal": slice(0, 2), "diffuse": slice(2, 5), "roughness": slice(5, 6)}
    channels["specular"] = slice(6, 9)
    for _ in range(renders):
        target = random_transform(ex, s.crop_size, g, s.scale_bounds, s.rotate)
        out = net(log_encode(render_input(target, g)))
        pred = Svbrdf.from_network(out)
        p, t = encoded_maps(pred), encoded_maps(target)
        for name in MAPS:
            sums[name] += float(((p[name].double() - t[name].double()) ** 2).mean())
            bias[name] += float((p[name].double() - t[name].double()).mean())
            sat[name] += float((out[:, channels[name]].abs() > 0.95).double().mean())
        hi = target.specular.mean(1, keepdim=True) > HIGH_SPECULAR
        high += float(hi.double().mean())
        if bool(hi.any()):
            d = ((pred.specular.double() - target.specular.double()) ** 2).mean(1, keepdim=True)
            high_err += float(d[hi].sum())
    out = {name: math.sqrt(v / renders) for name, v in sums.items()}
    npix = renders * s.crop_size**2
    if high > 0:
        out["specular_high"] = math.sqrt(high_err / (high * npix))
    out["share_high"] = high / renders
    out["saturated"] = {name: round(v / renders, 4) for name, v in sat.items()}
    out["bias"] = {name: round(v / renders, 4) for name, v in bias.items()}
    return out


def load_scene(name: str, photo_size: int, seed: int):
    """``(photo, truth, [(label, exemplar)], masks or None)`` of a scene."""
    if name == "demo":
        sc = build_scene(seed)
        masks = [sc.masks[:, k : k + 1] > 0.5 for k in range(sc.masks.shape[1])]
        return sc.photo, sc.truth, sc.exemplars, masks
    gt = load_material(name)
    label = name.rstrip("/").split("/")[-1]
    case = make_case(label, gt, photo_size, seed=seed)
    return case.photo, case.gt, [(label, case.exemplars[0])], [None]


def parse_variant(text: str) -> tuple[dict, dict]:
    """``(FinetuneConfig settings, tool knobs)`` of a ``--variant``."""
    if text == "default":
        return {}, {}
    settings, knobs = {}, {}
    for item in text.split(","):
        key, _, value = item.partition("=")
        (knobs if key == "dropout" else settings)[key] = json.loads(value)
    return settings, knobs


def run_one(scene: str, variant: str, args) -> dict:
    torch.manual_seed(args.seed)
    settings, knobs = parse_variant(variant)
    cfg = FinetuneConfig(iterations=args.steps, seed=args.seed).updated(**settings)
    photo, truth, exemplars, masks = load_scene(scene, args.photo_size, args.seed)
    model, _ = load_network(args.weights, "prior", args.seed, "cpu")
    if "dropout" in knobs:
        model.dropout.p = float(knobs["dropout"])
    t0 = time.perf_counter()
    history = finetune(model, [e for _, e in exemplars], cfg)
    seconds = time.perf_counter() - t0
    model.dropout.p = model.config.dropout
    model.eval()
    if args.save_dir:
        name = f"{scene.rstrip('/').split('/')[-1]}_{variant}_s{args.seed}_{args.steps}.pt"
        Path(args.save_dir).mkdir(parents=True, exist_ok=True)
        torch.save(model.state_dict(), Path(args.save_dir) / name.replace("/", "_"))
    encoded = log_encode(photo.clamp(0, 1))
    with torch.no_grad():
        pred = predict_tiled(model.predict, encoded, 512, 256)
        whole = None
        if args.whole_image and all(n % 256 == 0 for n in encoded.shape[-2:]):
            whole = model.predict(encoded)
    row = {
        "scene": scene.rstrip("/").split("/")[-1],
        "variant": variant,
        "seed": args.seed,
        "steps": args.steps,
        "seconds": round(seconds, 1),
        "photo_all": {k: round(v, 5) for k, v in all_metrics(pred, truth).items()},
        "rollbacks": history.rollbacks,
        "losses": [round(v, 4) for v in history.losses],
        "exemplars": {},
    }
    if whole is not None:
        row["photo_all_whole"] = {k: round(v, 5) for k, v in all_metrics(whole, truth).items()}
    for (label, e), mask in zip(exemplars, masks, strict=True):
        entry = {
            "train": train_render_scores(model, e, cfg, args.renders, args.seed),
            "photo": masked_rmse(pred, truth, mask),
            "spread": spreads(e),
            "mean_baseline": mean_baseline(e, truth, mask),
        }
        if whole is not None:
            entry["photo_whole"] = masked_rmse(whole, truth, mask)
        row["exemplars"][label] = _rounded(entry)
    return row


def _rounded(x):
    if isinstance(x, dict):
        return {k: _rounded(v) for k, v in x.items()}
    return round(x, 5) if isinstance(x, float) else x


def report(path: Path) -> str:
    """Markdown tables of the rows in ``path``: the fit table, then the variants' photo scores
    (with one pass over the whole photo where it was scored: what ``--method net`` runs on
    photos up to 2048²)."""
    rows = [json.loads(line) for line in path.read_text().splitlines()]
    whole = any("photo_all_whole" in r for r in rows)
    head = "| scene, exemplar, variant | map | train renders | photo (512-px tiles) |"
    head += " photo (one pass) |" if whole else ""
    lines = [head + " spread | mean baseline |", "|---|---|" + "---|" * (5 if whole else 4)]
    for r in rows:
        for label, e in r["exemplars"].items():
            for m in (*MAPS, "specular_high"):
                if m not in e["photo"] and m not in e["train"]:
                    continue
                cells = [e["train"].get(m), e["photo"].get(m)]
                if whole:
                    cells.append(e.get("photo_whole", {}).get(m))
                cells += [e["spread"].get(m), e["mean_baseline"].get(m)]
                text = " | ".join("–" if c is None else f"{c:.4f}" for c in cells)
                lines.append(f"| {r['scene']}, {label}, {r['variant']} | {m} | {text} |")
    keys = (*MAPS, "render_rmse")
    lines += ["", "| scene | variant | inference | " + " | ".join(keys) + " | rollbacks |"]
    lines.append("|---|---|---|" + "---|" * (len(keys) + 1))
    for r in rows:
        for name, scores in (("tiles", r["photo_all"]), ("one pass", r.get("photo_all_whole"))):
            if scores is None:
                continue
            cells = " | ".join(f"{scores[k]:.4f}" for k in keys)
            lines.append(f"| {r['scene']} | {r['variant']} | {name} | {cells} | {r['rollbacks']} |")
    return "\n".join(lines)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scenes", nargs="+", help="demo, or material folders")
    p.add_argument("--variant", action="append", default=None, help="default or K=JSON,K=JSON")
    p.add_argument("--steps", type=int, default=100)
    p.add_argument("--photo-size", type=int, default=512)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--renders", type=int, default=8)
    p.add_argument("--weights", default=None)
    p.add_argument("--whole-image", action="store_true")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", default="runs/fit_diagnosis.jsonl")
    p.add_argument("--save-dir", default=None, help="save each fine-tuned net's weights here")
    p.add_argument("--report", action="store_true", help="print the tables of --out and stop")
    p.add_argument("--markdown", default=None, help="also write the tables to this file")
    p.add_argument("--force", action="store_true", help="start --out over instead of resuming")
    args = p.parse_args()
    if args.report:
        print(report(Path(args.out)))
        return
    torch.set_num_threads(args.threads)
    variants = args.variant or ["default"]
    for v in variants:  # a typo fails here, not after an hour
        FinetuneConfig().updated(**parse_variant(v)[0])
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    done = set()
    if args.force and out.exists():
        out.unlink()
    if out.exists():
        for line in out.read_text().splitlines():
            r = json.loads(line)
            done.add((r["scene"], r["variant"], r["seed"], r["steps"]))
    for variant in variants:
        for scene in args.scenes:
            key = (scene.rstrip("/").split("/")[-1], variant, args.seed, args.steps)
            if key in done:
                continue
            row = run_one(scene, variant, args)
            with out.open("a") as f:
                f.write(json.dumps(row) + "\n")
            brief = {k: row["photo_all"][k] for k in ("roughness", "specular", "render_rmse")}
            print(key, row["seconds"], "s", brief, "rollbacks", row["rollbacks"], file=sys.stderr)
    if args.markdown:
        Path(args.markdown).write_text(report(out) + "\n")


if __name__ == "__main__":
    main()
