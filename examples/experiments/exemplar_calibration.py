"""Exemplar calibration experiment: a per-channel affine fix of the fine-tuned diffuse and
roughness, fitted on the net's predictions of renders of the exemplars (docs/decisions.md).

    python examples/experiments/exemplar_calibration.py MATERIAL [...] --steps 50 100 \
        [--conditions ours random_init] [--weights W] [--seeds 0] [--photo-size 512] [--renders 4]

Table-1 protocol (ambient render of each material, one 256-px GT exemplar). One fine-tune per
(material, seed, condition); at each of ``--steps`` the whole photo is predicted, then the
exemplar is rendered ``--renders`` times under the ambient input scene (a seeded light each),
predicted with the same net, and ``gt = a·pred + b`` is fitted by least squares per channel of
diffuse and roughness; the photo's prediction is scored raw and with that fix. Prints one JSON
line per (material, seed, condition, step, variant). A MATERIAL ending in ``.png`` is a
Deschaintre-style strip. Materials that no evaluation uses only.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp

import torch


def fit_affine(pred: torch.Tensor, gt: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-channel least-squares ``gt ≈ a·pred + b`` over batch and pixels."""
    p = pred.transpose(0, 1).reshape(pred.shape[1], -1)
    t = gt.transpose(0, 1).reshape(gt.shape[1], -1)
    pm, tm = p.mean(1, keepdim=True), t.mean(1, keepdim=True)
    var = ((p - pm) ** 2).mean(1, keepdim=True)
    cov = ((p - pm) * (t - tm)).mean(1, keepdim=True)
    a = torch.where(var > 1e-8, cov / var.clamp_min(1e-8), torch.ones_like(var))
    b = tm - a * pm
    return a.view(1, -1, 1, 1), b.view(1, -1, 1, 1)


def one(job: tuple) -> None:
    from swatch.color import log_encode
    from swatch.eval.metrics import all_metrics
    from swatch.eval.protocol import finetune_setup, make_case
    from swatch.maps import Svbrdf
    from swatch.materials import load_material, load_strip
    from swatch.pipeline import load_network
    from swatch.render.scenes import render_input
    from swatch.tiling import predict_tiled
    from swatch.train.finetune import FinetuneConfig, finetune

    torch.set_num_threads(1)
    path, steps, size, seed, weights, condition, renders = job
    gt = load_strip(path)[0] if path.endswith(".png") else load_material(path)
    name = path.rstrip("/").split("/")[-1].removesuffix(".png")
    case = make_case(name, gt, size, seed=seed)
    encoded = log_encode(case.photo.clamp(0, 1))
    init, overrides = finetune_setup(condition)
    cfg = FinetuneConfig(iterations=max(steps), seed=seed).updated(**overrides)
    model, _ = load_network(weights, init, seed, "cpu")
    ex = case.exemplars[0]
    g = torch.Generator().manual_seed(12345 + seed)
    with torch.no_grad():
        ex_inputs = log_encode(torch.cat([render_input(ex, g) for _ in range(renders)]))

    def snapshot(step: int, net) -> None:
        predict = net.predict
        with torch.no_grad():
            pred = predict_tiled(predict, encoded, 512, 256)
            ex_pred = predict(ex_inputs)
        d_gt = ex.diffuse.expand(renders, -1, -1, -1)
        r_gt = ex.roughness.expand(renders, -1, -1, -1)
        ad, bd = fit_affine(ex_pred.diffuse, d_gt)
        ar, br = fit_affine(ex_pred.roughness, r_gt)
        fixed = Svbrdf(
            pred.normal,
            (ad * pred.diffuse + bd).clamp(0, 1),
            (ar * pred.roughness + br).clamp(0, 1),
            pred.specular,
        )
        for variant, p in (("raw", pred), ("calibrated", fixed)):
            m = all_metrics(p, case.gt)
            row = {"material": name, "seed": seed, "condition": condition, "variant": variant}
            row |= {"step": step} | {k: round(v, 5) for k, v in m.items()}
            if variant == "calibrated":
                row["a_d"] = [round(float(v), 3) for v in ad.flatten()]
                row["b_d"] = [round(float(v), 3) for v in bd.flatten()]
                row["a_r"], row["b_r"] = round(float(ar), 3), round(float(br), 3)
            print(json.dumps(row), flush=True)

    finetune(model, [ex], cfg, checkpoints=tuple(steps), on_checkpoint=snapshot)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("materials", nargs="+")
    p.add_argument("--steps", type=int, nargs="+", default=[50, 100])
    p.add_argument("--photo-size", type=int, default=512)
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--weights", default=None, help="ambient weights (default: shipped)")
    p.add_argument("--conditions", nargs="+", default=["ours", "random_init"])
    p.add_argument("--renders", type=int, default=4)
    p.add_argument("--jobs", type=int, default=2)
    args = p.parse_args()
    jobs = [
        (m, sorted(args.steps), args.photo_size, s, args.weights, c, args.renders)
        for c in args.conditions
        for m in args.materials
        for s in args.seeds
    ]
    with mp.get_context("spawn").Pool(args.jobs) as pool:
        pool.map(one, jobs, chunksize=1)


if __name__ == "__main__":
    main()
