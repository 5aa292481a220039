"""Where a fine-tune step and an inference tile spend their time, stage by stage.

One fine-tune step of ``swatch.train.finetune`` at the default settings is split into: exemplar
sampling and augmentation, the input render, the forward pass, the loss renders, MS-SSIM, the
map term, the backward pass and the optimiser step (``torch.autograd`` runs the whole backward
at once, so it is one stage). Each stage is timed with a wall clock around the same calls the
fine-tune makes, after warm-up steps; the table gives the median per stage and its share of the
step. Rows for 1 and 3 exemplars. Inference: the network on one tile against the blending and
bookkeeping of ``predict_tiled`` on a photo of ``--photo-px`` pixels on a side.

Run::

    python benchmarks/bench_profile.py --json benchmarks/results/profile.json
    python benchmarks/bench_profile.py --quick      # a smoke run: figures mean nothing
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

from bench_net import emit, format_facts, machine_facts, quick_defaults, run_worker, write_json

STAGES = (
    "sample",
    "input_render",
    "forward",
    "loss_renders",
    "ms_ssim",
    "map_loss",
    "backward",
    "optimiser",
)


def finetune_worker(spec: dict) -> dict:
    import torch

    from swatch.augment import exemplar_sample
    from swatch.color import log_encode
    from swatch.maps import Svbrdf
    from swatch.net.unet import PRESETS, SvbrdfUNet
    from swatch.render.scenes import sample_loss_views
    from swatch.synth.procedural import generate
    from swatch.train.finetune import FinetuneConfig, prepare_exemplars, render_training_input
    from swatch.train.losses import log_renders, map_loss, ssim_view_indices
    from swatch.train.ssim import ms_ssim

    if spec.get("threads"):
        torch.set_num_threads(spec["threads"])
    torch.manual_seed(0)
    model = SvbrdfUNet(PRESETS[spec["preset"]]).train()
    cfg = FinetuneConfig()
    s, lc = cfg.sampling, cfg.loss
    exemplars = prepare_exemplars(
        [generate(10 + i, spec["exemplar_size"]) for i in range(spec["exemplars"])], s.crop_size
    )
    opt = torch.optim.Adam(model.parameters(), lr=cfg.optim.lr, betas=(cfg.optim.beta1, 0.999))
    g = torch.Generator().manual_seed(0)
    times: dict[str, list[float]] = {k: [] for k in STAGES}
    for step in range(spec["warmup"] + spec["steps"]):
        t = [time.perf_counter()]
        target = exemplar_sample(
            exemplars, s.crop_size, g, s.augment, s.scale_bounds, s.rotate, s.single_probability
        )
        t.append(time.perf_counter())
        inputs = log_encode(render_training_input(target, cfg.lighting, g))
        t.append(time.perf_counter())
        pred = Svbrdf.from_network(model(inputs))
        t.append(time.perf_counter())
        views = sample_loss_views(1, g, lc.n_diffuse, lc.n_specular)
        lp = log_renders(pred, views)
        with torch.no_grad():
            lt = log_renders(target, views)
        render = (lp - lt).abs().mean()
        t.append(time.perf_counter())
        idx = ssim_view_indices(lp.shape[1], lc.ssim_views)
        b, h, w = lp.shape[0], pred.height, pred.width
        ssim = 1 - ms_ssim(
            lp[:, idx].reshape(b * len(idx), 3, h, w),
            lt[:, idx].reshape(b * len(idx), 3, h, w),
            data_range=1.0,
        )
        t.append(time.perf_counter())
        total = render + ssim + lc.map_weight * map_loss(pred, target)
        t.append(time.perf_counter())
        opt.zero_grad(set_to_none=True)
        total.backward()
        t.append(time.perf_counter())
        opt.step()
        t.append(time.perf_counter())
        if step >= spec["warmup"]:
            for name, a, b_ in zip(STAGES, t[:-1], t[1:], strict=True):
                times[name].append(b_ - a)
    median = {k: statistics.median(v) for k, v in times.items()}
    return {"stage_s": median, "step_s": sum(median.values())}


def inference_worker(spec: dict) -> dict:
    import torch

    from swatch.net.unet import PRESETS, SvbrdfUNet
    from swatch.tiling import predict_tiled

    if spec.get("threads"):
        torch.set_num_threads(spec["threads"])
    torch.manual_seed(0)
    model = SvbrdfUNet(PRESETS[spec["preset"]]).eval()
    tile, overlap, side = spec["tile"], spec["overlap"], spec["photo_px"]
    photo = torch.rand(1, 3, side, side) * 2 - 1
    calls: list[float] = []

    def timed(x: torch.Tensor) -> torch.Tensor:
        t = time.perf_counter()
        out = model.predict(x)
        calls.append(time.perf_counter() - t)
        return out

    with torch.no_grad():
        model.predict(photo[..., :tile, :tile])  # warm-up
        t = time.perf_counter()
        predict_tiled(timed, photo, tile, overlap)
        total = time.perf_counter() - t
    net = sum(calls)
    return {
        "tiles": len(calls),
        "total_s": total,
        "network_s": net,
        "blend_s": total - net,
        "tile_s": statistics.median(calls),
        "mp_per_s": side * side / 1e6 / total,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--preset", default="compact")
    p.add_argument("--steps", type=int, default=20, help="fine-tune steps timed per row")
    p.add_argument("--warmup", type=int, default=3)
    p.add_argument("--exemplar-size", type=int, default=512)
    p.add_argument("--photo-px", type=int, default=1024, help="side of the inference photo")
    p.add_argument("--tile", type=int, default=512)
    p.add_argument("--overlap", type=int, default=256)
    p.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    p.add_argument("--timeout", type=float, default=3600)
    p.add_argument("--json", help="also write the results to this JSON file")
    p.add_argument("--quick", action="store_true", help="a smoke run: tiny net, 2 steps")
    p.add_argument("--worker", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.worker:
        spec = json.loads(args.worker)
        emit(finetune_worker(spec) if spec["kind"] == "finetune" else inference_worker(spec))
        return
    if args.quick:
        quick_defaults(args, preset="tiny", steps=2, warmup=1, exemplar_size=256, photo_px=512)
    threads = args.threads or None
    facts = machine_facts(threads)
    print(format_facts(facts))
    print(f"command: {' '.join([Path(sys.executable).name, *sys.argv])}\n")
    doc: dict = {"machine": facts, "command": sys.argv, "finetune": [], "inference": None}
    header = "| exemplars | " + " | ".join(STAGES) + " | step s |"
    print(f"fine-tune step, {args.preset} preset, median of {args.steps} steps (ms; share)\n")
    print(header)
    print("|" + "---|" * (len(STAGES) + 2))
    for n in (1, 3):
        spec = {
            "kind": "finetune",
            "preset": args.preset,
            "exemplars": n,
            "exemplar_size": args.exemplar_size,
            "steps": args.steps,
            "warmup": args.warmup,
            "threads": threads,
        }
        r = {**spec, **run_worker(__file__, spec, threads, args.timeout)}
        doc["finetune"].append(r)
        if "error" in r:
            print(f"| {n} | failed: {r['error']} |")
            continue
        cells = [
            f"{1000 * r['stage_s'][k]:.0f} ({100 * r['stage_s'][k] / r['step_s']:.0f} %)"
            for k in STAGES
        ]
        print(f"| {n} | " + " | ".join(cells) + f" | {r['step_s']:.3f} |")
    spec = {
        "kind": "inference",
        "preset": args.preset,
        "tile": args.tile,
        "overlap": args.overlap,
        "photo_px": args.photo_px,
        "threads": threads,
    }
    r = {**spec, **run_worker(__file__, spec, threads, args.timeout)}
    doc["inference"] = r
    print(f"\ninference of a {args.photo_px}² photo, tile {args.tile}, overlap {args.overlap}\n")
    if "error" in r:
        print(f"failed: {r['error']}")
    else:
        print(
            "| tiles | network s | blending s | total s | s per tile | MP/s |\n|---|---|---|---|---|---|"
        )
        print(
            f"| {r['tiles']} | {r['network_s']:.2f} ({100 * r['network_s'] / r['total_s']:.0f} %) "
            f"| {r['blend_s']:.2f} ({100 * r['blend_s'] / r['total_s']:.0f} %) | {r['total_s']:.2f} "
            f"| {r['tile_s']:.3f} | {r['mp_per_s']:.3f} |"
        )
    write_json(args.json, doc)


if __name__ == "__main__":
    main()
