"""The mean-material baseline the transfer methods must beat.

:func:`mean_material` gives every pixel the exemplars' average maps. The per-pixel lookup and
patch methods are transfer methods users run, so they live in :mod:`swatch.methods`.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from swatch.maps import Svbrdf


def mean_material(exemplars: list[Svbrdf], height: int, width: int) -> Svbrdf:
    """The exemplars' mean maps, constant over ``height × width`` (normals: normalised mean)."""
    means = {}
    for name in ("normal", "diffuse", "roughness", "specular"):
        means[name] = torch.stack([getattr(e, name).mean((0, 2, 3)) for e in exemplars]).mean(0)
    normal = F.normalize(means["normal"], dim=0)

    def full(v: torch.Tensor) -> torch.Tensor:
        return v.view(1, -1, 1, 1).expand(1, v.numel(), height, width).clone()

    return Svbrdf(
        full(normal), full(means["diffuse"]), full(means["roughness"]), full(means["specular"])
    )
