"""The photo's light, as the patch method models it: one input-scene point light, a uniform
fill, an exposure, a linear gradient across the photo and the light's colour, fitted to the
photo's low-frequency shading (:func:`fit_light`), or a fixed set of guessed lights
(:func:`guessed_lights`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F

from swatch.maps import Svbrdf, luminance
from swatch.render.geometry import plane_grid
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
    """The photo's light as fitted: ``photo_c ≈ (render(position) + ambient · _BASE · albedo)
    × exp(log_exposure + white_balance_c + gradient · (x, y))``.

    Attributes:
        position: ``[x, y, z]`` of the input-scene point light.
        log_exposure: the shared exposure, in natural-log units.
        ambient: a uniform fill (sky, bounce light) in units of the input light's irradiance at
            the plane's centre, lighting each pixel's albedo.
        gradient: ``(gx, gy)``: the change of log light per plane unit along x and y (up): a
            smooth fall-off the point light does not explain.
        white_balance: per-channel log gains of the light's colour (mean zero).
        residual: RMS log-luminance error of the fit on the coarse photo (how much of its
            low-frequency shading the model leaves unexplained).
    """

    position: list[float]
    log_exposure: float
    ambient: float = 0.0
    gradient: tuple[float, float] = (0.0, 0.0)
    white_balance: tuple[float, float, float] = (0.0, 0.0, 0.0)
    residual: float = 0.0

    def to_dict(self) -> dict:
        return {
            "position": self.position,
            "log_exposure": self.log_exposure,
            "ambient": self.ambient,
            "gradient": list(self.gradient),
            "white_balance": list(self.white_balance),
            "residual": self.residual,
        }


def ambient_radiance(svbrdf: Svbrdf, level: float) -> torch.Tensor:
    """``[B, 3, H, W]`` radiance of a uniform fill of ``level`` (see :class:`FittedLight`)."""
    albedo = svbrdf.diffuse * (1 - svbrdf.specular) + svbrdf.specular
    return level * (INPUT_LIGHT_INTENSITY / INPUT_LIGHT_DISTANCE**2) * albedo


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


# Fill levels tried by the fit (× the input light's irradiance at the centre).
AMBIENT_LEVELS = (0.0, 0.1, 0.25, 0.5, 1.0, 2.0)
# Ridge weight on the gradient, per (plane unit)⁻¹ squared.
GRADIENT_PRIOR = 0.01
# A fill or a gradient is kept when it lowers the fit's error by at least this share.
MODEL_GAIN = 0.25


def _flat_materials(exemplars: list[Svbrdf], height: int, width: int) -> list[Svbrdf]:
    """Each exemplar's mean diffuse, roughness and specular over a flat ``height × width``."""
    flats = []
    for e in exemplars:
        flat = Svbrdf.constant(1, height, width)
        flat.diffuse[:] = e.diffuse.mean((2, 3), keepdim=True)
        flat.roughness[:] = e.roughness.mean((2, 3), keepdim=True)
        flat.specular[:] = e.specular.mean((2, 3), keepdim=True)
        flats.append(flat)
    return flats


def _refinements(position: torch.Tensor) -> torch.Tensor:
    """``position`` and a local grid around it: ±0.3 plane units across, ±20 % in height."""
    dx = torch.linspace(-0.3, 0.3, 13)
    dz = torch.linspace(0.8, 1.2, 5)
    gx, gy, gz = torch.meshgrid(dx, dx, dz, indexing="ij")
    grid = [position[0] + gx.flatten(), position[1] + gy.flatten(), position[2] * gz.flatten()]
    return torch.cat([position[None], torch.stack(grid, -1)])


def _simplest_good_model(errors: dict[str, float]) -> str:
    """The first model (simplest first) that no later one beats by :data:`MODEL_GAIN`."""
    names = list(errors)
    model = names[0]
    for name in names[1:]:
        if errors[name] < (1 - MODEL_GAIN) * errors[model]:
            model = name
    return model


def _colour_cast(
    target_rgb: torch.Tensor, lit: torch.Tensor, chosen: torch.Tensor, shading: torch.Tensor
) -> tuple[float, float, float]:
    """Per-channel log gains (mean zero) that the fit leaves between the photo ``target_rgb`` ``[3, n]`` and the flat materials ``lit``
    ``[E, 3, n]`` it chose per pixel (``chosen`` ``[n]``) under the fitted ``shading`` ``[n]``."""
    picked = lit.gather(0, chosen.view(1, 1, -1).expand(1, 3, -1))[0]  # [3, n]
    rest = (target_rgb - torch.log(picked + LOG_OFFSET) - shading[None]).mean(1)
    rest = rest - rest.mean()
    return tuple(float(v) for v in rest)


@torch.no_grad()
def fit_light(
    photo: torch.Tensor,
    exemplars: list[Svbrdf],
    size: int = 32,
    exposure_prior: float = 1.0,
    ambient: bool = True,
    gradient: bool = True,
    white_balance: bool = True,
) -> FittedLight:
    """The light that best explains the photo's low-frequency shading (:class:`FittedLight`).

    Every exemplar's mean maps make a flat material, rendered over the photo's plane at
    ``size`` pixels under candidate positions of the input-scene point light (polar angle 0–70°,
    three distances) and fill levels (:data:`AMBIENT_LEVELS`). Each coarse photo pixel is
    explained by the flat material that fits it best (a photo may show several materials), up
    to one exposure — pulled towards 1 by ``exposure_prior`` (the pipeline has already matched
    the exposure to the exemplars') — and a linear gradient of log light across the plane. Four
    models are fitted — the point light alone, with a fill, with a gradient, with both — and a
    richer one is kept only where it lowers the error by :data:`MODEL_GAIN`. The best position
    is refined on a finer grid around it; the light's colour is what is left per channel.

    Args:
        photo: linear ``[1, 3, H, W]``.
        exemplars: batch-1 materials.
        size: long side of the coarse photo compared.
        exposure_prior: weight pulling the exposure towards 1.
        ambient, gradient, white_balance: fit that part of the light (else it stays zero).

    Returns:
        The :class:`FittedLight`.
    """
    h, w = photo.shape[-2:]
    f = size / max(h, w)
    hs, ws = max(2, round(h * f)), max(2, round(w * f))
    small = F.interpolate(photo, size=(hs, ws), mode="area").clamp(0, 1)
    target = torch.log(luminance(small) + LOG_OFFSET)[0, 0]
    valid = (target > math.log(0.002 + LOG_OFFSET)) & (target < math.log(0.98 + LOG_OFFSET))
    if int(valid.sum()) < 4:
        valid = torch.ones_like(valid)
    target = target[valid]
    target_rgb = torch.log(small[0] + LOG_OFFSET)[:, valid]  # [3, n]
    grid = plane_grid(hs, ws)[0, :2][:, valid]  # [2, n] plane x, y (up)
    design = torch.cat([torch.ones(1, grid.shape[1]), grid]).T  # [n, 3]
    n = design.shape[0]
    # Normal equations of (1/n)·|c − A·θ|² + exposure_prior·θ₀² + GRADIENT_PRIOR·|θ₁,₂|².
    ridge = torch.diag(torch.tensor([exposure_prior, GRADIENT_PRIOR, GRADIENT_PRIOR]))
    solve_gradient = torch.linalg.inv(design.T @ design / n + ridge) @ design.T / n  # [3, n]
    solve_flat = torch.cat([design[:, :1].T / n / (1 + exposure_prior), torch.zeros(2, n)])
    flats = _flat_materials(exemplars, hs, ws)
    fills = [ambient_radiance(m, 1.0)[0][:, valid] for m in flats]  # [3, n] each
    # The light models tried, simplest first: (fill levels, solve matrix).
    fill_levels = AMBIENT_LEVELS[1:]
    models = {
        name: spec
        for name, spec, wanted in (
            ("point", ((0.0,), solve_flat), True),
            ("fill", (fill_levels, solve_flat), ambient),
            ("gradient", ((0.0,), solve_gradient), gradient),
            ("fill+gradient", (fill_levels, solve_gradient), ambient and gradient),
        )
        if wanted
    }

    def radiance(positions: torch.Tensor) -> torch.Tensor:
        """``[E, K, 3, n]`` point-light radiance of each flat material at the valid pixels."""
        light = point_light(positions, INPUT_LIGHT_INTENSITY)
        return torch.stack(
            [
                render_point_light(m, light, diffuse_boost=SKY_DOME_FACTOR)[0][..., valid]
                for m in flats
            ]
        )

    def explain(
        d: torch.Tensor, solve: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``d`` ``[E, K, n]`` log residuals → error ``[K]``, coefficients ``[K, 3]`` and the
        material each pixel takes ``[K, n]``."""
        coef = torch.zeros(d.shape[1], 3)
        for _ in range(3):  # alternate: best material per pixel, then exposure and gradient
            pred = coef @ design.T  # [K, n]
            # min(0).indices: argmin over a short leading dimension is ≈ 20× slower in torch.
            best = (d - pred[None]).abs().min(0, keepdim=True).indices
            coef = d.gather(0, best)[0] @ solve.T
        pred = coef @ design.T
        err = ((d - pred[None]) ** 2).min(0).values.mean(1)
        penalty = exposure_prior * coef[:, 0] ** 2 + GRADIENT_PRIOR * (coef[:, 1:] ** 2).sum(1)
        return err + penalty, coef, best[0]

    def score(rad: torch.Tensor, level: float, solve: torch.Tensor):
        fill = torch.stack(fills)[:, None] * level  # [E, 1, 3, n]
        r = torch.log(luminance((rad + fill).transpose(1, 2)).transpose(1, 2)[:, :, 0] + LOG_OFFSET)
        return explain(target - r, solve)

    best: dict[str, tuple] = {}
    pol, azi = torch.meshgrid(
        torch.arange(0.0, 71.0, 5.0), torch.arange(0.0, 360.0, 15.0), indexing="ij"
    )
    for distance in (0.6 * INPUT_LIGHT_DISTANCE, INPUT_LIGHT_DISTANCE, 2.0 * INPUT_LIGHT_DISTANCE):
        pos = _polar_positions(pol.flatten(), azi.flatten(), distance)
        rad = radiance(pos)
        for name, (levels, solve) in models.items():
            for level in levels:
                err, _, _ = score(rad, level, solve)
                i = int(err.argmin())
                if name not in best or err[i] < best[name][0]:
                    best[name] = (float(err[i]), pos[i], level)
    # A richer model is kept only where it explains clearly more of the shading: on a photo
    # under one point light a fill or a gradient fitted to texture costs matches.
    model = _simplest_good_model({name: b[0] for name, b in best.items()})
    solve = models[model][1]
    # Refine: a local grid of ±0.3 plane units and ±20 % height around the winner.
    _, p0, level = best[model]
    pos = _refinements(p0)
    rad = radiance(pos)
    err, coef, chosen = score(rad, level, solve)
    i = int(err.argmin())
    position, coef, chosen = pos[i], coef[i], chosen[i]
    # The residual without the priors' penalties.
    lit = rad[:, i] + torch.stack(fills) * level  # [E, 3, n]
    lum = torch.log(luminance(lit[..., None])[:, 0, :, 0] + LOG_OFFSET)  # [E, n]
    miss = (target - lum - coef @ design.T).gather(0, chosen[None])[0]
    residual = float(miss.square().mean().sqrt())
    # What the luminance fit leaves in each channel, at the chosen materials.
    balance = _colour_cast(target_rgb, lit, chosen, coef @ design.T) if white_balance else None
    return FittedLight(
        [float(v) for v in position],
        float(coef[0]),
        float(level),
        (float(coef[1]), float(coef[2])),
        balance or (0.0, 0.0, 0.0),
        residual,
    )
