"""``swatch evaluate``: the Table 1 protocol as one command, with a report folder.

For every ground-truth material: build a :class:`~swatch.eval.protocol.Case`, run each
condition, score it (:mod:`swatch.eval.metrics`, plus the tile-seam ratio of the re-render).
With convergence steps, each fine-tuned condition that has a curve (``ours``: prior init,
``random_init``: random init) is fine-tuned ONCE up to ``max(iterations, steps)`` and scored at
every step; its table row is the snapshot at ``iterations`` (bit-identical to a separate run,
see :func:`~swatch.eval.protocol.run_snapshots`).

Outputs ``metrics.json``, ``table.md`` (laid out like the paper's Table 1), ``convergence.md``
and ``convergence.png`` (with curves), ``prior_vs_random.md`` (when both ``ours`` and
``random_init`` ran) and one image grid per material (GT | conditions, with error heat-maps).

With ``jobs`` > 1 the materials × seeds run in that many spawned worker processes (one torch
thread each); the parent merges their rows and curves in the sequential order, so the report is
the one a sequential run writes (up to the wall times).

Resuming: each finished material × seed is kept at once in ``.<output>.cases/`` beside the
report (its rows, curves and grid), under a key of everything its numbers depend on (material,
seed, protocol, weights, fine-tune defaults and the source of the package). A run that is
killed and started again with the same arguments reuses those cases and runs only the rest; the
folder is removed once the report is written.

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
import multiprocessing
import os
import shutil
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_EXCEPTION, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch

from swatch.defaults import DEFAULT_ITERATIONS
from swatch.eval.metrics import MAP_KEYS, all_metrics
from swatch.eval.protocol import (
    CONDITIONS,
    Case,
    Snapshot,
    make_case,
    run_condition,
    run_snapshots,
    shifted_prediction,
)
from swatch.outputs import write_bytes

CONVERGENCE_STEPS = (0, 50, 100, 250, 500, 1000)
# Fine-tuned conditions that get a convergence curve, and the init each one starts from.
CURVE_INITS = {"ours": "prior", "random_init": "random"}
CURVE_KEYS = (*MAP_KEYS, "render_rmse")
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
    lighting: str = "ambient"  # ambient | mixed | raking | overcast (swatch.eval.protocol)
    exemplar_source: str = "gt"  # gt | capture
    k: int = 1
    iterations: int = DEFAULT_ITERATIONS
    seeds: list[int] = field(default_factory=lambda: [0])
    conditions: list[str] = field(default_factory=lambda: list(CONDITIONS))
    convergence: bool = True
    convergence_steps: list[int] = field(default_factory=lambda: list(CONVERGENCE_STEPS))
    tile: int = 512
    overlap: int = 256
    weights: str | None = None
    flash_weights: str | None = None
    # Worker processes (1: in this process). Only the wall times depend on it.
    jobs: int = 1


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


def finetune_defaults() -> dict:
    """FinetuneConfig's defaults as nested JSON values (conditions override some, e.g.
    no_augment)."""
    from swatch.train.finetune import FinetuneConfig

    return json.loads(json.dumps(FinetuneConfig().to_dict()))


def _weights_hashes(cfg) -> dict[str, str | None]:
    """SHA-256 of the networks a run used, so stale results can be told from fresh ones."""
    from swatch.errors import SwatchError
    from swatch.net.weights import file_sha256, shipped_weights

    out: dict[str, str | None] = {}
    for kind, given in (("ambient", cfg.weights), ("flash", cfg.flash_weights)):
        try:
            out[kind] = file_sha256(given or shipped_weights(kind))
        except (OSError, SwatchError):
            out[kind] = None
    return out


def curve_steps(cfg: EvalConfig) -> list[int]:
    """The steps a curve records: the convergence steps plus ``iterations`` (the table row)."""
    return sorted({*cfg.convergence_steps, cfg.iterations})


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
            log(f"{case.name} {condition} step {snap.step}: " + _fmt(row))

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


def _fmt(row: dict) -> str:
    return ", ".join(f"{k} {v:.4f}" for k, v in row.items() if k != "step")


def _error_grid(case: Case, preds: dict, path: Path) -> None:
    """GT and each condition (render under the first novel light) with |error| heat-maps."""
    from swatch.eval.metrics import novel_renders
    from swatch.outputs import write_image

    gt = novel_renders(case.gt, 256)[0]
    tiles = [torch.cat([gt, torch.zeros_like(gt)], 1)]
    for pred in preds.values():
        r = novel_renders(pred, 256)[0]
        err = (r - gt).abs().mean(0, keepdim=True).clamp(0, 0.25) * 4
        heat = torch.cat([err, 1 - (2 * err - 1).abs(), 1 - err], 0)  # red = large error
        tiles.append(torch.cat([r, heat], 1))
    write_image(torch.cat(tiles, 2), path, force=True)


def plot_convergence(curves: dict[str, dict[str, list[dict]]], path: Path) -> None:
    """RMSE vs fine-tune steps (log x), mean over materials: one line per map (left) and the
    re-render (right); solid for the prior init, dashed for the random init."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curves = curves_by_init(curves)
    inits = [i for i in ("prior", "random") if any(i in c for c in curves.values())]
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    colours = dict(zip(CURVE_KEYS, plt.rcParams["axes.prop_cycle"].by_key()["color"], strict=False))
    steps: set[int] = set()
    for init in inits:
        for k in CURVE_KEYS:
            means = mean_curve(curves, init, k)
            if not means:
                continue
            steps |= set(means)
            (ax[0] if k != "render_rmse" else ax[1]).plot(
                list(means),
                list(means.values()),
                marker="o",
                linestyle="-" if init == "prior" else "--",
                color=colours.get(k),
                label=f"{k} ({init} init)",
            )
    positive = [s for s in steps if s > 0]
    for a, title in zip(ax, ("map RMSE", "re-rendering RMSE"), strict=True):
        # Log x beyond the first positive step, linear below it, so step 0 is drawn at 0.
        a.set_xscale("symlog", linthresh=min(positive) if positive else 1)
        a.set_xticks(sorted(steps), [str(s) for s in sorted(steps)])
        a.set_xlabel("fine-tune steps (log scale; 0 at the origin)")
        a.set_title(f"{title}, mean over {len(curves)} material(s)")
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def curve_table(
    curves: dict[str, dict[str, list[dict]]],
    inits: tuple[str, ...] = ("prior", "random"),
    keys: tuple[str, ...] = CURVE_KEYS,
) -> str:
    """Markdown: one row per recorded step, one column per metric × init (mean over materials);
    the better init of each pair in bold."""
    curves = curves_by_init(curves)
    inits = tuple(i for i in inits if any(i in c for c in curves.values()))
    if not inits:
        return "_no convergence curves_"
    means = {(k, i): mean_curve(curves, i, k) for k in keys for i in inits}
    steps = sorted({st for m in means.values() for st in m})
    cols = [(k, i) for k in keys for i in inits]
    lines = [
        "| steps | " + " | ".join(f"{ROW_NAMES.get(k, k)} ({i})" for k, i in cols) + " |",
        "|---|" + "---|" * len(cols),
    ]
    for st in steps:
        cells = []
        for k, i in cols:
            v = means[(k, i)].get(st)
            others = [means[(k, j)].get(st) for j in inits]
            # Compared as printed, so a tie on screen is bold on both sides.
            best = len(inits) > 1 and None not in others and round(v, 4) == round(min(others), 4)
            cells.append("" if v is None else (f"**{v:.4f}**" if best else f"{v:.4f}"))
        lines.append(f"| {st} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def prior_vs_random_markdown(doc: dict, with_curves: bool = True) -> str:
    """The value of the prior: RMSE of ``ours`` (prior init) and ``random_init`` at every
    recorded step (mean over materials; left out without ``with_curves``) and per material at
    ``iterations``."""
    iterations = doc["config"]["iterations"]
    curves = curves_by_init(doc.get("convergence", {}))
    both = {n: c for n, c in curves.items() if "prior" in c and "random" in c}
    parts = ["# Prior vs random initialisation", ""]
    if both and with_curves:
        parts += [
            f"RMSE after N fine-tune steps, mean over {len(both)} material(s):",
            "",
            curve_table(both),
            "",
        ]
    rows = {n: r for n, r in doc["per_material"].items() if "ours" in r and "random_init" in r}
    parts += [f"Per material after {iterations} steps (prior / random):", ""]
    head = " | ".join(f"{ROW_NAMES.get(k, k)}" for k in CURVE_KEYS)
    parts += [f"| material | {head} |", "|---|" + "---|" * len(CURVE_KEYS)]
    for name, r in rows.items():
        cells = []
        for k in CURVE_KEYS:
            a, b = r["ours"][k], r["random_init"][k]
            cells.append(f"**{a:.4f}** / {b:.4f}" if a <= b else f"{a:.4f} / **{b:.4f}**")
        parts.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(parts) + "\n"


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


def case_name(material: str | Path, seed: int) -> str:
    """The report's key of one material × seed (``per_material``, ``convergence``, grid names)."""
    return f"{Path(material).name}_s{seed}"


def _source_sha256() -> str:
    """SHA-256 of the package's Python source: a cached case made by other code is not reused."""
    import hashlib

    import swatch

    h = hashlib.sha256()
    root = Path(swatch.__file__).parent
    for f in sorted(root.rglob("*.py")):
        h.update(str(f.relative_to(root)).encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()


def case_key(material: str | Path, seed: int, cfg: EvalConfig, context: dict) -> str:
    """The cache key of one material × seed: what its numbers depend on, not what only changes
    the wall time or the other tasks (``seeds``, ``jobs``)."""
    import hashlib

    protocol = {k: v for k, v in asdict(cfg).items() if k not in ("seeds", "jobs")}
    doc = {
        "material": str(Path(material).resolve()),
        "seed": seed,
        "protocol": protocol,
        **context,
    }
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:16]


def _cache_paths(cache: Path, material: str | Path, seed: int, key: str) -> tuple[Path, Path]:
    stem = f"{case_name(material, seed)}-{key}"
    return cache / f"{stem}.json", cache / f"{stem}.png"


def _load_cached(result_path: Path, grid_path: Path):
    """A finished case's ``(rows, curves)``, or None if absent or unreadable (then rerun)."""
    if not (result_path.is_file() and grid_path.is_file()):
        return None
    try:
        doc = json.loads(result_path.read_text())
        return doc["rows"], doc["curves"]
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _save_case(result_path: Path, rows: dict, curves: dict) -> None:
    """Written after the grid and atomically: a JSON file present means the case is complete."""
    write_bytes(result_path, json.dumps({"rows": rows, "curves": curves}).encode(), force=True)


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
    from swatch.materials import load_material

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
            log(f"{name} {cond}: " + _fmt(rows[cond]))
    # Written now rather than with the report: no full-size prediction outlives its material,
    # and a worker process hands back only numbers.
    _error_grid(case, preds, grid_path)
    if result_path is not None:
        _save_case(result_path, rows, curves)
    return rows, curves


# Every worker runs one thread: N workers × 1 thread, not N × all cores.
_WORKER_ENV = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
_worker_log = None  # in a worker process: the parent's log queue (set by _init_worker)


def _init_worker(log_queue) -> None:
    global _worker_log
    os.environ.update(_WORKER_ENV)
    torch.set_num_threads(1)
    _worker_log = log_queue


def _worker_case(
    material: str, seed: int, cfg: EvalConfig, grid_path: Path, result_path: Path | None = None
):
    """:func:`evaluate_case` in a worker; its log lines go to the parent, led by the name."""
    name = case_name(material, seed)

    def log(msg: str) -> None:
        if _worker_log is not None:
            _worker_log.put(msg if msg.startswith(f"{name} ") else f"{name}: {msg}")

    return evaluate_case(material, seed, cfg, grid_path, log, result_path=result_path)


@contextlib.contextmanager
def _environ(values: dict[str, str]) -> Iterator[None]:
    """Set environment variables while worker processes are spawned (restored afterwards):
    OpenMP and BLAS read them when a worker loads them, before any initializer could run."""
    before = {k: os.environ.get(k) for k in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for k, v in before.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _drain(log_queue, log: Callable[[str], None]) -> None:
    """Pass the workers' lines to ``log`` until ``None``. Keeps reading even if ``log`` fails:
    workers blocked on a full queue would never exit."""
    for msg in iter(log_queue.get, None):
        with contextlib.suppress(Exception):
            log(msg)


def _stop(pool: ProcessPoolExecutor) -> None:
    """Cancel the tasks not started and end the running workers (their results are not needed,
    and a real run would otherwise keep going for minutes after the error)."""
    # Python 3.11 has no public way to end running workers (3.14 adds terminate_workers()).
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in processes:
        p.terminate()
    for p in processes:
        p.join(5)


def _raise_worker_error(exc: BaseException) -> None:
    from swatch.errors import SwatchError

    if isinstance(exc, SwatchError):
        raise exc from None  # the line a sequential run prints, without the remote traceback
    if isinstance(exc, BrokenProcessPool):
        # Killed (out of memory?), or a script without the `__main__` guard that spawn needs.
        raise SwatchError(
            "an evaluation worker process died (out of memory, or killed)",
            fix="run with fewer --jobs (or --jobs 1)",
        ) from None
    raise exc


def _run_parallel(
    tasks: list[tuple[str, int]],
    cfg: EvalConfig,
    grids: list[Path],
    log: Callable[[str], None],
    result_paths: list[Path | None] | None = None,
) -> list[tuple[dict, dict]]:
    """:func:`evaluate_case` of every ``(material, seed)`` in ``cfg.jobs`` spawned workers;
    the results in task order."""
    ctx = multiprocessing.get_context("spawn")  # fresh interpreters: no forked torch state
    log_queue = ctx.Queue()
    drainer = threading.Thread(target=_drain, args=(log_queue, log), daemon=True)
    drainer.start()
    ok = False
    try:
        with _environ(_WORKER_ENV):
            pool = ProcessPoolExecutor(
                min(cfg.jobs, len(tasks)), ctx, initializer=_init_worker, initargs=(log_queue,)
            )
            try:
                paths = result_paths or [None] * len(tasks)
                futures = [
                    pool.submit(_worker_case, m, s, cfg, g, r)
                    for (m, s), g, r in zip(tasks, grids, paths, strict=True)
                ]
                wait(futures, return_when=FIRST_EXCEPTION)
                for f in futures:  # the first failure in task order, as a sequential run
                    if f.done() and f.exception() is not None:
                        _raise_worker_error(f.exception())
                results = [f.result() for f in futures]
                ok = True
            finally:
                if ok:
                    pool.shutdown(wait=True)
                else:
                    _stop(pool)
    finally:
        log_queue.put(None)
        # After a clean shutdown the workers have flushed every line; after _stop, don't wait.
        drainer.join(None if ok else 1)
        log_queue.close()
    return results


def evaluate(
    materials: list[Path], output: Path, cfg: EvalConfig, force: bool = False, log=print
) -> dict:
    """Run the protocol and write the report folder (atomically); returns the metrics document.

    With ``cfg.jobs`` > 1 the materials × seeds run in up to that many worker processes (one
    thread each), merged in the sequential order into the same report; ``seconds`` is the wall
    time of this call, each condition's ``seconds`` that of its own run in its worker. The
    workers are spawned, so a script calling this needs the ``if __name__ == "__main__":`` guard.
    """
    from swatch.materials import load_material
    from swatch.outputs import check_output_path, staged_folder

    if cfg.jobs < 1:
        raise ValueError(f"jobs must be ≥ 1, got {cfg.jobs}")
    output = check_output_path(output, force, what="folder")  # before the long run, not after it
    t0 = time.perf_counter()
    tasks = [(str(m), seed) for m in materials for seed in cfg.seeds]
    # Each finished case is kept beside the output until the report is written, so that a
    # killed run resumes where it stopped (hours of fine-tuning at the full protocol).
    cache = output.parent / f".{output.name}.cases"
    cache.mkdir(parents=True, exist_ok=True)
    context = {
        "weights_sha256": _weights_hashes(cfg),
        "finetune_defaults": finetune_defaults(),
        "source_sha256": _source_sha256(),
    }
    paths = [_cache_paths(cache, m, s, case_key(m, s, cfg, context)) for m, s in tasks]
    results: list = [_load_cached(r, g) for r, g in paths]
    todo = [i for i, r in enumerate(results) if r is None]
    if len(todo) < len(tasks):
        log(f"resuming: {len(tasks) - len(todo)} of {len(tasks)} case(s) kept from an earlier run")
    try:
        if cfg.jobs > 1 and len(todo) > 1:
            done = _run_parallel(
                [tasks[i] for i in todo],
                cfg,
                [paths[i][1] for i in todo],
                log,
                [paths[i][0] for i in todo],
            )
            for i, r in zip(todo, done, strict=True):
                results[i] = r
        else:
            loaded: dict = {}
            for i in todo:
                m, seed = tasks[i]
                if m not in loaded:  # read once for all its seeds
                    loaded = {m: load_material(m)}
                result_path, grid = paths[i]
                results[i] = evaluate_case(
                    m, seed, cfg, grid, log, gt=loaded[m], result_path=result_path
                )
        grid_files = [g for _, g in paths]
        per_material: dict[str, dict] = {}
        curves: dict[str, dict[str, list[dict]]] = {}
        grid_of: dict[str, Path] = {}
        for (m, seed), grid, (rows, by_init) in zip(tasks, grid_files, results, strict=True):
            name = case_name(m, seed)
            per_material[name] = rows
            if by_init:
                curves.setdefault(name, {}).update(by_init)
            grid_of[name] = grid
        summary = {}
        for cond in cfg.conditions:
            vals = [r[cond] for r in per_material.values() if cond in r]
            summary[cond] = (
                {k: sum(v[k] for v in vals) / len(vals) for k in vals[0]} if vals else {}
            )
        doc = {
            "config": asdict(cfg),
            "materials": [str(p) for p in materials],
            "summary": summary,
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
        with staged_folder(output, force) as staged:
            staged.mkdir(parents=True)
            (staged / "metrics.json").write_text(json.dumps(doc, indent=2))
            (staged / "table.md").write_text(markdown_table(summary, cfg.conditions) + "\n")
            if curves:
                plot_convergence(curves, staged / "convergence.png")
                (staged / "convergence.md").write_text(curve_table(curves) + "\n")
            if "ours" in cfg.conditions and "random_init" in cfg.conditions:
                (staged / "prior_vs_random.md").write_text(prior_vs_random_markdown(doc))
            for name, grid in grid_of.items():
                shutil.copyfile(grid, staged / f"grid_{name}.png")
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
