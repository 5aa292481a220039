"""swatch: exemplar-guided SVBRDF capture and design of large planar surfaces.

Conventions (tensor layout, colour spaces, normal frame) live in :mod:`swatch.maps`. The Python
API (docs/api.md): :func:`transfer`, :func:`transfer_many` and their options
(:class:`TransferConfig`), :func:`load_material`, :func:`save_material`,
:func:`export_material`, and ``swatch.capture.capture``.
"""

from swatch.errors import ParameterError, SwatchError

__all__ = [
    "ParameterError",
    "Svbrdf",
    "SwatchError",
    "TransferConfig",
    "__version__",
    "export_material",
    "load_material",
    "save_material",
    "transfer",
    "transfer_many",
]
__version__ = "0.2.0"

# Imported on first use (docs/design.md §8.5), so that ``import swatch`` (and every CLI start)
# does not load PyTorch, the network, training or export code.
_LAZY = {
    "Svbrdf": "swatch.maps",
    "transfer": "swatch.pipeline",
    "transfer_many": "swatch.pipeline",
    "TransferConfig": "swatch.transfer_config",
    "load_material": "swatch.readers",
    "save_material": "swatch.materials",
    "export_material": "swatch.export",
}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'swatch' has no attribute {name!r}")
