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
    from swatch.render.scenes import render_loss_views, sample_loss_views
    from swatch.synth.procedural import generate
    from swatch.train.finetune import (
        FinetuneConfig,
        make_optimizer,
        prepare_exemplars,
        render_training_input,
    )
    from swatch.train.losses import compiled_render, log_renders, map_loss, ssim_view_indices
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
    opt = make_optimizer(model, cfg.optim)
    render_fn = compiled_render() if lc.compile_render else render_loss_views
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
        lp = log_renders(pred, views, render_fn)
        with torch.no_grad():
            lt = log_renders(target, views, render_fn)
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
    """The streamed inference of ``swatch transfer`` on an 8-bit photo, split into stages.

    Stages, each as wall and CPU seconds (CPU: all threads of the process, so on a busy machine
    it shows the work better than the wall clock): reading rows of the photo and converting them
    (sRGB decode, exposure, log encoding), the network, blending (everything else in
    :func:`swatch.tiling.blend_rows`), and encoding and writing the six PNG maps
    (:func:`swatch.materials.save_material_rows`).
    """
    import tempfile

    import numpy as np
    import torch

    from swatch.color import log_encode
    from swatch.images.decode import ImageInfo
    from swatch.images.photo import PhotoRows
    from swatch.materials import save_material_rows
    from swatch.net.unet import PRESETS, SvbrdfUNet
    from swatch.tiling import blend_rows

    if spec.get("threads"):
        torch.set_num_threads(spec["threads"])
    torch.manual_seed(0)
    if spec.get("weights"):
        from swatch.net.weights import load_weights

        model = load_weights(spec["weights"])[0].eval()
    else:
        model = SvbrdfUNet(PRESETS[spec["preset"]]).eval()
    tile, overlap, side = spec["tile"], spec["overlap"], spec["photo_px"]
    rng = np.random.default_rng(0)
    samples = rng.integers(0, 256, (side, side, 3), dtype=np.uint8)
    photo = PhotoRows(samples, ImageInfo(None, "PNG", side, side, 3, 8, False, "RGB"))
    clock = {k: [0.0, 0.0] for k in ("read", "network", "blend_and_read", "rows_total")}

    def timed(key, fn):
        def wrapped(*a):
            w, c = time.perf_counter(), time.process_time()
            out = fn(*a)
            clock[key][0] += time.perf_counter() - w
            clock[key][1] += time.process_time() - c
            return out

        return wrapped

    from swatch.net.runtime import predictor

    predict = timed("network", predictor(model, tile, spec.get("runtime") or "auto"))
    rows = timed("read", lambda idx: log_encode(photo.rows(idx).clamp(0, 1)))

    def generator():
        it = iter(blend_rows(predict, rows, side, side, tile, overlap, spec["tile_batch"]))
        nxt = timed("rows_total", lambda: next(it, None))
        while (item := nxt()) is not None:
            yield item

    with torch.inference_mode():
        model.predict(torch.zeros(spec["tile_batch"], 3, tile, tile))  # warm-up
    with tempfile.TemporaryDirectory() as tmp:
        w0, c0 = time.perf_counter(), time.process_time()
        save_material_rows(generator(), Path(tmp) / "m", side, side)
        total = [time.perf_counter() - w0, time.process_time() - c0]
    net, read, rows_total = clock["network"], clock["read"], clock["rows_total"]
    stages = {
        "read_convert": read,
        "network": net,
        "blend": [rows_total[i] - net[i] - read[i] for i in range(2)],
        "write": [total[i] - rows_total[i] for i in range(2)],
    }
    return {
        "stages_wall_cpu_s": stages,
        "total_s": total[0],
        "total_cpu_s": total[1],
        "network_s": net[0],
        "blend_s": stages["blend"][0],
        "mp_per_s": side * side / 1e6 / total[0],
        "mp_per_cpu_s": side * side / 1e6 / total[1],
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
    p.add_argument("--tile-batch", type=int, default=1)
    p.add_argument("--weights", type=Path, help="inference net (default: untrained --preset)")
    p.add_argument("--inference-only", action="store_true", help="skip the fine-tune rows")
    p.add_argument("--runtime", default="auto", help="inference runtime: auto, torch or onnx")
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
    # "facts", "argv" and "rows" (the fine-tune rows) as the other benchmarks write them, so
    # tools/write_benchmarks_doc.py renders this file too.
    doc: dict = {"facts": facts, "argv": sys.argv, "rows": [], "inference": None}
    header = "| exemplars | " + " | ".join(STAGES) + " | step s |"
    print(f"fine-tune step, {args.preset} preset, median of {args.steps} steps (ms; share)\n")
    print(header)
    print("|" + "---|" * (len(STAGES) + 2))
    for n in () if args.inference_only else (1, 3):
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
        doc["rows"].append(r)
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
        "weights": str(args.weights) if args.weights else None,
        "runtime": args.runtime,
        "tile_batch": args.tile_batch,
        "preset": args.preset,
        "tile": args.tile,
        "overlap": args.overlap,
        "photo_px": args.photo_px,
        "threads": threads,
    }
    r = {**spec, **run_worker(__file__, spec, threads, args.timeout)}
    doc["inference"] = r
    print(
        f"\ninference of a {args.photo_px}² 8-bit photo, tile {args.tile}, overlap "
        f"{args.overlap}, tile batch {args.tile_batch}, runtime {args.runtime}: streamed rows "
        "in, six PNG maps out\n"
    )
    if "error" in r:
        print(f"failed: {r['error']}")
    else:
        print("| stage | wall s | share | CPU s | share |\n|---|---|---|---|---|")
        for name, (w, c) in r["stages_wall_cpu_s"].items():
            print(
                f"| {name} | {w:.2f} | {100 * w / r['total_s']:.0f} % | {c:.2f} "
                f"| {100 * c / r['total_cpu_s']:.0f} % |"
            )
        print(
            f"| total | {r['total_s']:.2f} | | {r['total_cpu_s']:.2f} | |\n\n"
            f"{r['mp_per_s']:.3f} MP/s wall, {r['mp_per_cpu_s']:.3f} MP per CPU-second"
        )
    write_json(args.json, doc)


if __name__ == "__main__":
    main()
