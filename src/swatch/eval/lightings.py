"""Photo lightings that no network saw in training, for the unseen-lighting evaluations.

Each lies outside both the input scene (one near-axis point light) and the range fine-tuning
draws from (:class:`swatch.render.photo_lighting.PhotoLightingConfig`: at least one light within
70° of the normal, sky at most 0.35 of the light):

* ``raking``: one warm lamp at 78–82° from the normal — the raking light photographers use to
  show relief — plus a weak cool fill from the sky;
* ``overcast``: an overcast sky alone (no direct light), its zenith tilted 20–40° off the
  normal, with a vertical fall-off of the light across the surface, as on a façade under cloud;
* ``soft``: a room's many soft lights — five lamps of 2700–6500 K spread over the hemisphere up to
  75° from the normal, each a cluster of four points (a soft shadow and a broad highlight), a
  fill from the sky and a linear gradient of the light (±30 %) across the surface in a random
  direction.

Both are normalised to about the input scene's mean radiance, so they differ in the direction,
spread and colour of the light, not in exposure (the evaluation runs without exposure matching).
"""

from __future__ import annotations

import math

import torch

from swatch.maps import Svbrdf
from swatch.render.lights import PointLight
from swatch.render.photo_lighting import temperature_rgb
from swatch.render.scenes import (
    INPUT_LIGHT_DISTANCE,
    INPUT_LIGHT_INTENSITY,
    render_point_light,
    sensor,
)

UNSEEN_LIGHTINGS = ("raking", "overcast", "soft")
_BASE = INPUT_LIGHT_INTENSITY / INPUT_LIGHT_DISTANCE**2  # irradiance scale at the plane's centre


def _uniform(generator: torch.Generator, lo: float, hi: float) -> float:
    return lo + (hi - lo) * float(torch.rand((), generator=generator))


def _sky(svbrdf: Svbrdf, zenith: torch.Tensor, level: float, kelvin: float) -> torch.Tensor:
    """Reflected radiance of a sky S(n) = level · (1 + n·zenith) / 2 (first-order BRDF)."""
    facing = (1 + (svbrdf.normal * zenith.view(1, 3, 1, 1)).sum(1, keepdim=True)) / 2
    colour = temperature_rgb(torch.tensor(kelvin)).view(1, 3, 1, 1)
    return level * colour * facing * (svbrdf.diffuse * (1 - svbrdf.specular) + svbrdf.specular)


def render_raking(svbrdf: Svbrdf, generator: torch.Generator) -> torch.Tensor:
    """One warm lamp at a grazing angle plus a weak cool sky; see the module docstring."""
    theta = math.radians(_uniform(generator, 78, 82))
    phi = _uniform(generator, 0, 2 * math.pi)
    distance = 4.0
    direction = torch.tensor(
        [math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), math.cos(theta)]
    )
    # A grazing light's irradiance on the plane is cos θ of a frontal one's: raise the lamp so
    # the photo is not merely dark.
    level = 1.0 * _BASE / math.cos(theta)
    colour = temperature_rgb(torch.tensor(_uniform(generator, 2700, 3200)))
    light = PointLight(
        (direction * distance).view(1, 1, 3), (level * distance**2 * colour).view(1, 1, 3)
    )
    radiance = render_point_light(svbrdf, light)[:, 0]
    zenith = torch.tensor([0.0, 0.0, 1.0])
    radiance = radiance + _sky(svbrdf, zenith, 0.08 * _BASE, 9000.0)
    return sensor(radiance, generator)


def render_overcast(svbrdf: Svbrdf, generator: torch.Generator) -> torch.Tensor:
    """A tilted overcast sky alone with a vertical fall-off; see the module docstring."""
    tilt = math.radians(_uniform(generator, 20, 40))
    phi = _uniform(generator, 0, 2 * math.pi)
    zenith = torch.tensor(
        [math.sin(tilt) * math.cos(phi), math.sin(tilt) * math.sin(phi), math.cos(tilt)]
    )
    radiance = _sky(svbrdf, zenith, 1.0 * _BASE, _uniform(generator, 6500, 7500))
    fall_off = torch.linspace(1.15, 0.8, svbrdf.height).view(1, 1, -1, 1)
    return sensor(radiance * fall_off, generator)


def render_soft(svbrdf: Svbrdf, generator: torch.Generator) -> torch.Tensor:
    """Five soft coloured lamps, a sky fill and a gradient across the surface; see the module
    docstring."""
    positions, intensities = [], []
    for _ in range(5):
        theta = math.radians(_uniform(generator, 0, 75))
        phi = _uniform(generator, 0, 2 * math.pi)
        distance = _uniform(generator, 2.0, 4.0)
        centre = distance * torch.tensor(
            [math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), math.cos(theta)]
        )
        colour = temperature_rgb(torch.tensor(_uniform(generator, 2700, 6500)))
        # Each lamp contributes about a quarter of (times its cosine) the input scene's irradiance at the centre.
        level = _uniform(generator, 0.5, 1.5) * 0.25 * _BASE * distance**2 / 4
        for _ in range(4):
            positions.append(centre + (torch.rand(3, generator=generator) - 0.5) * 0.5 * distance)
            intensities.append(level * colour)
    light = PointLight(torch.stack(positions).view(1, -1, 3), torch.stack(intensities)[None])
    radiance = render_point_light(svbrdf, light).sum(1)
    radiance = radiance + _sky(svbrdf, torch.tensor([0.0, 0.0, 1.0]), 0.25 * _BASE, 7000.0)
    angle = _uniform(generator, 0, 2 * math.pi)
    ys = torch.linspace(-1, 1, svbrdf.height).view(1, 1, -1, 1)
    xs = torch.linspace(-1, 1, svbrdf.width).view(1, 1, 1, -1)
    ramp = 1 + 0.3 * (math.cos(angle) * xs + math.sin(angle) * ys)
    return sensor(radiance * ramp, generator)


def render_unseen(name: str, svbrdf: Svbrdf, generator: torch.Generator) -> torch.Tensor:
    """The photo of ``svbrdf`` under the unseen lighting ``name`` (one of UNSEEN_LIGHTINGS).

    Raises:
        ValueError: ``name`` is not one of them.
    """
    if name == "raking":
        return render_raking(svbrdf, generator)
    if name == "overcast":
        return render_overcast(svbrdf, generator)
    if name == "soft":
        return render_soft(svbrdf, generator)
    raise ValueError(f"lighting must be one of {UNSEEN_LIGHTINGS}, got {name!r}")
