"""Optional packages: imported when a format needs one, else one line naming what to install.

Every reader and writer of an optional format (glTF, MaterialX, USD, EXR, MP4) imports its
package through :func:`require`, so a missing package is always the same one-line
:class:`~swatch.errors.SwatchError`: what needed it, the package's name, and the fix.
"""

from __future__ import annotations

import importlib
import os
from types import ModuleType

from swatch.errors import SwatchError

# The extra that installs every optional file format.
EXPORT_EXTRA = "pip install 'swatch[export]'"


def require(
    module: str,
    needed_for: str,
    *,
    package: str | None = None,
    fix: str = EXPORT_EXTRA,
    path: str | os.PathLike | None = None,
) -> ModuleType:
    """Import ``module``, or raise a one-line :class:`SwatchError` naming the package to install.

    Args:
        module: the module to import (``pygltflib``, ``pxr`` ...).
        needed_for: what needs it, the subject of the message (``reading glTF``).
        package: the package's name where it differs from the module's (``usd-core``).
        fix: what to run (the ``export`` extra by default).
        path: the file being read or written, when there is one.

    Returns:
        The imported module.

    Example:
        >>> require("json", "reading manifests").__name__
        'json'
    """
    try:
        return importlib.import_module(module)
    except ImportError:
        name = package or module.split(".")[0]
        raise SwatchError(
            f"{needed_for} needs the Python package {name!r}, which is not installed",
            path=path,
            fix=fix,
        ) from None
