"""Optional dependencies, grouped in the package's extras (``pip install 'swatch[EXTRA]'``).

The core install runs ``transfer``, ``capture``, ``info``, ``view``, ``render`` and the exports
that need no third-party writer. Each extra adds what a few commands need:

* ``eval`` — matplotlib, for ``swatch evaluate``'s plots and ``pretrain``'s loss curves;
* ``jobs`` — dask.distributed, for ``swatch run`` on a cluster (``--workers`` above 0 or
  ``--cluster``);
* ``export`` — the glTF, MaterialX and USD writers, imageio and imageio-ffmpeg for MP4 previews,
  OpenEXR, Playwright;
* ``scipy`` — SciPy's k-d tree, an alternative index of the patch method (``index="kdtree"``);
* ``blender`` — bpy, for ``.blend`` files; ``exr`` — OpenEXR alone.

``swatch app`` needs no extra: its server is the standard library's.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import sys

from swatch.errors import SwatchError


def installed(module: str) -> bool:
    """Whether ``module`` can be imported, without importing it (``sys.modules[m] = None``, as
    tests do to hide a package, counts as not installed)."""
    if module in sys.modules:
        return sys.modules[module] is not None
    return importlib.util.find_spec(module) is not None


def require(
    module: str,
    extra: str,
    purpose: str,
    *,
    package: str | None = None,
    fix: str | None = None,
    path: str | os.PathLike | None = None,
):
    """Import ``module`` or raise a one-line :class:`SwatchError` naming the extra to install.

    Every reader and writer of an optional format imports its package through this, so a
    missing package is always the same one line.

    Args:
        module: the import name (``"distributed"``).
        extra: the extra of swatch that installs it (``"jobs"``).
        purpose: what needs it, as the start of a sentence (``"swatch run on a cluster"``).
        package: the package's name where it differs from the import name (``"usd-core"``).
        fix: what to run instead of ``pip install 'swatch[EXTRA]'``.
        path: the file being read or written, when there is one.

    Returns:
        The imported module.
    """
    try:
        return importlib.import_module(module)
    except ImportError:
        top = module.split(".")[0]
        if top not in sys.modules and importlib.util.find_spec(top) is not None:
            raise  # installed but broken: the real error says more
        raise SwatchError(
            f"{purpose} needs the Python package {package or module!r}, which is not installed",
            path=path,
            fix=fix or f"pip install 'swatch[{extra}]'",
        ) from None
