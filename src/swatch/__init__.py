"""swatch: exemplar-guided SVBRDF capture and design of large planar surfaces.

Conventions (tensor layout, colour spaces, normal frame) live in :mod:`swatch.maps`.
"""

from swatch.errors import ParameterError, SwatchError
from swatch.maps import Svbrdf

__all__ = ["ParameterError", "Svbrdf", "SwatchError", "__version__", "transfer"]
__version__ = "0.2.0"


def __getattr__(name: str):
    # ``swatch.transfer(photo, exemplars, ...) -> Svbrdf`` (docs/design.md §8.5), imported on first
    # use so that ``import swatch`` (and every CLI start) does not load the network and training
    # code.
    if name == "transfer":
        from swatch.pipeline import transfer

        return transfer
    raise AttributeError(f"module 'swatch' has no attribute {name!r}")
