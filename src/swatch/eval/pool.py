"""``swatch evaluate --jobs N``: the materials × seeds in N spawned worker processes (one torch
thread each); the results come back in task order, so the report is the one a sequential run
writes (up to the wall times)."""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import threading
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_EXCEPTION, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

import torch

from swatch.eval.cache import case_name
from swatch.eval.cases import evaluate_case
from swatch.eval.config import EvalConfig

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


def run_parallel(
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
