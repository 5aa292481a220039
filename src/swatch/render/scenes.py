"""Scenes: the lights and cameras the networks see, composed from geometry, lights and BRDF.

* **Ambient input scene** (pre-training and fine-tuning inputs, docs/design.md §3.5): a point
  light at distance 2.197 with polar angle ≤ 45°, inverse-square falloff, intensity |N(5, 0.15)|
  times an exposure factor, the sky-dome approximation ρd ← ρd + 0.15·ρs, then sensor noise,
  clipping, sRGB encoding and 8-bit quantisation — the same path a real photo takes.
* **Flash input scene** (capture network, Deschaintre 2018): a light collocated with the camera.
* **Loss views**: 3 "diffuse" (independent directional light and view) and 6 "specular"
  (mirror configuration, shifted point light and viewer) configurations, docs/design.md §3.8.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from swatch.color import linear_to_srgb, quantize, srgb_to_linear
from swatch.errors import ParameterError
from swatch.maps import Svbrdf
from swatch.render.brdf import shade
from swatch.render.geometry import (
    CAMERA_DISTANCE,
    PlaneWindow,
    camera_position,
    directions_to,
    plane_grid,
)
from swatch.render.lights import PointLight, sample_hemisphere

INPUT_LIGHT_DISTANCE = 2.197
INPUT_LIGHT_INTENSITY = 5.0
SKY_DOME_FACTOR = 0.15
LOSS_LIGHT_INTENSITY = 1.5 * math.pi
# The flash scene is exposed so that a white Lambertian plane reads ≈ 1 at the image centre.
FLASH_INTENSITY = CAMERA_DISTANCE**2


def _normal(shape, generator, mean=0.0, std=1.0) -> torch.Tensor:
    return torch.randn(shape, generator=generator) * std + mean


def render_point_light(
    svbrdf: Svbrdf,
    light: PointLight,
    camera: torch.Tensor | None = None,
    diffuse_boost: float = 0.0,
    window: PlaneWindow | None = None,
) -> torch.Tensor:
    """Linear radiance of a plane lit by point lights and seen by a perspective camera.

    L = f · I · π / d² · max(0, n·l)  (docs/design.md §3.5; the π makes I the irradiance scale of a
    Lambertian white surface at unit distance).

    Args:
        svbrdf: ``[B, C, H, W]`` maps.
        light: K lights per batch element.
        camera: ``[B, K, 3]`` camera positions (default: the standard camera for every light).
        window: render the maps as a crop of a larger photo's plane (default: the whole plane).

    Returns:
        ``[B, K, 3, H, W]`` linear, unclipped radiance.
    """
    b, k = light.position.shape[:2]
    grid = plane_grid(svbrdf.height, svbrdf.width, svbrdf.device, svbrdf.dtype, window)
    if camera is None:
        camera = camera_position(b, svbrdf.device, svbrdf.dtype).unsqueeze(1).expand(b, k, 3)
    wi, dist2 = directions_to(light.position.to(svbrdf.device, svbrdf.dtype), grid)
    wo, _ = directions_to(camera.to(svbrdf.device, svbrdf.dtype), grid)
    f, n_dot_l = shade(svbrdf, wi, wo, diffuse_boost=diffuse_boost)
    intensity = light.intensity.to(svbrdf.device, svbrdf.dtype)[..., None, None]
    return f * n_dot_l * (intensity * math.pi / dist2)


def sensor(
    linear: torch.Tensor,
    generator: torch.Generator | None,
    noise: bool = True,
    bits: int | None = 8,
    gamma: float | None = None,
) -> torch.Tensor:
    """Camera sensor model: additive Gaussian noise σ = exp(N(ln 0.005, 0.3)), clipping to [0, 1],
    sRGB encoding and quantisation, then decoding back to linear (what a photo loader returns)."""
    x = linear
    if noise:
        sigma = math.exp(float(_normal((), generator, math.log(0.005), 0.3)))
        x = x + torch.randn(x.shape, generator=generator).to(x) * sigma
    x = x.clamp(0, 1)
    if bits is None:
        return x
    # Quantisation is a step function; pass gradients straight through it.
    encoded = linear_to_srgb(x, gamma)
    encoded = encoded + (quantize(encoded, bits) - encoded).detach()
    return srgb_to_linear(encoded, gamma)


def sample_input_light(
    batch: int, generator: torch.Generator | None, jitter: bool = False, augment: bool = True
) -> tuple[PointLight, torch.Tensor]:
    """Draw the ambient scene's light and camera for a batch: ``(PointLight, camera [B,1,3])``."""
    omega = sample_hemisphere(batch, generator, u1_max=0.5)
    position = INPUT_LIGHT_DISTANCE * omega
    camera = camera_position(batch)
    if jitter:  # pre-training only (docs/design.md §3.5)
        position = position + _normal((batch, 3), generator, std=0.01).clamp(-0.05, 0.05)
        camera = camera + _normal((batch, 3), generator, std=0.03).clamp(-0.05, 0.05)
    if augment:
        exposure = math.exp(float(_normal((), generator, std=0.05)))
        intensity = _normal((batch, 1), generator, INPUT_LIGHT_INTENSITY, 0.15).abs() * exposure
    else:
        intensity = torch.full((batch, 1), INPUT_LIGHT_INTENSITY)
    return PointLight(position.unsqueeze(1), intensity.unsqueeze(1)), camera.unsqueeze(1)


def render_input(
    svbrdf: Svbrdf,
    generator: torch.Generator | None = None,
    *,
    jitter: bool = False,
    augment: bool = True,
    noise: bool = True,
    bits: int | None = 8,
    gamma: float | None = None,
    light: PointLight | None = None,
    window: PlaneWindow | None = None,
) -> torch.Tensor:
    """The ambient input scene: a synthetic "photo" of the material, linear ``[B, 3, H, W]``.

    ``window`` renders the maps as a crop of a larger photo lit by the same scene (the light
    falloff and view angles that crop has in that photo) instead of as a whole plane.
    """
    camera = None
    if light is None:
        light, camera = sample_input_light(svbrdf.batch, generator, jitter=jitter, augment=augment)
    radiance = render_point_light(
        svbrdf, light, camera, diffuse_boost=SKY_DOME_FACTOR, window=window
    )[:, 0]
    return sensor(radiance, generator, noise=noise, bits=bits, gamma=gamma)


def render_flash_input(
    svbrdf: Svbrdf,
    generator: torch.Generator | None = None,
    *,
    jitter: bool = False,
    augment: bool = True,
    noise: bool = True,
    bits: int | None = 8,
    gamma: float | None = None,
) -> torch.Tensor:
    """The flash input scene (Deschaintre 2018): light collocated with the camera."""
    b = svbrdf.batch
    camera = camera_position(b)
    if jitter:
        camera = camera + _normal((b, 3), generator, std=0.03).clamp(-0.05, 0.05)
    intensity = torch.full((b, 1), FLASH_INTENSITY)
    if augment:
        intensity = intensity * _normal((b, 1), generator, 1.0, 0.1).abs()
    light = PointLight(camera.unsqueeze(1), intensity.unsqueeze(1))
    radiance = render_point_light(svbrdf, light, camera.unsqueeze(1))[:, 0]
    return sensor(radiance, generator, noise=noise, bits=bits, gamma=gamma)


SCENES = ("ambient", "flash")


def light_from(
    polar_deg: float,
    azimuth_deg: float,
    distance: float = INPUT_LIGHT_DISTANCE,
    intensity: float = INPUT_LIGHT_INTENSITY,
) -> PointLight:
    """One point light ``[1, 1, 3]`` in the direction (polar, azimuth) from the plane's centre,
    by default at the ambient input scene's distance and intensity."""
    t, p = math.radians(polar_deg), math.radians(azimuth_deg)
    pos = distance * torch.tensor(
        [math.sin(t) * math.cos(p), math.sin(t) * math.sin(p), math.cos(t)]
    )
    return PointLight(pos.view(1, 1, 3), torch.full((1, 1, 1), intensity))


def render_under(svbrdf: Svbrdf, light: PointLight) -> torch.Tensor:
    """Linear radiance ``[B, 3, H, W]`` under one point light seen by the standard camera: no
    sky term and no sensor (a clean relighting, as previews show it)."""
    if light.position.shape[1] != 1:
        raise ParameterError(
            "light", f"must hold one light per batch element, got {light.position.shape[1]}"
        )
    return render_point_light(svbrdf, light)[:, 0]


def render_scene_photo(
    svbrdf: Svbrdf,
    scene: str = "ambient",
    generator: torch.Generator | None = None,
    light_position: tuple[float, float, float] | None = None,
) -> torch.Tensor:
    """A synthetic photo of ``scene`` (``ambient`` or ``flash``), linear ``[B, 3, H, W]``.

    ``light_position`` replaces the scene's light by a point light at that position with the
    ambient scene's intensity; the ambient scene keeps its sky-dome term and both keep the
    sensor model (noise, clipping, 8-bit quantisation).
    """
    if scene not in SCENES:
        raise ParameterError("scene", f"must be ambient or flash, got {scene!r}")
    if light_position is None:
        render = render_input if scene == "ambient" else render_flash_input
        return render(svbrdf, generator)
    b = svbrdf.batch
    pos = torch.tensor(light_position).view(1, 1, 3).expand(b, 1, 3)
    point = PointLight(pos, torch.full((b, 1, 1), INPUT_LIGHT_INTENSITY))
    # The ambient scene adds the sky-dome term ρd + 0.15·ρs; a flash scene has none.
    boost = SKY_DOME_FACTOR if scene == "ambient" else 0.0
    return sensor(render_point_light(svbrdf, point, diffuse_boost=boost)[:, 0], generator)


@dataclass
class LossViews:
    """K light/view configurations per batch element for the rendering loss (docs/design.md §3.8).

    ``light`` and ``view`` are ``[B, K, 3]``: a direction where ``is_point`` is 0 (directional
    light, orthographic view) and a position where it is 1; ``is_point`` is ``[B, K, 1]``.
    """

    light: torch.Tensor
    view: torch.Tensor
    is_point: torch.Tensor

    @property
    def count(self) -> int:
        return self.light.shape[1]


def sample_loss_views(
    batch: int, generator: torch.Generator | None, n_diffuse: int = 3, n_specular: int = 6
) -> LossViews:
    """Draw the loss configurations: ``n_diffuse`` directional pairs and ``n_specular`` mirror pairs."""
    lights, views, point = [], [], []
    if n_diffuse:
        lights.append(
            sample_hemisphere(batch * n_diffuse, generator, 0.9).view(batch, n_diffuse, 3)
        )
        views.append(sample_hemisphere(batch * n_diffuse, generator, 0.9).view(batch, n_diffuse, 3))
        point.append(torch.zeros(batch, n_diffuse, 1))
    if n_specular:
        wv = sample_hemisphere(batch * n_specular, generator, 0.9).view(batch, n_specular, 3)
        wl = wv * torch.tensor([-1.0, -1.0, 1.0])
        shift = torch.rand(batch, n_specular, 3, generator=generator) * 2 - 1
        shift[..., 2] = 1e-4
        dv = torch.exp(_normal((batch, n_specular, 1), generator, 0.5, 0.75))
        dl = torch.exp(_normal((batch, n_specular, 1), generator, 0.5, 0.75))
        lights.append(wl * dl + shift)
        views.append(wv * dv + shift)
        point.append(torch.ones(batch, n_specular, 1))
    return LossViews(torch.cat(lights, 1), torch.cat(views, 1), torch.cat(point, 1))


def render_loss_views(svbrdf: Svbrdf, views: LossViews) -> torch.Tensor:
    """Render the loss configurations, ``[B, K, 3, H, W]`` linear radiance.

    L = f · 1.5π · max(0, n·l) / max(l_z, 0.001): no distance falloff, and the division by the
    light's cosine to the plane normalises the irradiance of a flat surface (docs/design.md §3.8).
    """
    grid = plane_grid(svbrdf.height, svbrdf.width, svbrdf.device, svbrdf.dtype).unsqueeze(1)
    w = views.is_point.to(svbrdf.device, svbrdf.dtype)[..., None, None]

    def directions(v: torch.Tensor) -> torch.Tensor:
        d = v.to(svbrdf.device, svbrdf.dtype)[..., None, None] - w * grid
        return d * torch.rsqrt((d * d).sum(2, keepdim=True).clamp_min(1e-12))

    wi = directions(views.light)
    wo = directions(views.view)
    f, n_dot_l = shade(svbrdf, wi, wo)
    return f * n_dot_l * (LOSS_LIGHT_INTENSITY / wi[:, :, 2:3].clamp_min(1e-3))


def novel_light_views(batch: int = 1, device=None, dtype=torch.float32) -> PointLight:
    """Nine fixed point lights for re-rendering metrics: overhead, 4 at 25° and 4 at 50° polar
    angle (azimuths offset by 45° between the rings), distance 2.197, intensity 5; none of them is
    drawn by the training scene's sampler with probability one."""
    dirs = [(0.0, 0.0)]
    dirs += [(25.0, 45.0 + 90.0 * i) for i in range(4)]
    dirs += [(50.0, 90.0 * i) for i in range(4)]
    pos = []
    for theta, phi in dirs:
        t, p = math.radians(theta), math.radians(phi)
        pos.append([math.sin(t) * math.cos(p), math.sin(t) * math.sin(p), math.cos(t)])
    position = INPUT_LIGHT_DISTANCE * torch.tensor(pos, device=device, dtype=dtype)
    intensity = torch.full((9, 1), INPUT_LIGHT_INTENSITY, device=device, dtype=dtype)
    return PointLight(position.expand(batch, 9, 3).clone(), intensity.expand(batch, 9, 1).clone())
