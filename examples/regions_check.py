"""Regions end to end on scenes whose truth is known (docs/results.md, "Regions").

``scene``: the two-material wall of :func:`swatch.demo.build_regions_scene` (one colour, two
reflectances) is written as a photo, two exemplar folders and ``regions.png`` (the true
layout in the regions palette); ``swatch transfer --method M`` (``patch``, the default, or
``net``) runs on it without and with ``--regions``; the per-region roughness and specular RMSE against the truth are printed next
to each exemplar's own spread (standard deviation of its map), with the timings.

``assignment``: on the bundled demo wall (three materials, truth known) each method's
``assignment`` is scored against the true layout, for each way of deciding it: the nearest
exemplar by the result's map statistics (``experiments/region_assignment.py``), a vote of the
exemplar the colour lookup copied from (what swatch writes for the network), and for ``patch``
a vote of the exemplar its matches came from.

    python examples/regions_check.py scene -o out/regions --json report.json
    python examples/regions_check.py scene -o out/regions_net --method net --iterations 150
    python examples/regions_check.py assignment --iterations 100
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch
from experiments.region_assignment import assign, combined_assignment, map_shares

from swatch.cli import main as swatch_main
from swatch.color import linear_to_srgb
from swatch.demo import build_regions_scene, build_scene
from swatch.materials import save_material
from swatch.outputs import write_image
from swatch.readers import load_material
from swatch.regions import assignment as reg
from swatch.regions.masks import PALETTE

ERODE_PX = 8  # region interiors: this far from the boundary (feathering reaches ≈ 6 px at 384)


def _interior(mask: torch.Tensor, px: int) -> torch.Tensor:
    """Pixels of a 0/1 mask ``[1, 1, H, W]`` at least ``px`` from its boundary."""
    inv = 1 - mask
    grown = torch.nn.functional.max_pool2d(inv, 2 * px + 1, stride=1, padding=px)
    return (grown < 0.5)[0, 0]


def _rmse(a: torch.Tensor, b: torch.Tensor, where: torch.Tensor) -> float:
    d = (a.mean(1) - b.mean(1))[0][where]
    return float(d.pow(2).mean().sqrt())


def _labels(path: Path) -> torch.Tensor:
    """``[1, H, W]`` exemplar index (0-based) of each pixel of an assignment.png."""
    from PIL import Image

    rgb = torch.from_numpy(np.asarray(Image.open(path).convert("RGB"))).float()
    d = torch.cdist(rgb.reshape(-1, 3), torch.tensor(PALETTE, dtype=torch.float32))
    return d.argmin(1).reshape(1, *rgb.shape[:2])


def scene(
    out: Path, iterations: int, force: bool, json_path: Path | None = None, method: str = "patch"
) -> dict:
    s = build_regions_scene()
    out.mkdir(parents=True, exist_ok=True)
    write_image(linear_to_srgb(s.photo[0]), out / "photo.png", force=True)
    ex_dirs = []
    for name, e in s.exemplars:
        d = out / "exemplars" / name
        if not d.exists():
            save_material(e, d)
        ex_dirs.append(d)
    layout = s.masks.argmax(1, keepdim=True)
    write_image(
        reg.encode_assignment(layout).astype(np.float32) / 255,
        out / "regions.png",
        force=True,
    )
    regions = ["--regions", str(out / "regions.png")]
    if method == "net":
        # One fine-tune serves both: the regions run reuses the plain run's fine-tuned weights
        # (the same seed gives bit-identical weights, so this is the result a regions run with
        # its own fine-tune gives, at half the time).
        tuned = out / "finetuned.safetensors"
        runs = {
            "plain": ["--method", "net", "--iterations", str(iterations)]
            + ["--save-finetuned", str(tuned)],
            "regions": ["--method", "net", "--weights", str(tuned), "--no-finetune", *regions],
        }
    else:  # the regions constrain what each pixel may copy
        runs = {"plain": ["--method", method], "regions": ["--method", method, *regions]}
    report: dict = {"method": method, "erode_px": ERODE_PX, "runs": {}}
    if method == "net":
        report["iterations"] = iterations
    for name, extra in runs.items():
        argv = ["transfer", str(out / "photo.png")]
        for d in ex_dirs:
            argv += ["-e", str(d)]
        argv += ["-o", str(out / name), *extra]
        argv += ["--force"] if force else []
        t = time.perf_counter()
        code = swatch_main(argv)
        wall = time.perf_counter() - t
        if code != 0:
            raise SystemExit(f"swatch {' '.join(argv)} exited {code}")
        result = load_material(out / name)
        meta = json.loads((out / name / "material.json").read_text())["metadata"]
        rows = {}
        for k, (ex_name, e) in enumerate(s.exemplars):
            where = _interior(s.masks[:, k : k + 1], ERODE_PX)
            row = {}
            for m in ("roughness", "specular"):
                rmse = _rmse(getattr(result, m), getattr(s.truth, m), where)
                spread = float(getattr(e, m).mean(1).std())
                row[m] = {"rmse": rmse, "exemplar_std": spread, "ratio": rmse / spread}
                row[m]["pred_mean"] = float(getattr(result, m).mean(1)[0][where].mean())
                row[m]["truth_mean"] = float(getattr(s.truth, m).mean(1)[0][where].mean())
            rows[ex_name] = row
        assigned = _labels(out / name / "assignment.png")
        report["runs"][name] = {
            "command": "swatch " + " ".join(argv),
            "wall_s": wall,
            "timings": meta["timings"],
            "regions": rows,
            "assignment_accuracy": float((assigned == layout[:, 0]).float().mean()),
            "exemplar_area": meta["regions"]["exemplar_area"],
        }
    target = json_path or out / "report.json"
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(json.dumps(report, indent=2))
    return report


def assignment(iterations: int, methods: list[str]) -> dict:
    from swatch.methods.lookup import nearest_colour_lookup
    from swatch.pipeline import run_transfer
    from swatch.train.finetune import FinetuneConfig

    d = build_scene()
    ex = [e for _, e in d.exemplars]
    truth = d.masks.argmax(1, keepdim=True)
    found: dict = {}
    nearest_colour_lookup(d.photo, ex, info=found)
    appearance = reg.vote_assignment(found["source_exemplar"], len(ex))[0]
    out: dict = {"truth_maps": float((assign(d.truth, ex)[0] == truth).float().mean())}
    cfg = FinetuneConfig(iterations=iterations)
    for method in methods:
        kw: dict = {"method": method.split("-")[0]}
        if method == "net-pretrained":
            kw["do_finetune"] = False
        if method == "net-finetuned":
            kw["finetune"] = cfg
        t = time.perf_counter()
        r = run_transfer(d.photo, ex, exposure="none", **kw)
        maps = assign(r.svbrdf, ex)[0]
        both = combined_assignment(
            [map_shares(r.svbrdf, ex), reg.source_shares(found["source_exemplar"], len(ex))],
            tuple(truth.shape[-2:]),
        )[0]
        row = {
            "seconds": time.perf_counter() - t,
            "written": float((r.assignment == truth).float().mean()),
            "maps": float((maps == truth).float().mean()),
            "appearance": float((appearance == truth).float().mean()),
            "maps_x_appearance": float((both == truth).float().mean()),
        }
        if r.source is not None:
            vote = reg.vote_assignment(r.source, len(ex))[0]
            row["own_source"] = float((vote == truth).float().mean())
        out[method] = row
        print(method, row, flush=True)
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("what", choices=("scene", "assignment"))
    ap.add_argument("-o", "--output", type=Path, default=Path("out/regions"))
    ap.add_argument("--iterations", type=int, default=150, help="scene, --method net")
    ap.add_argument("--method", default="patch", help="scene: the transfer method")
    ap.add_argument("--force", action="store_true")
    ap.add_argument("--json", type=Path, help="scene: where the report goes (OUT/report.json)")
    ap.add_argument(
        "--methods", default="lookup,patch,net-pretrained,net-finetuned", help="assignment only"
    )
    a = ap.parse_args()
    if a.what == "scene":
        print(json.dumps(scene(a.output, a.iterations, a.force, a.json, a.method), indent=2))
    else:
        print(json.dumps(assignment(a.iterations, a.methods.split(",")), indent=2))
