"""Transfer methods: photo + exemplars → SVBRDF maps, behind one interface
(:mod:`swatch.methods.base`).

* ``patch`` (the default) — patch-based image analogy (:mod:`swatch.methods.patch`);
* ``net`` — guided fine-tuning of the pre-trained network, the paper's method
  (:mod:`swatch.methods.net`);
* ``lookup`` — per-pixel nearest-colour copy (:mod:`swatch.methods.lookup`), instant.

Evaluation imports these; nothing here imports :mod:`swatch.eval`.
"""

from swatch.methods import lookup, net  # noqa: F401  (register the methods)
from swatch.methods.base import (
    DEFAULT_METHOD,
    MethodOptions,
    MethodOutput,
    TransferMethod,
    method_class,
)
from swatch.methods.lookup import appearance_descriptor, nearest_colour_lookup
from swatch.methods.patch import PatchConfig, fit_light, match_features, patch_transfer
from swatch.methods.patch import method as _patch_method  # noqa: F401

METHODS = ("patch", "net", "lookup")

__all__ = [
    "DEFAULT_METHOD",
    "METHODS",
    "MethodOptions",
    "MethodOutput",
    "PatchConfig",
    "TransferMethod",
    "appearance_descriptor",
    "fit_light",
    "match_features",
    "method_class",
    "nearest_colour_lookup",
    "patch_transfer",
]
