"""Cost of the net's inference on the CPU: one whole-image pass vs 512-px tiles (overlap 256).

    python examples/experiments/net_inference_cost.py [--sizes 768x1024 1024x1024 ...] \
        [--runtimes onnx torch] [--threads 1] [--out runs/net_inference_cost.jsonl]

Every (size, inference, runtime) runs in its own subprocess on a random photo with the shipped
ambient net (fine-tuning changes the weights, not the cost). It reports the predictor's build
time (the ONNX export), the inference's wall and CPU seconds, the resident set just before the
inference and the process's peak RSS (``ru_maxrss``; the inference is its last and, for one
pass, its largest step). The size is the network's input: a photo of at most that size pads to
it. With ``--transfer`` each configuration is instead a whole ``run_transfer(method="net",
do_finetune=False)`` of a procedural photo and one 256-px exemplar, tiles forced by
``WHOLE_IMAGE_PIXELS = 0``; it reports the transfer's own ``inference_s`` and ``export_s`` and
the CPU seconds of the whole call. Prints and appends one JSON line per configuration.
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def rss_mb() -> float:
    pages = int(Path("/proc/self/statm").read_text().split()[1])
    return pages * resource.getpagesize() / 2**20


def transfer_worker(spec: dict) -> dict:
    import torch

    import swatch.methods.net as net_method
    from swatch.pipeline import run_transfer
    from swatch.render.scenes import render_input
    from swatch.synth.procedural import generate

    torch.set_num_threads(spec["threads"])
    h, w = spec["height"], spec["width"]
    gt = generate(3, size=(h, w))
    photo = render_input(gt, torch.Generator().manual_seed(0), augment=False)
    exemplar = gt.crop(0, 0, 256, 256).clone()
    if spec["inference"] == "tiles":
        net_method.WHOLE_IMAGE_PIXELS = 0
    t, c = time.perf_counter(), time.process_time()
    r = run_transfer(photo, [exemplar], method="net", do_finetune=False, runtime=spec["runtime"])
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    assert r.info["inference"] == spec["inference"]
    timings = r.info["timings"]
    return {
        "export_s": round(timings.get("export_s", 0.0), 2),
        "inference_s": round(timings["inference_s"], 2),
        "transfer_wall_s": round(wall, 2),
        "transfer_cpu_s": round(cpu, 2),
        "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024),
    }


def worker(spec: dict) -> dict:
    import torch

    if spec.get("transfer"):
        return transfer_worker(spec)

    from swatch.methods.net import load_network, whole_image_predictor
    from swatch.net.runtime import predictor
    from swatch.tiling import predict_tiled, predict_whole

    torch.set_num_threads(spec["threads"])
    h, w = spec["height"], spec["width"]
    model, _ = load_network(None, "prior", 0, "cpu")
    model.eval()
    gen = torch.Generator().manual_seed(0)
    encoded = torch.rand(1, 3, h, w, generator=gen) * 2 - 1
    t = time.perf_counter()
    if spec["inference"] == "whole":
        predict = whole_image_predictor(model, spec["runtime"])
    else:
        predict = predictor(model, 512, spec["runtime"])
    build = time.perf_counter() - t
    before = rss_mb()
    t, c = time.perf_counter(), time.process_time()
    with torch.no_grad():
        if spec["inference"] == "whole":
            predict_whole(predict, encoded)
        else:
            predict_tiled(predict, encoded, 512, 256)
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {
        "build_s": round(build, 2),
        "inference_wall_s": round(wall, 2),
        "inference_cpu_s": round(cpu, 2),
        "rss_before_mb": round(before),
        "peak_rss_mb": round(peak),
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--sizes", nargs="+", default=["768x1024", "1024x1024", "1280x1536", "2048x2048"]
    )
    p.add_argument("--inferences", nargs="+", default=["whole", "tiles"])
    p.add_argument("--runtimes", nargs="+", default=["onnx", "torch"])
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--transfer", action="store_true", help="time run_transfer's inference")
    p.add_argument("--out", default="runs/net_inference_cost.jsonl")
    p.add_argument("--worker", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.worker:
        print("RESULT " + json.dumps(worker(json.loads(args.worker))), flush=True)
        return
    sys.path.insert(0, str(ROOT))
    from benchmarks.bench_net import cpu_model, run_worker

    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    for size in args.sizes:
        h, w = (int(v) for v in size.split("x"))
        for runtime in args.runtimes:
            for inference in args.inferences:
                spec = {"height": h, "width": w, "inference": inference, "runtime": runtime}
                spec |= {"threads": args.threads, "transfer": args.transfer}
                row = {**spec, "mp": round(h * w / 1e6, 2), "cpu": cpu_model()}
                row |= run_worker(__file__, spec, args.threads, timeout=1800)
                print(json.dumps(row), flush=True)
                with out.open("a") as f:
                    f.write(json.dumps(row) + "\n")


if __name__ == "__main__":
    main()
