"""The ``swatch`` command group and its entry point (docs/design.md §8).

:data:`app` is the typer application every command module adds its commands to; :func:`main`
runs it and turns any :class:`~swatch.errors.SwatchError` into one line on stderr and a
non-zero exit — never a traceback; a :class:`~swatch.errors.ParameterError` names a Python
parameter, which that line names by its flag (:func:`flag`).
"""

from __future__ import annotations

import re
import sys
from typing import Annotated

import typer
from typer.core import TyperGroup

from swatch.errors import ParameterError, SwatchError

# `swatch --help` lists the commands in the order a user needs them, not in the order this file
# defines them; a command missing here is listed last (tests/test_cli_help.py asks for each).
COMMAND_ORDER = (
    "transfer",
    "capture",
    "view",
    "app",
    "export",
    "run",
    "info",
    "render",
    "preview",
    "demo",
    "evaluate",
    "synth",
    "pretrain",
)


class _OrderedGroup(TyperGroup):
    """The command group, listing its commands in :data:`COMMAND_ORDER`."""

    def list_commands(self, ctx) -> list[str]:
        names = list(super().list_commands(ctx))
        rank = {name: i for i, name in enumerate(COMMAND_ORDER)}
        return sorted(names, key=lambda n: (rank.get(n, len(rank)), names.index(n)))


app = typer.Typer(
    name="swatch",
    cls=_OrderedGroup,
    help="Exemplar-guided SVBRDF capture and design of large planar surfaces.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)


def _print_version(value: bool) -> None:
    if value:
        from swatch import __version__

        typer.echo(f"swatch {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool,
        typer.Option(
            "--version",
            callback=_print_version,
            is_eager=True,
            help="Print the version and exit.",
        ),
    ] = False,
) -> None:
    """Exemplar-guided SVBRDF capture and design of large planar surfaces."""


EXIT_USER_ERROR = 2
EXIT_INTERRUPTED = 130
# The arguments of the running main() call, for the provenance in material.json.
INVOCATION: list[str] = []

# Parameters whose flag is not ``--`` + the name with dashes.
_FLAGS = {
    "exemplars": "--exemplar",
    "k": "-k",
    "convergence_steps": "--convergence",
    "ev": "--exposure",
    "fmt": "--format",
    "masks": "--mask",
    "crop": "--tile-crop",
}


# ``name=value`` in a library message (``use tile_batch=1``, ``device='cpu'``).
_ASSIGNMENT = re.compile(r"\b([a-z][a-z0-9_]*)=(['\"]?)([^\s,'\"]*)\2")


def flag(parameter: str) -> str:
    """The flag of a Python parameter: ``tile_batch`` → ``--tile-batch``."""
    return _FLAGS.get(parameter, "--" + parameter.replace("_", "-"))


def flag_text(text: str) -> str:
    """A library message in flags: ``use tile_batch=1`` → ``use --tile-batch 1``."""
    return _ASSIGNMENT.sub(lambda m: f"{flag(m[1])} {m[3]}", text)


def parameter_error_line(e: ParameterError) -> str:
    """``error: --flag problem — fix`` for a library error that names a Python parameter."""
    line = f"{flag(e.parameter)} {flag_text(e.problem)}"
    return f"error: {line} — {flag_text(e.fix)}" if e.fix else f"error: {line}"


def usage_error_line(e) -> str:
    """``error: Missing option '-o' / '--output'. — see swatch transfer -h`` for a usage error.

    One line like every other error; a bad choice lists the choices (typer's message says
    ``Value error, 'x' is not one of ...``: the ``Value error,`` is dropped).
    """
    message = " ".join(e.format_message().replace("Value error, ", "").split())
    command = e.ctx.command_path if e.ctx is not None else "swatch"
    return f"error: {message} — see {command} -h"


def _click_exit_code(e: Exception) -> int | None:
    """The exit code of a click exception, after printing it; ``None`` for any other error."""
    # typer >= 0.2x vendors click as typer._click and raises its exceptions even when a
    # click package is installed too (dask.distributed brings one); older typers use click.
    try:
        from typer._click.exceptions import ClickException, UsageError
    except ImportError:
        from click.exceptions import ClickException, UsageError

    if isinstance(e, UsageError):
        print(usage_error_line(e), file=sys.stderr)
        return e.exit_code
    if isinstance(e, ClickException):
        e.show()
        return e.exit_code
    if isinstance(e, typer.Abort):  # click's Abort in older typers, typer's own in newer
        print("interrupted: no output was written", file=sys.stderr)
        return EXIT_INTERRUPTED
    return None


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the app, mapping user errors to one line and exit code 2."""
    INVOCATION[:] = [str(a) for a in (sys.argv[1:] if argv is None else argv)]
    try:
        code = app(args=argv, prog_name="swatch", standalone_mode=False)
        # Typer turns Ctrl-C into Exit(130), which standalone_mode=False *returns* instead of
        # raising: without this check an interrupted run would exit 0.
        if code == EXIT_INTERRUPTED:
            raise KeyboardInterrupt
    except ParameterError as e:
        print(parameter_error_line(e), file=sys.stderr)
        return EXIT_USER_ERROR
    except SwatchError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USER_ERROR
    except KeyboardInterrupt:
        print("interrupted: no output was written", file=sys.stderr)
        return EXIT_INTERRUPTED
    except typer.Exit as e:
        return e.exit_code
    except Exception as e:  # click usage errors arrive here with standalone_mode=False
        code = _click_exit_code(e)
        if code is None:
            raise
        return code
    # Also returned, not raised: an explicit typer.Exit(n) inside a command.
    return code if isinstance(code, int) and not isinstance(code, bool) else 0
