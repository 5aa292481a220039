"""A ``swatch`` start imports no PyTorch: ``import swatch`` and the help of the commands an
artist runs first stay light (the start-up times are in benchmarks/bench_startup.py)."""

from __future__ import annotations

import subprocess
import sys

import pytest

# Runs the CLI in a fresh interpreter and prints whether torch got imported.
_PROBE = (
    "import sys; from swatch.cli import main; sys.argv = ['swatch', *sys.argv[1:]]\n"
    "try:\n    code = main()\nexcept SystemExit as e:\n    code = e.code\n"
    "print('TORCH', 'torch' in sys.modules, 'CODE', code)"
)


def _probe(*args: str) -> str:
    done = subprocess.run(
        [sys.executable, "-c", _PROBE, *args], capture_output=True, text=True, check=True
    )
    return done.stdout.splitlines()[-1]


@pytest.mark.parametrize(
    "args",
    [("--help",), ("--version",), ("info", "--help"), ("export", "--help"), ("view", "--help")],
)
def test_cli_start_imports_no_torch(args):
    assert _probe(*args) == "TORCH False CODE 0"


def test_import_swatch_is_lazy():
    code = "import swatch, sys; print('torch' in sys.modules); swatch.Svbrdf; print('torch' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.split() == ["False", "True"]  # loaded on first use, not before
