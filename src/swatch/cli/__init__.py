"""The ``swatch`` command line (docs/design.md §8), one module per group of commands.

* :mod:`~swatch.cli.root` — the command group (``app``), :func:`main` and the one-line errors;
* :mod:`~swatch.cli.progress` — progress bars and lines on stderr;
* :mod:`~swatch.cli.options` — help texts and option parsers several commands share;
* :mod:`~swatch.cli.transfer` — ``transfer``, ``capture``;
* :mod:`~swatch.cli.material` — ``info``, ``render``, ``preview``, ``view``, ``export``;
* :mod:`~swatch.cli.jobs` — ``run``;
* :mod:`~swatch.cli.evaluation` — ``demo``, ``evaluate``;
* :mod:`~swatch.cli.training` — ``synth``, ``pretrain``;
* :mod:`~swatch.cli.web` — ``app``.

Importing the package adds every command to :data:`~swatch.cli.root.app`. Every command keeps
its body small and calls into the library; only this package knows flags, typer and rich.
"""

from swatch.cli import evaluation, jobs, material, training, transfer, web  # noqa: F401
from swatch.cli.root import app, main

__all__ = ["app", "main"]
