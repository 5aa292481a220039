"""A default ``swatch transfer`` of photos of 1 to 268 megapixels: wall time end to end
(start-up, reading, the method, writing the maps and previews), megapixels per second and peak
RSS; with ``--method net``, fine-tune and inference time and tiles per second.

The photo is a procedural wall (:func:`swatch.synth.procedural.generate`) rendered under the
ambient input scene (:func:`swatch.render.render_input`) and saved as an 8-bit sRGB PNG (4:3);
two 512² crops of the same material are the exemplars. Each row runs the real CLI in a
subprocess with its default options and reads the timings it records in ``material.json``; the
child's peak RSS comes from ``wait4``. The default method (patch) gets one row per size, with
its stages; ``--method net`` runs 500 iterations, tile 512, overlap 256, tile batch 1, plus rows
with ``--iterations 0`` that time inference alone for each ``--tile-batch``.

Photos above :data:`STRIP_MP` megapixels are written as uncompressed TIFFs strip by strip
from one rendered 1024² tile of the same wall (mirrored, so no seams), so the benchmark itself
never holds a large photo; ``--no-finetune`` times inference alone (one row per size) and
``--plot PNG`` draws time and peak RSS against pixels.

Run::

    python benchmarks/bench_transfer.py                        # 1 and 4 MP, default method
    python benchmarks/bench_transfer.py --megapixels 1 16 64 268 --plot docs/img/bench_scaling.png
    python benchmarks/bench_transfer.py --quick                # seconds: 0.08 MP
    python benchmarks/bench_transfer.py --method net --megapixels 1 --tile-batches 1 2 4

With ``--method net`` and without ``--weights`` the shipped ``weights/ambient.safetensors`` is used, or — when it is not
there yet — a freshly initialised net of ``--preset`` (same architecture, same speed).
The loss runs as ``swatch transfer`` runs it: its renders compiled, the rest eager
(``benchmarks/bench_finetune.py --compile both`` times the whole loss compiled).
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
import tempfile
from pathlib import Path

from bench_net import (
    format_facts,
    machine_facts,
    quick_defaults,
    run_measured,
    separator,
    thread_env,
    write_json,
)

from swatch.defaults import DEFAULT_ITERATIONS

REPO = Path(__file__).resolve().parents[1]


def photo_shape(megapixels: float) -> tuple[int, int]:
    """(height, width) of a 4:3 photo with about ``megapixels`` million pixels."""
    width = round(math.sqrt(megapixels * 1e6 * 4 / 3))
    return round(width * 3 / 4), width


def make_scene(root: Path, height: int, width: int, seed: int = 0) -> tuple[Path, list[Path]]:
    """Write ``photo.png`` (h×w) and two exemplar folders cut from the same material."""
    import torch

    from swatch.color import linear_to_srgb
    from swatch.materials import save_material
    from swatch.outputs import write_image
    from swatch.render import render_input
    from swatch.synth.procedural import generate

    material = generate(seed, (height, width))
    with torch.no_grad():
        photo = render_input(material, torch.Generator().manual_seed(seed))
    photo_path = write_image(linear_to_srgb(photo[0]), root / f"photo_{width}x{height}.png")
    side = min(512, height, width)
    exemplars = []
    for i, (top, left) in enumerate([(0, 0), (height - side, width - side)]):
        crop = material.crop(top, left, side, side).clone()
        exemplars.append(save_material(crop, root / f"exemplar_{width}x{height}_{i}"))
    return photo_path, exemplars


STRIP_MP = 4.5


def make_large_scene(root: Path, height: int, width: int, seed: int = 0):
    """:func:`make_scene` for large photos: a 1024² rendered tile, mirrored into an
    uncompressed RGB TIFF of ``height × width`` written one band of rows at a time."""
    import numpy as np
    import tifffile
    from PIL import Image

    # One 1024² scene serves every large size (made once, so two large sizes in a run share it).
    tile_path = root / "photo_1024x1024.png"
    if tile_path.exists():
        tile_photo = tile_path
        exemplars = [root / f"exemplar_1024x1024_{i}" for i in range(2)]
    else:
        tile_photo, exemplars = make_scene(root, 1024, 1024, seed)
    with Image.open(tile_photo) as im:
        tile = np.asarray(im.convert("RGB"))
    path = root / f"photo_{width}x{height}.tif"
    out = tifffile.memmap(path, shape=(height, width, 3), dtype=np.uint8, photometric="rgb")
    reps = -(-width // 1024)
    row = np.concatenate([tile if i % 2 == 0 else tile[:, ::-1] for i in range(reps)], 1)
    row = row[:, :width]
    for y in range(0, height, 1024):
        band = row if (y // 1024) % 2 == 0 else row[::-1]
        out[y : y + 1024] = band[: height - y]
        out.flush()
    del out
    return path, exemplars


def default_weights(root: Path, preset: str) -> tuple[Path, str]:
    shipped = REPO / "weights" / "ambient.safetensors"
    if shipped.exists() and preset == "compact":
        return shipped, f"shipped {shipped.relative_to(REPO)}"
    import torch

    from swatch.net.unet import PRESETS, SvbrdfUNet
    from swatch.net.weights import save_weights

    torch.manual_seed(0)
    path = save_weights(SvbrdfUNet(PRESETS[preset]), root / f"{preset}_untrained.safetensors")
    return path, f"freshly initialised {preset} net (shipped weights absent or another preset)"


def run_transfer_cli(
    photo: Path,
    exemplars: list[Path],
    out: Path,
    weights: Path | None,
    extra: list[str],
    env,
    timeout,
) -> dict:
    cmd = [sys.executable, "-m", "swatch", "transfer", str(photo), "-o", str(out)]
    for e in exemplars:
        cmd += ["-e", str(e)]
    cmd += (["--weights", str(weights)] if weights is not None else []) + ["--force", *extra]
    res = run_measured(cmd, env, timeout)
    if res["returncode"] != 0:
        tail = (res["stderr"].strip().splitlines() or ["?"])[-1]
        return {"error": f"exit {res['returncode']}: {tail[:200]}", **res}
    meta = json.loads((out / "material.json").read_text())["metadata"]
    return {
        **res,
        "method": meta.get("method"),
        "stage_s": (meta.get("patch") or {}).get("stage_s"),
        "timings": meta["timings"],
        "preset": meta.get("preset"),
        "runtime": meta.get("runtime", "torch"),
        "streamed": meta.get("streamed", False),
    }


def plot(rows: list[dict], path: Path, facts: dict) -> None:
    """Process wall time and peak RSS against megapixels (log–log), one line per iteration count."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in rows if "error" not in r]
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.6))
    for it in sorted({r.get("iterations", -1) for r in ok}):
        sel = sorted((r for r in ok if r.get("iterations", -1) == it), key=lambda r: r["mp"])
        mp = [r["mp"] for r in sel]
        label = f"{it} iterations" if it >= 0 else sel[0]["method"]
        a.plot(mp, [r["process_s"] for r in sel], "o-", label=label)
        b.plot(mp, [r["peak_rss_mb"] / 1024 for r in sel], "o-", label=label)
    if any(r.get("iterations", -1) < 0 for r in ok):
        top = max(r["mp"] for r in ok)
        a.plot([1, top], [1, top], color="grey", ls=":", lw=1, label="1 MP/s")
    for ax, label in ((a, "process wall s"), (b, "peak RSS GiB")):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("photo megapixels")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
    b.axhline(4, color="grey", ls="--", lw=1)
    a.legend()
    fig.suptitle(
        f"swatch transfer, {facts.get('cpu', '?')}, {facts.get('torch_threads', '?')} threads, "
        f"load {facts.get('load_avg_1m', '?')} at start",
        fontsize=9,
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    print(f"plot: {path}")


STAGES = (
    "fit_light_s",
    "library_s",
    "index_s",
    "shrinkage_s",
    "features_s",
    "search_s",
    "start_s",
    "propagate_s",
    "vote_s",
)


def run_default(args) -> None:
    """One default ``swatch transfer`` per size: wall time end to end, MP/s, stages, peak RSS."""
    env = thread_env(args.threads or None)
    facts = machine_facts(args.threads or None)
    root = Path(tempfile.mkdtemp(prefix="swatch-bench-transfer-")) if not args.keep else args.keep
    root.mkdir(parents=True, exist_ok=True)
    try:
        print(format_facts(facts))
        print(f"command: {' '.join([Path(sys.executable).name, *sys.argv])}")
        print("swatch transfer PHOTO -e EX1 -e EX2 -o OUT (default options); process wall clock\n")
        header = (
            "| photo | MP | method | streamed | process s | MP/s | load s | method s "
            "| stages s (fit, library, index, shrinkage, features, search, start, propagate, vote) "
            "| peak RSS MB |"
        )
        print(header)
        print(separator(header))
        rows = []
        for mp in args.megapixels:
            h, w = photo_shape(mp)
            scene = make_large_scene if mp > STRIP_MP else make_scene
            photo, exemplars = scene(root, h, w)
            out = root / f"out_{w}x{h}"
            r = run_transfer_cli(photo, exemplars, out, None, [], env, args.timeout)
            row = {"width": w, "height": h, "mp": h * w / 1e6}
            if "error" in r:
                rows.append({**row, "error": r["error"]})
                print(f"| {w}×{h} | {row['mp']:.2f} | failed: {r['error']} |")
                continue
            t = r["timings"]
            stages = r.get("stage_s") or {}
            row |= {
                "method": r["method"],
                "streamed": r.get("streamed", False),
                "process_s": r["wall_s"],
                "mp_per_s": row["mp"] / r["wall_s"],
                "timings": t,
                "stage_s": stages,
                "peak_rss_mb": r["peak_rss_mb"],
                "cpu_s": r.get("cpu_s"),
            }
            rows.append(row)
            method_s = t.get("patch_s", t.get("inference_s", 0.0))
            stage_text = ", ".join(f"{stages.get(k, 0.0):.1f}" for k in STAGES)
            print(
                f"| {w}×{h} | {row['mp']:.2f} | {row['method']} | {row['streamed']} "
                f"| {row['process_s']:.1f} | {row['mp_per_s']:.2f} | {t.get('load_s', 0):.1f} "
                f"| {method_s:.1f} | {stage_text} | {row['peak_rss_mb']:.0f} |"
            )
            shutil.rmtree(out, ignore_errors=True)
        write_json(args.json, {"facts": facts, "argv": sys.argv, "rows": rows})
        if args.plot:
            plot(rows, args.plot, facts)
    finally:
        if not args.keep:
            shutil.rmtree(root, ignore_errors=True)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--megapixels", type=float, nargs="+", default=[1.0, 4.0])
    p.add_argument(
        "--method",
        choices=("default", "net"),
        default="default",
        help="default: swatch transfer as typed (patch); net: the fine-tuned network",
    )
    p.add_argument(
        "--iterations",
        type=int,
        default=DEFAULT_ITERATIONS,
        help=f"transfer's default is {DEFAULT_ITERATIONS}",
    )
    p.add_argument("--tile-batches", type=int, nargs="+", default=[1, 4], help="inference rows")
    p.add_argument("--weights", type=Path, help="default: shipped ambient prior (see above)")
    p.add_argument("--preset", default="compact", help="net to initialise without --weights")
    p.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    p.add_argument("--timeout", type=float, default=7200, help="seconds per run")
    p.add_argument("--keep", type=Path, help="keep photos and results in this folder")
    p.add_argument("--json", help="also write the results to this JSON file")
    p.add_argument("--quick", action="store_true", help="smoke run: 0.08 MP, 2 iterations")
    p.add_argument(
        "--no-finetune", action="store_true", help="inference only: one --iterations 0 row per size"
    )
    p.add_argument("--plot", type=Path, help="draw time and peak RSS against pixels to this PNG")
    p.add_argument("--runtime", help="pass --runtime to swatch transfer (default: its own)")
    args = p.parse_args()
    if args.quick:
        quick_defaults(args, megapixels=[0.08], iterations=2, tile_batches=[1, 2])
    from swatch.tiling import plan_grid

    if args.method == "default":
        return run_default(args)
    env = thread_env(args.threads or None)
    facts = machine_facts(args.threads or None)
    root = Path(tempfile.mkdtemp(prefix="swatch-bench-transfer-")) if not args.keep else args.keep
    root.mkdir(parents=True, exist_ok=True)
    try:
        if args.weights is not None:
            weights, wnote = args.weights, str(args.weights)
        else:
            weights, wnote = default_weights(root, args.preset)
        print(format_facts(facts))
        print(f"command: {' '.join([Path(sys.executable).name, *sys.argv])}")
        print(
            f"weights: {wnote}; loss renders compiled (the default); "
            "tile 512, overlap 256; times from material.json, wall clock\n"
        )
        header = (
            "| photo | MP | iterations | tile batch | tiles | fine-tune s | s/step | inference s "
            "| MP/s | tiles/s | total s | process s | peak RSS MB |"
        )
        print(header)
        print(separator(header))
        rows = []
        for mp in args.megapixels:
            h, w = photo_shape(mp)
            scene = make_large_scene if mp > STRIP_MP else make_scene
            photo, exemplars = scene(root, h, w)
            tiles = plan_grid(h, w, 512, 256).count
            runs = [(args.iterations, 1)] + [(0, b) for b in args.tile_batches]
            if args.no_finetune:
                runs = [(0, args.tile_batches[0])]
            for iterations, batch in runs:
                out = root / f"out_{w}x{h}_it{iterations}_b{batch}"
                extra = ["--iterations", str(iterations), "--tile-batch", str(batch)]
                extra += ["--runtime", args.runtime] if args.runtime else []
                r = run_transfer_cli(photo, exemplars, out, weights, extra, env, args.timeout)
                row = {"width": w, "height": h, "mp": h * w / 1e6, "iterations": iterations}
                row |= {"tile_batch": batch, "tiles": tiles}
                if "error" in r:
                    rows.append({**row, "error": r["error"]})
                    print(
                        f"| {w}×{h} | {h * w / 1e6:.2f} | {iterations} | {batch} | {tiles} "
                        f"| failed: {r['error']} |"
                    )
                    continue
                t = r["timings"]
                ft = t.get("finetune_s", 0.0)
                inf = t["inference_s"]
                row |= {
                    "finetune_s": ft,
                    "step_s": ft / iterations if iterations else None,
                    "inference_s": inf,
                    "inference_mp_per_s": h * w / 1e6 / inf,
                    "tiles_per_s": tiles / inf,
                    "total_s": t["total_s"],
                    "process_s": r["wall_s"],
                    "peak_rss_mb": r["peak_rss_mb"],
                    "cpu_s": r.get("cpu_s"),
                    "preset": r.get("preset"),
                    "runtime": r.get("runtime"),
                    "streamed": r.get("streamed", False),
                }
                rows.append(row)
                step = f"{row['step_s']:.3f}" if iterations else "—"
                print(
                    f"| {w}×{h} | {row['mp']:.2f} | {iterations} | {batch} | {tiles} | {ft:.1f} "
                    f"| {step} | {inf:.1f} | {row['inference_mp_per_s']:.3f} "
                    f"| {row['tiles_per_s']:.2f} | {row['total_s']:.1f} | {row['process_s']:.1f} "
                    f"| {row['peak_rss_mb']:.0f} |"
                )
        write_json(
            args.json,
            {
                "facts": facts,
                "argv": sys.argv,
                "weights": wnote,
                "compile_loss": False,  # swatch transfer compiles the renders only
                "compile_render": True,
                "rows": rows,
            },
        )
        if args.plot:
            plot(rows, args.plot, facts)
    finally:
        if not args.keep:
            shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
