"""Transfer methods: photo + exemplars → SVBRDF maps.

* ``net`` — guided fine-tuning of the pre-trained network (:mod:`swatch.pipeline`);
* ``lookup`` — per-pixel nearest-colour copy (:mod:`swatch.methods.lookup`), instant;
* ``patch`` — patch-based image analogy (:mod:`swatch.methods.patch`), no network.

Evaluation imports these; nothing here imports :mod:`swatch.eval`.
"""

from swatch.methods.lookup import appearance_descriptor, nearest_colour_lookup
from swatch.methods.patch import PatchConfig, fit_light, match_features, patch_transfer

METHODS = ("net", "lookup", "patch")

__all__ = [
    "METHODS",
    "PatchConfig",
    "appearance_descriptor",
    "fit_light",
    "match_features",
    "nearest_colour_lookup",
    "patch_transfer",
]
