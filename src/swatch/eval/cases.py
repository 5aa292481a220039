"""One material × seed of ``swatch evaluate``: build a :class:`~swatch.eval.protocol.Case`,
run each condition and score it (:mod:`swatch.eval.metrics`, plus the tile-seam ratio of the
re-render).

With convergence steps, each fine-tuned condition that has a curve (``ours``: prior init,
``random_init``: random init) is fine-tuned ONCE up to ``max(iterations, steps)`` and scored at
every step; its table row is the snapshot at ``iterations`` (bit-identical to a separate run,
see :func:`~swatch.eval.protocol.run_snapshots`).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import torch

from swatch.eval.cache import case_name, save_case
from swatch.eval.config import EvalConfig
from swatch.eval.curves import CURVE_INITS, curve_steps
from swatch.eval.metrics import all_metrics
from swatch.eval.plots import write_error_grid
from swatch.eval.protocol import (
    Case,
    Snapshot,
    make_case,
    run_condition,
    run_snapshots,
    shifted_prediction,
)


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


def _seam(pred, tile: int, overlap: int, shifted=None) -> float:
    """Seam ratio of the predicted diffuse map (the most visible one) against the same
    prediction on a half-stride-shifted grid; 1 for untiled methods (no grid, no seams)."""
    from swatch.tiling import seam_ratio

    if shifted is None:
        return 1.0
    return seam_ratio(pred.diffuse, tile, overlap, reference=shifted.diffuse)


def _score(case: Case, snap: Snapshot, cfg: EvalConfig) -> dict:
    return {
        "step": snap.step,
        **all_metrics(snap.pred, case.gt),
        "seam_ratio": _seam(snap.pred, cfg.tile, cfg.overlap, snap.shifted),
        "seconds": snap.seconds,
    }


def format_row(row: dict) -> str:
    return ", ".join(f"{k} {v:.4f}" for k, v in row.items() if k != "step")


def run_with_curve(
    case: Case, condition: str, cfg: EvalConfig, seed: int, log=None
) -> tuple[dict, object, list[dict]]:
    """One fine-tune of ``condition`` scored at every :func:`curve_steps` step.

    Returns the table row (the snapshot at ``cfg.iterations``, without ``step``), its
    prediction and the curve (one row per step).
    """
    curve: list[dict] = []
    kept: dict = {}

    def on_snapshot(snap: Snapshot) -> None:
        row = _score(case, snap, cfg)
        curve.append(row)
        if snap.step == cfg.iterations:
            kept["pred"] = snap.pred
        if log is not None:
            log(f"{case.name} {condition} step {snap.step}: " + format_row(row))

    run_snapshots(
        case, condition, curve_steps(cfg), on_snapshot, seed, cfg.weights, cfg.tile, cfg.overlap
    )
    at = next(r for r in curve if r["step"] == cfg.iterations)
    return {k: v for k, v in at.items() if k != "step"}, kept["pred"], curve


def convergence_curve(
    case: Case, cfg: EvalConfig, seed: int, init: str = "prior", **finetune_overrides
) -> list[dict]:
    """Metrics after each of ``cfg.convergence_steps`` fine-tune steps (one run).

    ``init`` is ``prior`` (the shipped net, condition ``ours``) or ``random``;
    ``finetune_overrides`` replace :class:`FinetuneConfig` settings by name or dotted path
    (e.g. ``lr`` or ``optim.lr`` for sweeps).
    """
    condition = {v: k for k, v in CURVE_INITS.items()}[init]
    rows: list[dict] = []
    run_snapshots(
        case,
        condition,
        cfg.convergence_steps,
        lambda snap: rows.append(_score(case, snap, cfg)),
        seed,
        cfg.weights,
        cfg.tile,
        cfg.overlap,
        **finetune_overrides,
    )
    return rows


def evaluate_case(
    material: str | Path,
    seed: int,
    cfg: EvalConfig,
    grid_path: Path,
    log: Callable[[str], None] | None = None,
    gt=None,
    result_path: Path | None = None,
) -> tuple[dict[str, dict], dict[str, list[dict]]]:
    """Every condition of one material × seed; writes its error grid to ``grid_path``.

    Args:
        material: ground-truth material folder.
        seed: crop positions, photo light and fine-tuning seed.
        cfg: the protocol (``cfg.seeds`` and ``cfg.jobs`` are not used here).
        grid_path: PNG to write the GT | conditions grid to (replaced if present).
        log: called with one progress line per condition (and per curve step).
        gt: the material already loaded from ``material`` (read once for all its seeds).
        result_path: where to keep the finished case's rows and curves (JSON), so that an
            interrupted evaluation can resume; written last.

    Returns:
        ``({condition: metrics}, {init: curve rows})``; curves only for the conditions of
        :data:`CURVE_INITS`, and only with ``cfg.convergence``.
    """
    from swatch.readers import load_material

    gt = load_material(material) if gt is None else gt
    name = case_name(material, seed)
    case = make_case(name, gt, cfg.photo_size, cfg.exemplar_size, cfg.k, seed, cfg.lighting)
    if cfg.exemplar_source == "capture":
        case = Case(case.name, case.gt, case.photo, _capture_exemplars(case, cfg, seed))
    rows: dict[str, dict] = {}
    preds: dict = {}
    curves: dict[str, list[dict]] = {}
    for cond in cfg.conditions:
        if cfg.convergence and cond in CURVE_INITS:
            # One fine-tune gives the row (at `iterations`) and the whole curve.
            rows[cond], pred, curves[CURVE_INITS[cond]] = run_with_curve(case, cond, cfg, seed, log)
        else:
            pred, seconds, result = run_condition(
                case, cond, cfg.iterations, seed, cfg.weights, cfg.tile, cfg.overlap
            )
            shifted = shifted_prediction(result, cfg.tile, cfg.overlap)
            rows[cond] = {
                **all_metrics(pred, case.gt),
                "seam_ratio": _seam(pred, cfg.tile, cfg.overlap, shifted),
                "seconds": seconds,
            }
        preds[cond] = pred
        if log is not None:
            log(f"{name} {cond}: " + format_row(rows[cond]))
    # Written now rather than with the report: no full-size prediction outlives its material,
    # and a worker process hands back only numbers.
    write_error_grid(case, preds, grid_path)
    if result_path is not None:
        save_case(result_path, rows, curves)
    return rows, curves
