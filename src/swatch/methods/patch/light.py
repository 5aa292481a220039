"""The photo's light, as the patch method models it: one input-scene point light and an
exposure, fitted to the photo's low-frequency shading (:func:`fit_light`), or a fixed set of
guessed lights (:func:`guessed_lights`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F

from swatch.maps import Svbrdf, luminance
from swatch.render.lights import PointLight
from swatch.render.scenes import (
    INPUT_LIGHT_DISTANCE,
    INPUT_LIGHT_INTENSITY,
    SKY_DOME_FACTOR,
    render_point_light,
)

# Offset of the log image: keeps 8-bit shadows (≈ 1/255 after sRGB decoding) from dominating.
LOG_OFFSET = 1.0 / 128


@dataclass(frozen=True)
class FittedLight:
    """The photo's light as fitted: ``photo ≈ render(position) × exp(log_exposure)``.

    Attributes:
        position: ``[x, y, z]`` of the input-scene point light.
        log_exposure: the shared exposure, in natural-log units.
    """

    position: list[float]
    log_exposure: float

    def to_dict(self) -> dict:
        return {"position": self.position, "log_exposure": self.log_exposure}


def point_light(position: torch.Tensor, intensity: float) -> PointLight:
    return PointLight(
        position.view(1, -1, 3).float(), torch.full((1, position.numel() // 3, 1), intensity)
    )


def _polar_positions(
    polar_deg: torch.Tensor, azimuth_deg: torch.Tensor, distance: float
) -> torch.Tensor:
    t, p = torch.deg2rad(polar_deg), torch.deg2rad(azimuth_deg)
    return distance * torch.stack([t.sin() * p.cos(), t.sin() * p.sin(), t.cos()], -1)


def guessed_lights(count: int, polar_deg: float) -> torch.Tensor:
    """Positions ``[1 + count, 3]``: the input scene's light straight above the plane and
    ``count`` more at ``polar_deg`` on a ring (all at the input scene's distance)."""
    polar = torch.tensor([0.0] + [polar_deg] * count)
    azimuth = torch.tensor([0.0] + [360.0 * i / max(count, 1) for i in range(count)])
    return _polar_positions(polar, azimuth, INPUT_LIGHT_DISTANCE)


def _log_luminance(linear: torch.Tensor) -> torch.Tensor:
    return torch.log(luminance(linear.clamp(0, 1)) + LOG_OFFSET)


@torch.no_grad()
def fit_light(
    photo: torch.Tensor, exemplars: list[Svbrdf], size: int = 32, exposure_prior: float = 1.0
) -> FittedLight:
    """The input-scene point light that best explains the photo's low-frequency shading.

    Every exemplar's mean maps make a flat material, rendered over the photo's plane at
    ``size`` pixels under candidate positions (polar angle 0–70°, three distances). Each
    coarse photo pixel is explained by the flat material that fits it best (a photo may show
    several materials), up to one exposure shared by the photo, pulled towards 1 by
    ``exposure_prior`` (the pipeline has already matched the exposure to the exemplars'). The
    best position is refined on a finer grid around it.

    Returns:
        The :class:`FittedLight`.
    """
    h, w = photo.shape[-2:]
    f = size / max(h, w)
    hs, ws = max(2, round(h * f)), max(2, round(w * f))
    target = _log_luminance(F.interpolate(photo, size=(hs, ws), mode="area"))[0, 0]
    valid = (target > math.log(0.002 + LOG_OFFSET)) & (target < math.log(0.98 + LOG_OFFSET))
    if int(valid.sum()) < 4:
        valid = torch.ones_like(valid)
    target = target[valid]
    flats = []
    for e in exemplars:
        flat = Svbrdf.constant(1, hs, ws)
        flat.diffuse[:] = e.diffuse.mean((2, 3), keepdim=True)
        flat.roughness[:] = e.roughness.mean((2, 3), keepdim=True)
        flat.specular[:] = e.specular.mean((2, 3), keepdim=True)
        flats.append(flat)

    def score(positions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        light = point_light(positions, INPUT_LIGHT_INTENSITY)
        # [E, K, n]: log luminance of each flat material under each light at the valid pixels
        r = torch.stack(
            [
                torch.log(
                    luminance(render_point_light(m, light, diffuse_boost=SKY_DOME_FACTOR)[0])
                    + LOG_OFFSET
                )[:, 0][:, valid]
                for m in flats
            ]
        )
        d = target - r
        offset = torch.zeros(d.shape[1])
        for _ in range(3):  # alternate: best material per pixel, then the shared exposure
            best = (d - offset[None, :, None]).abs().argmin(0, keepdim=True)
            chosen = d.gather(0, best)[0]  # [K, n]
            offset = chosen.mean(1) / (1 + exposure_prior)
        err = ((d - offset[None, :, None]) ** 2).min(0).values.mean(1)
        return err + exposure_prior * offset**2, offset

    best = None
    for distance in (0.6 * INPUT_LIGHT_DISTANCE, INPUT_LIGHT_DISTANCE, 2.0 * INPUT_LIGHT_DISTANCE):
        pol, azi = torch.meshgrid(
            torch.arange(0.0, 71.0, 5.0), torch.arange(0.0, 360.0, 15.0), indexing="ij"
        )
        pos = _polar_positions(pol.flatten(), azi.flatten(), distance)
        err, off = score(pos)
        i = int(err.argmin())
        if best is None or err[i] < best[0]:
            best = (float(err[i]), pos[i], float(off[i]))
    # Refine: a local grid of ±0.3 plane units and ±20 % height around the winner.
    _, p0, _ = best
    dx = torch.linspace(-0.3, 0.3, 13)
    dz = torch.linspace(0.8, 1.2, 5)
    gx, gy, gz = torch.meshgrid(dx, dx, dz, indexing="ij")
    pos = torch.stack([p0[0] + gx.flatten(), p0[1] + gy.flatten(), p0[2] * gz.flatten()], -1)
    err, off = score(pos)
    i = int(err.argmin())
    if err[i] < best[0]:
        best = (float(err[i]), pos[i], float(off[i]))
    return FittedLight([float(v) for v in best[1]], best[2])
