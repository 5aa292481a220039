"""Light sources. Each holds a batch of K lights: positions or directions ``[B, K, 3]`` and
intensities ``[B, K, 1]`` (white) or ``[B, K, 3]``."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from swatch.shapes import check_shape


@dataclass
class PointLight:
    """Isotropic point lights with inverse-square falloff (the ambient and flash input scenes)."""

    position: torch.Tensor
    intensity: torch.Tensor

    def __post_init__(self) -> None:
        check_shape(self.position, "B,K,3", name="PointLight.position")
        check_shape(self.intensity, "B,K,1|3", name="PointLight.intensity")


@dataclass
class DirectionalLight:
    """Lights at infinity, ``direction`` pointing *towards* the light."""

    direction: torch.Tensor
    intensity: torch.Tensor

    def __post_init__(self) -> None:
        check_shape(self.direction, "B,K,3", name="DirectionalLight.direction")


def sample_hemisphere(
    n: int, generator: torch.Generator | None, u1_max: float, u1_min: float = 0.001
) -> torch.Tensor:
    """Directions with sin²θ uniform in [u1_min, u1_max] (docs/design.md §3.2), ``[n, 3]``.

    u1 ≤ 0.5 caps the polar angle at 45°, u1 ≤ 0.9 at 71.6°.
    """
    u1 = torch.rand(n, generator=generator) * (u1_max - u1_min) + u1_min
    u2 = torch.rand(n, generator=generator)
    r = u1.sqrt()
    phi = 2 * torch.pi * u2
    return torch.stack([r * torch.cos(phi), r * torch.sin(phi), (1 - u1).sqrt()], dim=-1)
