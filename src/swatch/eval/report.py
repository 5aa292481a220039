"""``swatch evaluate``: the Table 1 protocol as one command, with a report folder.

For every ground-truth material: build a :class:`~swatch.eval.protocol.Case`, run each
condition, score it (:mod:`swatch.eval.metrics`, plus the tile-seam ratio of the re-render),
and record a convergence curve of our method (RMSE after 0, 50, 100, … fine-tune steps).
Outputs ``metrics.json``, ``table.md`` (laid out like the paper's Table 1), ``convergence.png``
and one image grid per material (GT | conditions, with error heat-maps).
"""

from __future__ import annotations

import copy
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch

from swatch.eval.metrics import MAP_KEYS, all_metrics, map_rmse, rerender_metrics
from swatch.eval.protocol import CONDITIONS, Case, make_case, run_condition

CONVERGENCE_STEPS = (0, 50, 100, 250, 500, 1000)
ROW_KEYS = (*MAP_KEYS, "render_rmse", "render_ssim", "seam_ratio", "seconds")
ROW_NAMES = {
    "normal": "Normals",
    "diffuse": "Diffuse",
    "roughness": "Roughness",
    "specular": "Specular",
    "render_rmse": "Renderings",
    "render_ssim": "Render SSIM ↑",
    "seam_ratio": "Seam ratio (≤ 1.1)",
    "seconds": "Wall time (s)",
}


@dataclass
class EvalConfig:
    photo_size: int = 1024
    exemplar_size: int = 256
    lighting: str = "ambient"  # ambient | mixed
    exemplar_source: str = "gt"  # gt | capture
    k: int = 1
    iterations: int = 400
    seeds: list[int] = field(default_factory=lambda: [0])
    conditions: list[str] = field(default_factory=lambda: list(CONDITIONS))
    convergence: bool = True
    convergence_steps: list[int] = field(default_factory=lambda: list(CONVERGENCE_STEPS))
    tile: int = 512
    overlap: int = 256
    weights: str | None = None
    flash_weights: str | None = None


def _capture_exemplars(case: Case, cfg: EvalConfig, seed: int) -> list:
    """The paper's "Ours w/ D18 exemplar": run capture on a simulated flash photo of each crop."""
    from swatch.capture import capture
    from swatch.render.scenes import render_flash_input

    out = []
    g = torch.Generator().manual_seed(seed + 777)
    for e in case.exemplars:
        crop = e.resize(256, 256) if (e.height, e.width) != (256, 256) else e
        with torch.no_grad():
            photo = render_flash_input(crop, g)
        out.append(capture(photo, weights=cfg.flash_weights).svbrdf)
    return out


def _seam(pred, tile: int, overlap: int) -> float:
    """Seam ratio of the predicted diffuse map (the most visible one); 1 for a constant map."""
    from swatch.tiling import seam_ratio

    return seam_ratio(pred.diffuse, tile, overlap)


def convergence_curve(
    case: Case, cfg: EvalConfig, seed: int, init: str = "prior", **finetune_overrides
) -> list[dict]:
    """Our method's metrics after each of ``convergence_steps`` fine-tune steps (one run).

    ``init`` is ``prior`` (the shipped net) or ``random``; ``finetune_overrides`` replace
    :class:`FinetuneConfig` fields (e.g. ``lr`` for sweeps).
    """
    from swatch.images import log_encode
    from swatch.pipeline import load_network
    from swatch.tiling import predict_tiled
    from swatch.train.finetune import FinetuneConfig, finetune

    steps = sorted(s for s in cfg.convergence_steps if s <= max(cfg.convergence_steps))
    model, _ = load_network(cfg.weights, init, seed, "cpu")
    encoded = log_encode(case.photo)
    rows = []

    def score(step: int, net) -> None:
        pred = predict_tiled(net.predict, encoded, cfg.tile, cfg.overlap)
        rows.append({"step": step, **map_rmse(pred, case.gt), **rerender_metrics(pred, case.gt)})

    score(0, model.eval())
    if max(steps) > 0:
        ft = FinetuneConfig(iterations=max(steps), seed=seed, **finetune_overrides)
        finetune(
            model,
            case.exemplars,
            ft,
            checkpoints=tuple(s for s in steps if s > 0),
            on_checkpoint=score,
        )
    return rows


def _error_grid(case: Case, preds: dict, path: Path) -> None:
    """GT and each condition (render under the first novel light) with |error| heat-maps."""
    from swatch.eval.metrics import novel_renders
    from swatch.images import save_image

    gt = novel_renders(case.gt, 256)[0]
    tiles = [torch.cat([gt, torch.zeros_like(gt)], 1)]
    for pred in preds.values():
        r = novel_renders(pred, 256)[0]
        err = (r - gt).abs().mean(0, keepdim=True).clamp(0, 0.25) * 4
        heat = torch.cat([err, 1 - (2 * err - 1).abs(), 1 - err], 0)  # red = large error
        tiles.append(torch.cat([r, heat], 1))
    save_image(torch.cat(tiles, 2), path, force=True)


def plot_convergence(curves: dict[str, list[dict]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    keys = (*MAP_KEYS, "render_rmse")
    for k in keys:
        steps = sorted({r["step"] for rows in curves.values() for r in rows})
        means = [
            sum(r[k] for rows in curves.values() for r in rows if r["step"] == s) / len(curves)
            for s in steps
        ]
        x = [max(s, 1) for s in steps]  # log axis: step 0 is drawn at 1
        (ax[0] if k != "render_rmse" else ax[1]).plot(x, means, marker="o", label=k)
    for a, title in zip(ax, ("map RMSE", "re-rendering RMSE"), strict=True):
        a.set_xscale("log")
        a.set_xlabel("fine-tune steps (0 drawn at 1)")
        a.set_title(title)
        a.grid(alpha=0.3)
        a.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def markdown_table(summary: dict[str, dict[str, float]], conditions: list[str]) -> str:
    head = "| | " + " | ".join(conditions) + " |"
    lines = [head, "|---|" + "---|" * len(conditions)]
    for k in ROW_KEYS:
        vals = [summary.get(c, {}).get(k) for c in conditions]
        if all(v is None for v in vals):
            continue
        best = None
        numeric = [v for v in vals if v is not None]
        if k in MAP_KEYS or k == "render_rmse":
            best = min(numeric)
        elif k == "render_ssim":
            best = max(numeric)
        cells = []
        for v in vals:
            if v is None:
                cells.append("")
            else:
                s = f"{v:.1f}" if k == "seconds" else f"{v:.4f}"
                cells.append(f"**{s}**" if best is not None and v == best else s)
        lines.append(f"| {ROW_NAMES[k]} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def evaluate(
    materials: list[Path], output: Path, cfg: EvalConfig, force: bool = False, log=print
) -> dict:
    """Run the protocol and write the report folder (atomically); returns the metrics document."""
    from swatch.materials import load_material
    from swatch.outputs import staged_folder

    per_material: dict[str, dict] = {}
    curves: dict[str, list[dict]] = {}
    grids: dict[str, tuple[Case, dict]] = {}
    t0 = time.perf_counter()
    for path in materials:
        gt = load_material(path)
        for seed in cfg.seeds:
            name = f"{Path(path).name}_s{seed}"
            case = make_case(name, gt, cfg.photo_size, cfg.exemplar_size, cfg.k, seed, cfg.lighting)
            if cfg.exemplar_source == "capture":
                case = Case(case.name, case.gt, case.photo, _capture_exemplars(case, cfg, seed))
            rows, preds = {}, {}
            for cond in cfg.conditions:
                pred, seconds = run_condition(
                    case, cond, cfg.iterations, seed, cfg.weights, cfg.tile, cfg.overlap
                )
                rows[cond] = {
                    **all_metrics(pred, case.gt),
                    "seam_ratio": _seam(pred, cfg.tile, cfg.overlap),
                    "seconds": seconds,
                }
                preds[cond] = pred
                log(f"{name} {cond}: " + ", ".join(f"{k} {v:.4f}" for k, v in rows[cond].items()))
            per_material[name] = rows
            grids[name] = (case, preds)
            if cfg.convergence and "ours" in cfg.conditions:
                curves[name] = convergence_curve(case, cfg, seed)
    summary = {}
    for cond in cfg.conditions:
        vals = [r[cond] for r in per_material.values() if cond in r]
        summary[cond] = {k: sum(v[k] for v in vals) / len(vals) for k in vals[0]} if vals else {}
    doc = {
        "config": asdict(cfg),
        "materials": [str(p) for p in materials],
        "summary": summary,
        "per_material": per_material,
        "convergence": curves,
        "seconds": time.perf_counter() - t0,
    }
    with staged_folder(output, force) as staged:
        staged.mkdir(parents=True)
        (staged / "metrics.json").write_text(json.dumps(doc, indent=2))
        (staged / "table.md").write_text(markdown_table(summary, cfg.conditions) + "\n")
        if curves:
            plot_convergence(curves, staged / "convergence.png")
        for name, (case, preds) in grids.items():
            _error_grid(case, copy.copy(preds), staged / f"grid_{name}.png")
    return doc
