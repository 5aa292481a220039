"""The fine-tune's random scale range on the demo wall: clipped at what fits, or not (the default).

    python examples/experiments/finetune_scale_range.py --steps 500 [--variant unclipped] \
        [--out runs/finetune_scale_range.jsonl]
    python examples/experiments/finetune_scale_range.py --variant unclipped \
        --materials <mossyrock> <interior_concrete_wall_001> --jobs 2

``scale_range`` (0.5, 2) is sampled log-uniformly, but :func:`swatch.augment.random_transform`
raises every scale to what fits inside the exemplar, so with 256-px exemplars and 256-px crops
every scale below 1 becomes exactly 1 (half of all draws). ``--variant unclipped`` keeps the
draw: a scale below what fits shrinks the whole exemplar by it (area resampling) and fills the
crop with its mirror images (normals flipped with the pixels, so the tiling is continuous and
physically consistent), at a random offset. ``--variant clipped`` is the sampling before (scales raised to what fits); ``unclipped`` is
what :func:`swatch.augment.random_transform` now does for two or more exemplars (here also
applied to one).

Fine-tunes the ambient prior on the exemplars of :func:`swatch.demo.build_scene` as
``net_test_time.py`` does (same seed and config), then scores the photo (truth exposure) with
one whole-image pass and with 512-px tiles (overlap 256). Prints and appends one JSON line per
inference. With ``--materials`` it runs ``tiling_variants.py``'s Table-1 protocol on those
materials instead (1024-px photos, one 256-px exemplar, 512/256 tiles and one pass) under the
chosen sampling, printing its lines.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

import swatch.augment as augment
from swatch.color import log_encode
from swatch.demo import build_scene
from swatch.eval.metrics import all_metrics
from swatch.maps import Svbrdf
from swatch.methods.net import load_network
from swatch.tiling import predict_tiled, predict_whole
from swatch.train.finetune import FinetuneConfig, finetune


def _clipped(
    svbrdf: Svbrdf,
    size: int,
    generator: torch.Generator,
    scale_range: tuple[float, float] = (1.0, 1.0),
    rotate: bool = True,
) -> Svbrdf:
    """The sampling before: every scale raised to what fits inside the material."""
    lo, hi = scale_range
    u = float(torch.rand((), generator=generator))
    scale = float(torch.exp(torch.tensor(lo).log() * (1 - u) + torch.tensor(hi).log() * u))
    scale = max(scale, size / min(svbrdf.height, svbrdf.width))
    src = min(max(1, round(size / scale)), svbrdf.height, svbrdf.width)
    top = int(torch.randint(0, svbrdf.height - src + 1, (), generator=generator))
    left = int(torch.randint(0, svbrdf.width - src + 1, (), generator=generator))
    out = augment.scale_crop(svbrdf, size / src, top, left, size)
    if rotate:
        out = augment.rotate90(out, int(torch.randint(0, 4, (), generator=generator)))
        if bool(torch.rand((), generator=generator) < 0.5):
            out = augment.flip(out, horizontal=True)
    return out


def mirror_crop(svbrdf: Svbrdf, top: int, left: int, size: int) -> Svbrdf:
    """A ``size²`` window at (top, left) of the material mirrored without end, normals mirrored
    with their pixels (n_x → −n_x in left↔right images, n_y → −n_y in top↔bottom ones)."""

    def axis(n: int, offset: int) -> tuple[torch.Tensor, torch.Tensor]:
        k = (offset + torch.arange(size)) % (2 * n)
        flipped = k >= n
        return torch.where(flipped, 2 * n - 1 - k, k), flipped

    rows, fy = axis(svbrdf.height, top)
    cols, fx = axis(svbrdf.width, left)
    out = svbrdf.map(lambda t: t[:, :, rows][:, :, :, cols])
    n = out.normal
    sx = torch.where(fx, -1.0, 1.0).to(n).view(1, 1, 1, -1)
    sy = torch.where(fy, -1.0, 1.0).to(n).view(1, 1, -1, 1)
    out.normal = torch.cat([n[:, 0:1] * sx, n[:, 1:2] * sy, n[:, 2:3]], 1)
    return out


def random_transform_unclipped(
    svbrdf: Svbrdf,
    size: int,
    generator: torch.Generator,
    scale_range: tuple[float, float] = (1.0, 1.0),
    rotate: bool = True,
) -> Svbrdf:
    """:func:`swatch.augment.random_transform` without raising small scales to what fits."""
    lo, hi = scale_range
    u = float(torch.rand((), generator=generator))
    scale = float(torch.exp(torch.tensor(lo).log() * (1 - u) + torch.tensor(hi).log() * u))
    fit = size / min(svbrdf.height, svbrdf.width)
    if scale >= fit:
        src = min(max(1, round(size / scale)), svbrdf.height, svbrdf.width)
        top = int(torch.randint(0, svbrdf.height - src + 1, (), generator=generator))
        left = int(torch.randint(0, svbrdf.width - src + 1, (), generator=generator))
        out = augment.scale_crop(svbrdf, size / src, top, left, size)
    else:  # zoom out past the exemplar: shrink it whole and mirror it to fill the crop
        h = max(2, round(svbrdf.height * scale))
        w = max(2, round(svbrdf.width * scale))
        small = svbrdf.resize(h, w)
        top = int(torch.randint(0, 2 * h, (), generator=generator))
        left = int(torch.randint(0, 2 * w, (), generator=generator))
        out = mirror_crop(small, top, left, size)
    if rotate:
        out = augment.rotate90(out, int(torch.randint(0, 4, (), generator=generator)))
        if bool(torch.rand((), generator=generator) < 0.5):
            out = augment.flip(out, horizontal=True)
    return out


def _table1(job: tuple) -> None:
    """One material of ``tiling_variants.py`` under the sampling ``job[0]`` (a pool worker)."""
    import sys

    sys.path.insert(0, str(Path(__file__).parent))
    import tiling_variants

    variant, rest = job
    augment.random_transform = random_transform_unclipped if variant == "unclipped" else _clipped
    tiling_variants.one(rest)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=500)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--variant", choices=["clipped", "unclipped"], default="unclipped")
    p.add_argument("--cache", default=None, help="weights file of the fine-tuned net")
    p.add_argument("--out", default="runs/finetune_scale_range.jsonl")
    p.add_argument("--materials", nargs="*", default=[], help="Table-1 protocol materials")
    p.add_argument("--jobs", type=int, default=1)
    args = p.parse_args()
    if args.materials:
        import multiprocessing as mp

        tilings = ["512/256", "whole"]
        jobs = [(args.variant, (m, tilings, args.steps, 1024, args.seed)) for m in args.materials]
        with mp.get_context("spawn").Pool(args.jobs) as pool:
            pool.map(_table1, jobs)
        return
    torch.set_num_threads(1)
    augment.random_transform = (
        random_transform_unclipped if args.variant == "unclipped" else _clipped
    )
    scene = build_scene(args.seed)
    ex = [e for _, e in scene.exemplars]
    model, _ = load_network(None, "prior", args.seed, "cpu")
    if args.cache and Path(args.cache).exists():
        model.load_state_dict(torch.load(args.cache))
    else:
        torch.manual_seed(args.seed)
        finetune(model, ex, FinetuneConfig(iterations=args.steps, seed=args.seed))
        if args.cache:
            Path(args.cache).parent.mkdir(parents=True, exist_ok=True)
            torch.save(model.state_dict(), args.cache)
    model.eval()
    encoded = log_encode(scene.photo)
    inferences = {
        "whole image": lambda: predict_whole(model.predict, encoded),
        "tiles 512/256": lambda: predict_tiled(model.predict, encoded, 512, 256),
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    for name, infer in inferences.items():
        with torch.no_grad():
            metrics = all_metrics(infer(), scene.truth)
        row = {"steps": args.steps, "variant": args.variant, "inference": name}
        row |= {k: round(v, 5) for k, v in metrics.items()}
        print(json.dumps(row), flush=True)
        with out.open("a") as f:
            f.write(json.dumps(row) + "\n")


if __name__ == "__main__":
    main()
