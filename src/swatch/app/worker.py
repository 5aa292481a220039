"""A worker process of ``swatch app``: runs ``swatch`` commands one after another and reports
their progress bars in a JSON file.

    python -m swatch.app.worker JOB.json

``JOB.json`` is ``{"commands": [[ARG, ...], ...], "progress": PATH}``. Each command is what
``swatch`` takes on its command line; the first that fails ends the job with its exit code.
Progress (every bar's completed and total steps, and one overall fraction) is written
atomically to ``progress`` at most every 0.2 s.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

_EVERY_S = 0.2


class FileProgress:
    """The ``add_task``/``update`` calls of :class:`rich.progress.Progress`, written to a file."""

    def __init__(self, path: Path, step: int, steps: int) -> None:
        self.path = Path(path)
        self.step, self.steps = step, steps
        self.tasks: list[dict] = []
        self._written = float("-inf")

    def __enter__(self) -> FileProgress:
        self.write(force=True)
        return self

    def __exit__(self, *exc: object) -> None:
        self.write(force=True)

    def add_task(self, description: str, total: float | None = None, **fields) -> int:
        self.tasks.append({"description": description, "total": total, "completed": 0, "extra": ""})
        self.write()
        return len(self.tasks) - 1

    def update(self, task_id: int, completed: float | None = None, total=None, **fields) -> None:
        task = self.tasks[task_id]
        if total is not None:
            task["total"] = total
        if completed is not None:
            task["completed"] = completed
        if "extra" in fields:
            task["extra"] = str(fields["extra"])
        self.write()

    def fraction(self) -> float:
        """Overall progress in [0, 1]: this command's share of the job, its bars averaged."""
        known = [t for t in self.tasks if t["total"]]
        inner = sum(min(1.0, t["completed"] / t["total"]) for t in known) / max(1, len(known))
        return (self.step + inner) / self.steps

    def write(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._written < _EVERY_S:
            return
        self._written = now
        doc = {"fraction": round(self.fraction(), 4), "step": self.step, "tasks": self.tasks}
        tmp = self.path.with_name(f".{self.path.name}.tmp")
        tmp.write_text(json.dumps(doc))
        os.replace(tmp, self.path)


def run(job: dict) -> int:
    """Run the job's commands; returns the exit code of the first that failed, else 0."""
    from swatch.cli import main
    from swatch.cli import progress as display

    commands = job["commands"]
    progress = Path(job["progress"])
    for step, args in enumerate(commands):
        display.factory = lambda step=step: FileProgress(progress, step, len(commands))
        code = main([str(a) for a in args])
        if code:
            return code
    FileProgress(progress, len(commands), len(commands)).write(force=True)
    return 0


if __name__ == "__main__":
    sys.exit(run(json.loads(Path(sys.argv[1]).read_text())))
