"""The Cook-Torrance BRDF of the paper (docs/design.md §3.3): GGX D with α = r², Smith–Schlick G
with k = α/2 (the 1/(n·l · n·v) of Cook-Torrance folded in), Schlick Fresnel, and the energy split
f_d = ρd(1−ρs)/π.

Functions broadcast over any leading dimensions; the vector/channel axis is ``-3`` and pixels are
the last two axes, so maps ``[B, 1, C, H, W]`` combine with K light/view directions
``[B, K, 3, H, W]`` (or ``[B, K, 3, 1, 1]`` for directional ones).
"""

from __future__ import annotations

import torch

from swatch.maps import Svbrdf

# Clamps from the authors' implementation (docs/design.md §3.4): keep denominators away from zero.
_DENOM_EPS = 1e-3
MIN_ROUGHNESS = 1e-3


def _dot(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    return (a * b).sum(-3, keepdim=True)


def ggx_distribution(n_dot_h: torch.Tensor, alpha: torch.Tensor) -> torch.Tensor:
    """GGX / Trowbridge-Reitz normal distribution D(h); ∫ D(h)(n·h) dω_h = 1."""
    a2 = alpha * alpha
    # (n·h)²(α²−1)+1 ≥ α² for n·h ≤ 1, so flooring at α² only absorbs rounding (n·h a hair above
    # 1) and keeps D normalised. The reference floors at 1e-3 instead, which cuts the peak for
    # r < 0.18 and leaves ∫D(n·h)dω = 0.19 at r = 0.1 (tests/render/test_brdf.py).
    a2 = torch.as_tensor(a2, dtype=n_dot_h.dtype, device=n_dot_h.device)
    denom = torch.maximum(n_dot_h * n_dot_h * (a2 - 1) + 1, a2)
    return a2 / (torch.pi * denom * denom)


def schlick_fresnel(v_dot_h: torch.Tensor, f0: torch.Tensor) -> torch.Tensor:
    """Schlick's approximation F = F0 + (1−F0)(1−v·h)^5 (exactly F0 at normal incidence).

    The reference code uses UE4's spherical-Gaussian fit of the same curve, which differs by
    ≤ 2e-4 at normal incidence; the exact form makes F(0°) = F0 testable.
    """
    m = (1 - v_dot_h).clamp(0, 1)
    m2 = m * m
    return f0 + (1 - f0) * (m2 * m2 * m)


def smith_schlick_visibility(
    n_dot_l: torch.Tensor, n_dot_v: torch.Tensor, alpha: torch.Tensor
) -> torch.Tensor:
    """G / (n·l · n·v) for Smith–Schlick with k = α/2."""
    k = alpha / 2
    g1l = 1 / (n_dot_l * (1 - k) + k).clamp_min(_DENOM_EPS)
    g1v = 1 / (n_dot_v * (1 - k) + k).clamp_min(_DENOM_EPS)
    return g1l * g1v


def cook_torrance(
    normal: torch.Tensor,
    diffuse: torch.Tensor,
    specular: torch.Tensor,
    roughness: torch.Tensor,
    wi: torch.Tensor,
    wo: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor]:
    """BRDF value f(wi, wo) and the cosine n·wi, broadcast over leading dimensions.

    Args:
        normal: unit normals, channel axis -3 of size 3.
        diffuse, specular: linear albedos (3 channels).
        roughness: perceptual roughness (1 channel); α = r², floored at 1e-3.
        wi, wo: unit directions to the light and to the viewer.

    Returns:
        ``(f, n_dot_l)`` where ``f`` has 3 channels and ``n_dot_l`` is clamped at 0.
    """
    h = wi + wo
    h = h * torch.rsqrt(_dot(h, h).clamp_min(1e-12))
    n_dot_l = _dot(normal, wi).clamp_min(0)
    n_dot_v = _dot(normal, wo).clamp_min(0)
    n_dot_h = _dot(normal, h).clamp_min(0)
    v_dot_h = _dot(wo, h).clamp_min(0)
    alpha = roughness.clamp_min(MIN_ROUGHNESS) ** 2
    d = ggx_distribution(n_dot_h, alpha)
    f = schlick_fresnel(v_dot_h, specular)
    g = smith_schlick_visibility(n_dot_l, n_dot_v, alpha)
    f_spec = f * d * g / 4
    f_diff = diffuse * (1 - specular) / torch.pi
    return f_diff + f_spec, n_dot_l


def shade(
    svbrdf: Svbrdf, wi: torch.Tensor, wo: torch.Tensor, diffuse_boost: float = 0.0
) -> tuple[torch.Tensor, torch.Tensor]:
    """Evaluate :func:`cook_torrance` for K light/view pairs of a batched material.

    Args:
        svbrdf: maps ``[B, C, H, W]``.
        wi, wo: ``[B, K, 3, H, W]`` or ``[B, K, 3, 1, 1]``.
        diffuse_boost: the paper's sky-dome approximation ρd ← ρd + c·ρs (input renders only).

    Returns:
        ``(f [B, K, 3, H, W], n_dot_l [B, K, 1, H, W])``.
    """
    diffuse = (
        svbrdf.diffuse if diffuse_boost == 0 else svbrdf.diffuse + diffuse_boost * svbrdf.specular
    )
    return cook_torrance(
        svbrdf.normal.unsqueeze(1),
        diffuse.unsqueeze(1),
        svbrdf.specular.unsqueeze(1),
        svbrdf.roughness.unsqueeze(1),
        wi,
        wo,
    )
