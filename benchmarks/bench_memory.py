"""Peak memory of ``swatch transfer --iterations 0`` for 1K, 2K, 4K and 8K photos.

Tiled inference keeps one tile batch of network activations at a time, so memory should be
flat in the photo size apart from the output-sized buffers (photo, accumulators, maps, files).
Each size runs the real CLI in its own subprocess, reaped with ``wait4`` so the peak RSS is that
run's alone. The script fits ``peak RSS = fixed + bytes/pixel × pixels`` over the sizes: the
fixed part (interpreter, torch, the network, one tile's activations) must not grow, and the
per-pixel slope is the output buffers; the residual column shows how well that model holds.
``--presets compact paper`` measures both networks side by side in one run (their fixed parts
differ, the per-pixel slope must not).

Run::

    python benchmarks/bench_memory.py                         # 1K 2K 4K 8K, compact
    python benchmarks/bench_memory.py --presets compact paper
    python benchmarks/bench_memory.py --quick                 # seconds: 256 and 512 px, tiny net

Photos are square, made by mirror-tiling one rendered procedural 1024² photo (cheap at 8K);
above 4096² the tiler's accumulators are memory-mapped (``swatch.tiling.MEMMAP_PIXELS``) and
their resident pages count in RSS too. Untrained nets of each preset are used: memory does not
depend on the weights' values.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np
from bench_net import (
    format_facts,
    machine_facts,
    quick_defaults,
    run_measured,
    separator,
    thread_env,
    write_json,
)
from bench_transfer import make_scene, run_transfer_cli


def mirror_tile(tile: np.ndarray, side: int) -> np.ndarray:
    """A side×side image from reflected copies of ``tile`` (no seams, any size)."""
    reps = -(-side // tile.shape[0])
    row = np.concatenate([tile if i % 2 == 0 else tile[:, ::-1] for i in range(reps)], 1)
    big = np.concatenate([row if i % 2 == 0 else row[::-1] for i in range(reps)], 0)
    return np.ascontiguousarray(big[:side, :side])


def write_photo(base: Path, side: int, out: Path) -> Path:
    from PIL import Image

    with Image.open(base) as im:
        tile = np.asarray(im.convert("RGB"))
    # compress_level 1: an 8K PNG at the default level takes longer than the run it feeds.
    Image.fromarray(mirror_tile(tile, side)).save(out, compress_level=1)
    return out


def fit(pixels: list[float], rss: list[float]) -> tuple[float, float] | None:
    """Least-squares ``rss = a + b · pixels``; None with fewer than two sizes."""
    if len(pixels) < 2:
        return None
    b, a = np.polyfit(np.asarray(pixels, float), np.asarray(rss, float), 1)
    return float(a), float(b)


def available_mb() -> float | None:
    """MemAvailable from /proc/meminfo (Linux), in MB."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return None


def _guard(rows: list[dict], preset: str, side: int) -> dict | None:
    """A skipped row when the fit so far predicts more than 90% of the free memory for ``side``
    (an OOM kill could take other jobs down with it); None to run it."""
    done = [r for r in rows if r["preset"] == preset and "peak_rss_mb" in r]
    f = fit([r["pixels"] for r in done], [r["peak_rss_mb"] for r in done])
    free = available_mb()
    if f is None or free is None:
        return None
    predicted = f[0] + f[1] * side * side
    if predicted <= 0.9 * free:
        return None
    return {
        "preset": preset,
        "side": side,
        "pixels": side * side,
        "error": f"skipped: predicted {predicted / 1024:.1f} GB > 90% of "
        f"the {free / 1024:.1f} GB available (--no-memory-guard to run)",
    }


def _table_row(r: dict, f: tuple[float, float] | None, baseline_mb: float) -> str:
    """One Markdown row; adds the row's figures above the fit to ``r`` (for the JSON file)."""
    label = f"{r['side']}²"
    if "error" in r:
        return f"| {r['preset']} | {label} | {r['pixels'] / 1e6:.1f} | failed: {r['error']} |"
    above = (r["peak_rss_mb"] - f[0]) * 2**20 / r["pixels"] if f is not None else None
    resid = r["peak_rss_mb"] - (f[0] + f[1] * r["pixels"]) if f is not None else None
    r |= {"bytes_per_px_above_fixed": above, "fit_residual_mb": resid}
    return (
        f"| {r['preset']} | {label} | {r['pixels'] / 1e6:.1f} | {r['peak_rss_mb']:.0f} "
        f"| {r['peak_rss_mb'] - baseline_mb:.0f} "
        f"| {'—' if above is None else f'{above:.0f}'} "
        f"| {'—' if resid is None else f'{resid:+.0f}'} | {r['process_s']:.1f} |"
    )


def _print_fits(fits: dict, presets: list[str]) -> None:
    print("\nfit peak RSS = fixed + slope × pixels:")
    for preset, f in fits.items():
        if f is not None:
            print(f"- {preset}: fixed {f[0]:.0f} MB, slope {f[1] * 2**20:.1f} bytes/pixel")
    done = [pr for pr in presets if fits.get(pr) is not None]
    if len(done) > 1:
        a, b = fits[done[0]], fits[done[-1]]
        print(
            f"- side by side: {done[-1]}/{done[0]} fixed part {b[0] / a[0]:.2f}×, "
            f"slope {b[1] / a[1]:.2f}×"
        )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", type=int, nargs="+", default=[1024, 2048, 4096, 8192])
    p.add_argument("--presets", nargs="+", default=["compact"])
    p.add_argument("--tile-batch", type=int, default=1)
    p.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    p.add_argument("--timeout", type=float, default=7200, help="seconds per run")
    p.add_argument("--keep", type=Path, help="keep photos and results in this folder")
    p.add_argument("--json", help="also write the results to this JSON file")
    p.add_argument("--quick", action="store_true", help="smoke run: 256 and 512 px, tiny net")
    p.add_argument(
        "--no-memory-guard",
        action="store_true",
        help="run every size even when the fit so far predicts more than 90%% of free memory",
    )
    args = p.parse_args()
    base_side = 1024
    if args.quick:
        quick_defaults(args, sizes=[256, 512], presets=["tiny", "compact"])
        base_side = 256
    import torch

    from swatch.net.unet import PRESETS, SvbrdfUNet
    from swatch.net.weights import save_weights

    facts = machine_facts(args.threads or None)
    env = thread_env(args.threads or None)
    root = Path(tempfile.mkdtemp(prefix="swatch-bench-memory-")) if not args.keep else args.keep
    root.mkdir(parents=True, exist_ok=True)
    try:
        print(format_facts(facts))
        print(f"command: {' '.join([Path(sys.executable).name, *sys.argv])}")
        print(
            f"swatch transfer --iterations 0 --tile-batch {args.tile_batch} (tile 512, overlap "
            "256); peak RSS of each CLI process from wait4\n"
        )
        base, exemplars = make_scene(root, base_side, base_side)
        idle = run_measured([sys.executable, "-c", "import swatch.cli"], env, 600)
        print(f"baseline: `python -c 'import swatch.cli'` peaks at {idle['peak_rss_mb']:.0f} MB\n")
        header = (
            "| preset | photo | MP | peak RSS MB | RSS − baseline MB | bytes/px above fixed "
            "| fit residual MB | process s |"
        )
        rows = []
        photos: dict[int, Path] = {}  # written on first use: a skipped 8K costs nothing
        for preset in args.presets:
            torch.manual_seed(0)
            weights = save_weights(SvbrdfUNet(PRESETS[preset]), root / f"{preset}.safetensors")
            for side in args.sizes:
                skip = None if args.no_memory_guard else _guard(rows, preset, side)
                if skip is not None:
                    rows.append(skip)
                    continue
                out = root / f"out_{preset}_{side}"
                if side not in photos:
                    photos[side] = write_photo(base, side, root / f"photo_{side}.png")
                extra = ["--iterations", "0", "--tile-batch", str(args.tile_batch)]
                r = run_transfer_cli(
                    photos[side], exemplars, out, weights, extra, env, args.timeout
                )
                row = {"preset": preset, "side": side, "pixels": side * side}
                if "error" in r:
                    row["error"] = r["error"]
                else:
                    row |= {"peak_rss_mb": r["peak_rss_mb"], "process_s": r["wall_s"]}
                rows.append(row)
                shutil.rmtree(out, ignore_errors=True)  # the 8K maps are large

        fits = {}
        for preset in args.presets:
            ok = [r for r in rows if r["preset"] == preset and "peak_rss_mb" in r]
            fits[preset] = fit([r["pixels"] for r in ok], [r["peak_rss_mb"] for r in ok])
        print(header)
        print(separator(header))
        for r in rows:
            print(_table_row(r, fits[r["preset"]], idle["peak_rss_mb"]))
        _print_fits(fits, args.presets)
        write_json(
            args.json,
            {
                "facts": facts,
                "argv": sys.argv,
                "baseline_mb": idle["peak_rss_mb"],
                "fits": fits,
                "rows": rows,
            },
        )
    finally:
        if not args.keep:
            shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
