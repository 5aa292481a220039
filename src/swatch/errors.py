"""One error type for everything a user can get wrong, and its subtype for bad parameters.

The CLI prints ``SwatchError`` as a single line (no traceback) and exits non-zero, so every
message must name the offending file or value *and* the fix. A :class:`ParameterError` names a
Python parameter; the CLI prints it with that parameter's flag instead.
"""

from __future__ import annotations

from pathlib import Path


class SwatchError(Exception):
    """A user-facing error: one line that names the file (if any) and what to do about it."""

    def __init__(self, message: str, path: str | Path | None = None, fix: str | None = None):
        self.path = None if path is None else Path(path)
        self.fix = fix
        text = message if path is None else f"{path}: {message}"
        if fix:
            text = f"{text} — {fix}"
        # Messages are printed on one line; never let a multi-line cause slip through.
        super().__init__(" ".join(text.split()))


class ParameterError(SwatchError, ValueError):
    """A bad value of a Python parameter, named by ``parameter`` (a field or keyword name).

    The message reads ``"{parameter} {problem} — {fix}"`` and speaks Python (``use iterations=0``);
    the CLI rewrites it with its flags (``--iterations``, ``use --iterations 0``).

    Args:
        parameter: the parameter's name, e.g. ``"iterations"`` or ``"exemplar_scale"``.
        problem: what is wrong, e.g. ``"must be ≥ 0, got -1"``.
        fix: what to pass instead, e.g. ``"use iterations=0 to skip fine-tuning"``.
    """

    def __init__(self, parameter: str, problem: str, fix: str | None = None):
        self.parameter = parameter
        self.problem = problem
        super().__init__(f"{parameter} {problem}", fix=fix)

    def __reduce__(self):  # survives a worker process (pickling), fields and all
        return (type(self), (self.parameter, self.problem, self.fix))
