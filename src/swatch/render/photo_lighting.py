"""Random photo lightings: the range of light real photos of walls and floors are taken in.

The ambient input scene (:func:`swatch.render.scenes.render_input`) is one white point light
near the camera axis plus a sky-dome approximation. Real photos are lit otherwise: by one to a
few lamps or windows far off axis, by an overcast sky brighter at the zenith, with a gradient of
light across the surface, at a colour temperature from tungsten to shade, and exposed anywhere
within a stop or so. Fine-tuning on exemplar renders under a draw from this range teaches the
network to read reflectance from such photos too (docs/design.md §6).

The terms, all linear radiance before the sensor model:

* K point lights (K uniform in 1..``max_lights``), polar angle up to ``max_polar_degrees``,
  distance log-uniform in ``distance_range``, each with its own colour temperature;
* a hemisphere sky of radiance S(n) = S₀ · (1 + n·z_sky) / 2 around a random zenith direction
  z_sky (within 60° of the surface normal), reflected as ρd(1 − ρs) + ρs (the same first-order
  approximation as the evaluation's sky term), so relief shows in its shading too;
* a multiplicative linear gradient across the surface, up to ±``gradient``;
* a global exposure, log-uniform within ±``exposure_ev`` stops, normalised so that the mean
  irradiance stays near the input scene's (the transfer's exposure matching takes the rest).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from swatch.maps import Svbrdf
from swatch.render.lights import PointLight
from swatch.render.scenes import (
    INPUT_LIGHT_DISTANCE,
    INPUT_LIGHT_INTENSITY,
    render_point_light,
    sensor,
)


@dataclass(frozen=True)
class PhotoLightingConfig:
    """The range :func:`render_photo_lighting` draws lightings from."""

    max_lights: int = 3
    """Largest number of point lights (at least one is always drawn)."""
    max_polar_degrees: float = 70.0
    """Largest angle between a light's direction and the surface normal."""
    distance_range: tuple[float, float] = (1.5, 5.0)
    """Distance of the lights from the plane's centre (the plane spans [-1, 1]²)."""
    sky_range: tuple[float, float] = (0.0, 0.35)
    """Sky radiance relative to the input scene's point-light irradiance at the centre."""
    gradient: float = 0.3
    """Largest relative change of the light from one edge of the image to the other."""
    temperature_range: tuple[float, float] = (2700.0, 9000.0)
    """Colour temperature of each light and of the sky, in kelvin (white balance at 6500 K)."""
    exposure_ev: float = 1.0
    """Half-width, in stops, of the random exposure."""

    def __post_init__(self) -> None:
        if self.max_lights < 1:
            raise ValueError(f"max_lights must be ≥ 1, got {self.max_lights}")
        if not 0 <= self.max_polar_degrees < 90:
            raise ValueError(f"max_polar_degrees must lie in [0, 90), got {self.max_polar_degrees}")
        lo, hi = self.distance_range
        if not 0 < lo <= hi:
            raise ValueError(
                f"distance_range must satisfy 0 < low ≤ high, got {self.distance_range}"
            )
        lo, hi = self.sky_range
        if not 0 <= lo <= hi:
            raise ValueError(f"sky_range must satisfy 0 ≤ low ≤ high, got {self.sky_range}")
        if not 0 <= self.gradient < 1:
            raise ValueError(f"gradient must lie in [0, 1), got {self.gradient}")
        lo, hi = self.temperature_range
        if not 1000 <= lo <= hi <= 40000:
            raise ValueError(
                f"temperature_range must lie within [1000, 40000] K, got {self.temperature_range}"
            )
        if not 0 <= self.exposure_ev <= 4:
            raise ValueError(f"exposure_ev must lie in [0, 4], got {self.exposure_ev}")


def temperature_rgb(kelvin: torch.Tensor) -> torch.Tensor:
    """Linear RGB of a black body at ``kelvin``, white-balanced to 6500 K, unit luminance.

    Planck's law sampled at the sRGB primaries' dominant wavelengths (R 611 nm, G 549 nm,
    B 464 nm) — coarse, but what matters here is the warm-to-cool range, not colorimetry.

    Args:
        kelvin: any shape ``[...]``.

    Returns:
        ``[..., 3]``.
    """
    wavelengths = torch.tensor([611e-9, 549e-9, 464e-9], dtype=torch.float64)
    c2 = 1.4388e-2  # second radiation constant, m·K

    def planck(t: torch.Tensor) -> torch.Tensor:
        return wavelengths**-5 / torch.expm1(c2 / (wavelengths * t.unsqueeze(-1)))

    rgb = planck(kelvin.to(torch.float64)) / planck(torch.tensor(6500.0, dtype=torch.float64))
    luminance = rgb @ torch.tensor([0.2126, 0.7152, 0.0722], dtype=torch.float64)
    return (rgb / luminance.unsqueeze(-1)).to(torch.float32)


def _uniform(generator: torch.Generator | None, lo: float, hi: float, shape=()) -> torch.Tensor:
    return lo + (hi - lo) * torch.rand(shape, generator=generator)


def _directions(n: int, generator: torch.Generator | None, max_polar: float) -> torch.Tensor:
    """``[n, 3]`` unit directions, cos θ uniform in [cos max_polar, 1] (uniform solid angle)."""
    cos_t = _uniform(generator, math.cos(max_polar), 1.0, (n,))
    phi = _uniform(generator, 0.0, 2 * math.pi, (n,))
    sin_t = (1 - cos_t**2).clamp_min(0).sqrt()
    return torch.stack([sin_t * torch.cos(phi), sin_t * torch.sin(phi), cos_t], -1)


def render_photo_lighting(
    svbrdf: Svbrdf,
    generator: torch.Generator | None = None,
    config: PhotoLightingConfig | None = None,
    *,
    noise: bool = True,
    bits: int | None = 8,
) -> torch.Tensor:
    """A synthetic photo of ``svbrdf`` under a lighting drawn from ``config``'s range.

    Args:
        svbrdf: ``[B, C, H, W]`` maps; every batch element gets its own lighting.
        generator: the source of every random draw (so a seed gives the same photo).
        config: the range of lightings (default :class:`PhotoLightingConfig`).
        noise, bits: passed to :func:`swatch.render.scenes.sensor`.

    Returns:
        Linear ``[B, 3, H, W]`` in [0, 1], after the sensor model.
    """
    cfg = config or PhotoLightingConfig()
    b, h, w = svbrdf.batch, svbrdf.height, svbrdf.width
    dtype, device = svbrdf.dtype, svbrdf.device
    images = []
    for i in range(b):
        m = svbrdf.index(i) if b > 1 else svbrdf
        k = int(torch.randint(1, cfg.max_lights + 1, (), generator=generator))
        dirs = _directions(k, generator, math.radians(cfg.max_polar_degrees))
        lo, hi = cfg.distance_range
        dist = torch.exp(_uniform(generator, math.log(lo), math.log(hi), (k, 1)))
        # Irradiance at the centre ∝ I / d²: scale each light so the lights together give the
        # input scene's, split at random between them.
        share = torch.rand(k, generator=generator) + 0.2
        share = share / share.sum()
        base = INPUT_LIGHT_INTENSITY / INPUT_LIGHT_DISTANCE**2
        colour = temperature_rgb(_uniform(generator, *cfg.temperature_range, (k,)))
        intensity = (share.unsqueeze(-1) * base * dist**2) * colour  # [k, 3]
        light = PointLight((dirs * dist).view(1, k, 3).to(device, dtype), intensity.view(1, k, 3))
        radiance = render_point_light(m, light).sum(1)

        sky_level = float(_uniform(generator, *cfg.sky_range)) * base
        if sky_level > 0:
            zenith = _directions(1, generator, math.radians(60)).view(1, 3, 1, 1).to(device, dtype)
            sky_colour = temperature_rgb(_uniform(generator, *cfg.temperature_range))
            facing = (1 + (m.normal * zenith).sum(1, keepdim=True)) / 2
            reflect = m.diffuse * (1 - m.specular) + m.specular
            radiance = (
                radiance
                + sky_level * sky_colour.view(1, 3, 1, 1).to(device, dtype) * facing * reflect
            )

        g = float(_uniform(generator, -cfg.gradient, cfg.gradient))
        angle = float(_uniform(generator, 0.0, 2 * math.pi))
        ys = torch.linspace(-1, 1, h, device=device, dtype=dtype).view(1, 1, h, 1)
        xs = torch.linspace(-1, 1, w, device=device, dtype=dtype).view(1, 1, 1, w)
        ramp = 1 + (g / 2) * (math.cos(angle) * xs + math.sin(angle) * ys)
        ev = float(_uniform(generator, -cfg.exposure_ev, cfg.exposure_ev))
        images.append(radiance * ramp * 2.0**ev)
    linear = torch.cat(images) if b > 1 else images[0]
    return sensor(linear, generator, noise=noise, bits=bits)
