"""``swatch evaluate``: the Table 1 protocol as one command, with a report folder.

Every ground-truth material × seed is one case (:func:`swatch.eval.cases.evaluate_case`),
run in this process or, with ``jobs`` > 1, in worker processes (:mod:`swatch.eval.pool`); a
killed run resumes from the cases it finished (:mod:`swatch.eval.cache`).

Outputs ``metrics.json``, ``table.md`` (laid out like the paper's Table 1), ``convergence.md``
and ``convergence.png`` (with curves), ``prior_vs_random.md`` (when both ``ours`` and
``random_init`` ran) and one image grid per material (GT | conditions, with error heat-maps).
The cache folder is removed once the report is written.

``metrics.json``::

    {"config": {...}, "materials": [...], "seconds": total,
     "summary": {condition: {metric: mean over materials}},
     "per_material": {material: {condition: {metric: value}}},
     "convergence_steps": [0, 50, ...],            # steps recorded (incl. iterations)
     "convergence": {material: {"prior": [{"step": 0, metric: value, ...}, ...],
                                "random": [...]}}}

Metrics are ``normal``, ``diffuse``, ``roughness``, ``specular`` (map RMSE), ``render_rmse``,
``render_ssim``, ``seam_ratio`` and ``seconds`` (wall time of a run stopped at that step).
"""

from __future__ import annotations

import contextlib
import json
import shutil
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path

from swatch.eval.cache import (
    cache_paths,
    case_key,
    case_name,
    finetune_defaults,
    load_cached,
    source_sha256,
    weights_hashes,
)
from swatch.eval.cases import evaluate_case
from swatch.eval.config import EvalConfig
from swatch.eval.curves import curve_steps
from swatch.eval.markdown import curve_table, markdown_table, prior_vs_random_markdown
from swatch.eval.plots import plot_convergence
from swatch.eval.pool import run_parallel


def _run_todo(
    todo: list[int],
    tasks: list[tuple[str, int]],
    paths: list[tuple[Path, Path]],
    results: list,
    cfg: EvalConfig,
    log: Callable[[str], None],
) -> None:
    """Fill ``results[i]`` for every ``i`` of ``todo``: in workers, or here one after another."""
    from swatch.readers import load_material

    if cfg.jobs > 1 and len(todo) > 1:
        done = run_parallel(
            [tasks[i] for i in todo],
            cfg,
            [paths[i][1] for i in todo],
            log,
            [paths[i][0] for i in todo],
        )
        for i, r in zip(todo, done, strict=True):
            results[i] = r
        return
    loaded: dict = {}
    for i in todo:
        m, seed = tasks[i]
        if m not in loaded:  # read once for all its seeds
            loaded = {m: load_material(m)}
        result_path, grid = paths[i]
        results[i] = evaluate_case(m, seed, cfg, grid, log, gt=loaded[m], result_path=result_path)


def recorded_path(path: str | Path) -> str:
    """``path`` as ``metrics.json`` records it: relative to the working directory when inside it
    (so results written in a repository hold no machine's absolute paths), else as given."""
    p = Path(path)
    if p.is_absolute():
        with contextlib.suppress(ValueError):
            return str(p.relative_to(Path.cwd()))
    return str(p)


def _merge(
    tasks: list[tuple[str, int]], grids: list[Path], results: list
) -> tuple[dict[str, dict], dict[str, dict[str, list[dict]]], dict[str, Path]]:
    """The cases' rows, curves and grids under their names, in task order."""
    per_material: dict[str, dict] = {}
    curves: dict[str, dict[str, list[dict]]] = {}
    grid_of: dict[str, Path] = {}
    for (m, seed), grid, (rows, by_init) in zip(tasks, grids, results, strict=True):
        name = case_name(m, seed)
        per_material[name] = rows
        if by_init:
            curves.setdefault(name, {}).update(by_init)
        grid_of[name] = grid
    return per_material, curves, grid_of


def _summary(per_material: dict[str, dict], conditions: list[str]) -> dict[str, dict]:
    """Each condition's metrics, mean over the cases that ran it."""
    summary = {}
    for cond in conditions:
        vals = [r[cond] for r in per_material.values() if cond in r]
        summary[cond] = {k: sum(v[k] for v in vals) / len(vals) for k in vals[0]} if vals else {}
    return summary


def _write_report(
    output: Path, force: bool, doc: dict, cfg: EvalConfig, grid_of: dict[str, Path]
) -> None:
    """The report folder, staged and renamed into place."""
    from swatch.outputs import staged_folder

    curves = doc["convergence"]
    with staged_folder(output, force) as staged:
        staged.mkdir(parents=True)
        (staged / "metrics.json").write_text(json.dumps(doc, indent=2))
        (staged / "table.md").write_text(markdown_table(doc["summary"], cfg.conditions) + "\n")
        if curves:
            plot_convergence(curves, staged / "convergence.png")
            (staged / "convergence.md").write_text(curve_table(curves) + "\n")
        if "ours" in cfg.conditions and "random_init" in cfg.conditions:
            (staged / "prior_vs_random.md").write_text(prior_vs_random_markdown(doc))
        for name, grid in grid_of.items():
            shutil.copyfile(grid, staged / f"grid_{name}.png")


def evaluate(
    materials: list[Path], output: Path, cfg: EvalConfig, force: bool = False, log=print
) -> dict:
    """Run the protocol and write the report folder (atomically); returns the metrics document.

    With ``cfg.jobs`` > 1 the materials × seeds run in up to that many worker processes (one
    thread each), merged in the sequential order into the same report; ``seconds`` is the wall
    time of this call, each condition's ``seconds`` that of its own run in its worker. The
    workers are spawned, so a script calling this needs the ``if __name__ == "__main__":`` guard.
    """
    from swatch.outputs import check_output_path

    output = check_output_path(output, force, what="folder")  # before the long run, not after it
    t0 = time.perf_counter()
    tasks = [(str(m), seed) for m in materials for seed in cfg.seeds]
    # Each finished case is kept beside the output until the report is written, so that a
    # killed run resumes where it stopped (hours of fine-tuning at the full protocol).
    cache = output.parent / f".{output.name}.cases"
    cache.mkdir(parents=True, exist_ok=True)
    context = {
        "weights_sha256": weights_hashes(cfg),
        "finetune_defaults": finetune_defaults(),
        "source_sha256": source_sha256(),
    }
    paths = [cache_paths(cache, m, s, case_key(m, s, cfg, context)) for m, s in tasks]
    results: list = [load_cached(r, g) for r, g in paths]
    todo = [i for i, r in enumerate(results) if r is None]
    if len(todo) < len(tasks):
        log(f"resuming: {len(tasks) - len(todo)} of {len(tasks)} case(s) kept from an earlier run")
    try:
        _run_todo(todo, tasks, paths, results, cfg, log)
        per_material, curves, grid_of = _merge(tasks, [g for _, g in paths], results)
        doc = {
            "config": asdict(cfg),
            "materials": [recorded_path(p) for p in materials],
            "summary": _summary(per_material, cfg.conditions),
            "per_material": per_material,
            "convergence_steps": curve_steps(cfg) if curves else [],
            "convergence": curves,
            "seconds": time.perf_counter() - t0,
            "weights_sha256": context["weights_sha256"],
            # The fine-tune defaults this run used, so a results page can tell when they change.
            "finetune_defaults": context["finetune_defaults"],
            # Cases reused from an interrupted run (their wall time is not in "seconds").
            "resumed_cases": len(tasks) - len(todo),
        }
        _write_report(output, force, doc, cfg, grid_of)
    except BaseException as exc:
        # Kept for a resumed run; a stale case is never reused (its key differs).
        from swatch.errors import SwatchError

        if not any(cache.glob("*.json")):
            shutil.rmtree(cache, ignore_errors=True)
        elif not isinstance(exc, SwatchError):  # a bad input stays a one-line error
            log(f"finished cases kept in {cache} (run the same command again to resume)")
        raise
    shutil.rmtree(cache, ignore_errors=True)
    return doc
