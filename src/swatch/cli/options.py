"""What several commands share: help texts, and the parsers of option values."""

from __future__ import annotations

import typer

from swatch.errors import SwatchError

# `--size` has one meaning in every command: pixels on the long side of what the command works
# on or writes (synth's materials and capture's crop are square, so there it is their side).
SIZE_HELP = "Resample the material to this many pixels on its long side."

NORMAL_CONVENTION_HELP = (
    "Normal maps' green channel: auto (file name or document, else measured from the map), "
    "gl (OpenGL, +Y up) or dx (DirectX, +Y down)."
)


def deprecated(old: str, new: str) -> None:
    """One line on stderr for an old spelling that still works."""
    typer.echo(f"warning: {old} is deprecated and will be removed; use {new}", err=True)


def parse_size_m(text: str) -> tuple[float, float]:
    """``--size-m WIDTHxHEIGHT`` in metres."""
    from swatch import realsize

    try:
        return realsize.parse_size_m(text)
    except ValueError as e:
        raise SwatchError(f"--size-m {e}", fix="pass --size-m 2.4x1.2 (metres)") from None
