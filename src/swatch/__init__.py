"""swatch: exemplar-guided SVBRDF capture and design of large planar surfaces.

Conventions (tensor layout, colour spaces, normal frame) live in :mod:`swatch.maps`.
"""

from swatch.errors import SwatchError
from swatch.maps import Svbrdf

__all__ = ["Svbrdf", "SwatchError", "__version__"]
__version__ = "0.1.0"
