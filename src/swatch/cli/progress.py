"""Progress on stderr: a rich bar on a terminal, plain lines in logs (:func:`progress_bar`)."""

from __future__ import annotations

import sys
from collections.abc import Callable

# When set, what progress_bar() returns instead (`swatch app`'s worker writes the progress of
# the commands it runs to a file): a callable giving an object with the calls of PlainProgress.
factory: Callable[[], object] | None = None


class PlainProgress:
    """Progress as plain lines on stderr, for logs and CI where a live bar would print nothing.

    Same ``add_task``/``update`` calls as :class:`rich.progress.Progress`; prints at most one line
    every ``every_s`` seconds per task, plus the line that completes it.
    """

    def __init__(self, every_s: float = 5.0) -> None:
        self.every_s = every_s
        self._tasks: dict[int, dict] = {}

    def __enter__(self) -> PlainProgress:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def add_task(self, description: str, total: float | None = None, **fields) -> int:
        import time

        task_id = len(self._tasks)
        self._tasks[task_id] = {
            "description": description,
            "total": total,
            "completed": 0,
            "fields": fields,
            "start": time.monotonic(),
            "printed": float("-inf"),
            "finished": False,
        }
        return task_id

    def update(self, task_id: int, completed: float | None = None, total=None, **fields) -> None:
        import time

        t = self._tasks[task_id]
        if total is not None:
            t["total"] = total
        if completed is not None:
            t["completed"] = completed
        t["fields"].update(fields)
        now = time.monotonic()
        # The rate is taken from the first update on: a task may wait for another to finish
        # (tiles after the fine-tune) before its first step.
        t.setdefault("first", (now, t["completed"]))
        done = bool(t["total"]) and t["completed"] >= t["total"]
        if t["finished"] or (not done and now - t["printed"] < self.every_s):
            return
        t["printed"], t["finished"] = now, done
        elapsed = now - t["start"]
        line = f"{t['description']}: {t['completed']:.0f}"
        if t["total"]:
            line += f"/{t['total']:.0f}"
        extra = t["fields"].get("extra")
        if extra:
            line += f", {extra}"
        line += f", {_duration(elapsed)} elapsed"
        first_time, first_done = t["first"]
        if t["total"] and first_done < t["completed"] < t["total"]:
            rate = (t["completed"] - first_done) / max(now - first_time, 1e-9)
            line += f", ETA {_duration((t['total'] - t['completed']) / rate)}"
        print(line, file=sys.stderr, flush=True)


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    return f"{seconds // 60}m{seconds % 60:02d}s" if seconds >= 60 else f"{seconds}s"


def progress_bar():
    """A rich progress bar on stderr when it is a terminal, else plain progress lines (or what
    :data:`factory` makes)."""
    if factory is not None:
        return factory()
    if not sys.stderr.isatty():
        return PlainProgress()
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[extra]}"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=Console(stderr=True),
        transient=False,
    )
