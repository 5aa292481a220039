"""Convergence curves: which conditions get one, the steps they record, and their layout in
``metrics.json`` (``{material: {init: [{"step": s, metric: value, ...}, ...]}}``)."""

from __future__ import annotations

from swatch.eval.config import EvalConfig
from swatch.eval.metrics import MAP_KEYS

# Fine-tuned conditions that get a convergence curve, and the init each one starts from.
CURVE_INITS = {"ours": "prior", "random_init": "random"}
CURVE_KEYS = (*MAP_KEYS, "render_rmse")


def curve_steps(cfg: EvalConfig) -> list[int]:
    """The steps a curve records: the convergence steps plus ``iterations`` (the table row)."""
    return sorted({*cfg.convergence_steps, cfg.iterations})


def curves_by_init(convergence: dict) -> dict[str, dict[str, list[dict]]]:
    """``metrics.json``'s ``convergence`` as ``{material: {init: rows}}``; also reads the older
    layout (``{material: rows}`` of the prior init)."""
    return {
        name: ({"prior": v} if isinstance(v, list) else dict(v)) for name, v in convergence.items()
    }


def mean_curve(curves: dict[str, dict[str, list[dict]]], init: str, key: str) -> dict[int, float]:
    """``{step: mean of key over the materials that recorded that step}`` for one init."""
    acc: dict[int, list[float]] = {}
    for by_init in curves.values():
        for r in by_init.get(init, []):
            if key in r:
                acc.setdefault(r["step"], []).append(r[key])
    return {st: sum(v) / len(v) for st, v in sorted(acc.items())}
