"""One error type for everything a user can get wrong.

The CLI prints ``SwatchError`` as a single line (no traceback) and exits non-zero, so every
message must name the offending file or value *and* the fix.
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
