"""Regenerate docs/results.md end to end (issue 4): every table in it comes from this script.

    python examples/make_results.py [--quick] [--only quality,convergence,prior]

Runs, with the shipped weights:
1. ``swatch evaluate`` on six ``../shared/data`` materials (1024-px photos under the ambient
   scene, one 256-px ground-truth exemplar each): pretrained / ours / mean / lookup;
2. the convergence curve and the prior-vs-random-initialisation comparison on two of them;
3. the prior usefulness report on 64 procedural validation materials for both networks;
then writes docs/results.md from the produced files (docs/results/*).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"
OUT = ROOT / "docs" / "results"
QUALITY = [
    "ambientcg_via_renderer_rs/Bricks102_1K-JPG",
    "ambientcg_via_renderer_rs/Ground054_1K-JPG",
    "ambientcg_via_simonwadsack/bark",
    "ambientcg_via_simonwadsack/facade",
    "polyhaven_via_wirehouse/metal_plate_02",
    "polyhaven_via_wirehouse/rusty_metal_05",
]
CONVERGENCE = QUALITY[:2]


def run(cmd: list[str]) -> None:
    print("$", " ".join(cmd), flush=True)
    subprocess.run(cmd, check=True)


def quality(quick: bool) -> list[str]:
    cmd = [
        "swatch",
        "evaluate",
        *[str(DATA / m) for m in QUALITY],
        "-o",
        str(OUT / "quality"),
        "--photo-size",
        "512" if quick else "1024",
        "--iterations",
        "20" if quick else "400",
        "--conditions",
        "pretrained,ours,mean,lookup",
        "--convergence",
        "",
        "--force",
    ]
    run(cmd)
    return cmd


def convergence(quick: bool) -> list[str]:
    steps = "0,10,20" if quick else "0,50,100,250,500"
    cmd = [
        "swatch",
        "evaluate",
        *[str(DATA / m) for m in CONVERGENCE],
        "-o",
        str(OUT / "convergence"),
        "--photo-size",
        "512" if quick else "1024",
        "--iterations",
        "20" if quick else "100",
        "--conditions",
        "random_init,ours",
        "--convergence",
        steps,
        "--force",
    ]
    run(cmd)
    return cmd


def prior(quick: bool) -> list[list[str]]:
    cmds = []
    for scene in ("ambient", "flash"):
        cmd = [
            sys.executable,
            "-m",
            "swatch.eval.prior",
            "--weights",
            str(ROOT / "weights" / f"{scene}.safetensors"),
            "--scene",
            scene,
            "--count",
            "8" if quick else "64",
            "--json",
            str(OUT / f"prior_{scene}.json"),
        ]
        run(cmd)
        cmds.append(cmd)
    return cmds


def _table(path: Path) -> str:
    return (path / "table.md").read_text().strip() if (path / "table.md").exists() else "_not run_"


def write_markdown(cmds: dict) -> None:
    from swatch.eval.prior import markdown

    parts = [
        "# Results",
        "",
        "Produced by `python examples/make_results.py` (shipped weights, this 2-core CPU).",
    ]
    parts += [
        "Every figure below is a mean over the listed materials; lower is better except SSIM.",
        "",
    ]
    if (OUT / "quality").exists():
        doc = json.loads((OUT / "quality" / "metrics.json").read_text())
        parts += [
            "## Guided transfer against baselines (Table 1 protocol)",
            "",
            f"`{' '.join(cmds.get('quality', []))}`",
            "",
        ]
        parts += [
            f"Materials: {', '.join(Path(m).name for m in doc['materials'])}.",
            "",
            _table(OUT / "quality"),
            "",
        ]
        s = doc["summary"]
        if "ours" in s and "pretrained" in s:
            ratio = {
                k: s["pretrained"][k] / max(s["ours"][k], 1e-9) for k in ("diffuse", "roughness")
            }
            best = min(
                s.get("mean", {}).get("render_rmse", 9), s.get("lookup", {}).get("render_rmse", 9)
            )
            parts += [
                f"- fine-tuning cuts the pretrained net's diffuse RMSE {ratio['diffuse']:.2f}× and roughness RMSE "
                f"{ratio['roughness']:.2f}× (paper: 3.3× and 3.8×; quality bar: 2×);",
                f"- re-rendering RMSE: ours {s['ours']['render_rmse']:.4f} vs best non-neural baseline {best:.4f} "
                f"(ratio {best / max(s['ours']['render_rmse'], 1e-9):.2f}×; quality bar: 1.2×).",
                "",
            ]
    if (OUT / "convergence").exists():
        doc = json.loads((OUT / "convergence" / "metrics.json").read_text())
        parts += [
            "## Convergence and the value of the prior",
            "",
            f"`{' '.join(cmds.get('convergence', []))}`",
            "",
        ]
        parts += ["RMSE after N fine-tune steps (mean over materials):", ""]
        keys = ("normal", "diffuse", "roughness", "specular", "render_rmse")
        parts += ["| steps | " + " | ".join(keys) + " |", "|---|" + "---|" * len(keys)]
        curves = doc["convergence"]
        steps = sorted({r["step"] for rows in curves.values() for r in rows})
        for st in steps:
            vals = [
                [r[k] for rows in curves.values() for r in rows if r["step"] == st] for k in keys
            ]
            parts.append(f"| {st} | " + " | ".join(f"{sum(v) / len(v):.4f}" for v in vals) + " |")
        parts += [
            "",
            "![convergence](results/convergence/convergence.png)",
            "",
            "Prior vs random initialisation at the same step count:",
            "",
            _table(OUT / "convergence"),
            "",
        ]
    for scene in ("ambient", "flash"):
        p = OUT / f"prior_{scene}.json"
        if p.exists():
            parts += [
                f"## The {scene} prior against trivial predictors",
                "",
                f"`{' '.join(c for c in cmds.get('prior_' + scene, []))}`",
                "",
            ]
            parts += [markdown(json.loads(p.read_text())), ""]
    (ROOT / "docs" / "results.md").write_text("\n".join(parts) + "\n")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--only", default="quality,convergence,prior")
    args = ap.parse_args()
    OUT.mkdir(parents=True, exist_ok=True)
    cmds_path = OUT / "commands.json"
    cmds = json.loads(cmds_path.read_text()) if cmds_path.exists() else {}
    parts = args.only.split(",")
    if "quality" in parts:
        cmds["quality"] = quality(args.quick)
    if "convergence" in parts:
        cmds["convergence"] = convergence(args.quick)
    if "prior" in parts:
        for scene, cmd in zip(("ambient", "flash"), prior(args.quick), strict=True):
            cmds[f"prior_{scene}"] = cmd
    cmds_path.write_text(json.dumps(cmds, indent=2))
    write_markdown(cmds)
    print("wrote", ROOT / "docs" / "results.md")


if __name__ == "__main__":
    main()
