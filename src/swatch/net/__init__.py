"""Networks: the SVBRDF U-Net, its width presets, and weights I/O."""

from swatch.net.unet import PRESETS, NetConfig, SvbrdfUNet, count_parameters
from swatch.net.weights import load_weights, save_weights, shipped_weights

__all__ = [
    "PRESETS",
    "NetConfig",
    "SvbrdfUNet",
    "count_parameters",
    "load_weights",
    "save_weights",
    "shipped_weights",
]
