"""One error type for everything a user can get wrong, and its subtype for bad parameters.

The CLI prints ``SwatchError`` as a single line (no traceback) and exits non-zero, so every
message must name the offending file or value *and* the fix. A :class:`ParameterError` names a
Python parameter; the CLI prints it with that parameter's flag instead.
"""

from __future__ import annotations

import reprlib
from pathlib import Path

# Longest error line (characters): a hostile file must not be able to make one message megabytes
# long (a YAML alias bomb echoed back, a zip member name of 64 kB). Paths, the message and the
# fix share it; what is cut is marked with "…".
MAX_MESSAGE = 600
# Longest excerpt of a value quoted inside a message (see :func:`excerpt`).
MAX_EXCERPT = 80


def excerpt(value: object, limit: int = MAX_EXCERPT) -> str:
    """A short ``repr`` of ``value`` (at most ``limit`` characters), for quoting it in an error.

    Built with :mod:`reprlib`, so a huge or deeply nested value (a YAML alias bomb expands to
    gigabytes) is never turned into text whole.
    """
    r = reprlib.Repr()
    r.maxlevel, r.maxlist, r.maxtuple, r.maxdict, r.maxset = 3, 4, 4, 4, 4
    r.maxstring = r.maxother = r.maxlong = limit
    text = r.repr(value)
    if len(text) > limit:
        text = text[: limit - 1] + "…"
    return text


def shorten(text: object, limit: int = MAX_EXCERPT) -> str:
    """``str(text)`` cut to ``limit`` characters (for names quoted without repr's quotes)."""
    text = str(text)
    return text if len(text) <= limit else text[: limit - 1] + "…"


def _cap(text: str, limit: int = MAX_MESSAGE) -> str:
    """One line of at most ``limit`` characters (the middle is cut: both ends name things)."""
    text = " ".join(text.split())
    if len(text) <= limit:
        return text
    keep = (limit - 1) // 2
    return text[:keep] + "…" + text[-keep:]


class SwatchError(Exception):
    """A user-facing error: one line that names the file (if any) and what to do about it."""

    def __init__(self, message: str, path: str | Path | None = None, fix: str | None = None):
        self.path = None if path is None else Path(path)
        self.fix = fix
        text = message if path is None else f"{path}: {message}"
        if fix:
            text = f"{text} — {fix}"
        # Messages are printed on one line of bounded length; never let a multi-line or
        # megabyte-long cause slip through.
        super().__init__(_cap(text))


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
