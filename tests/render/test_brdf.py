"""Tests for the Cook-Torrance BRDF of :mod:`swatch.render.brdf` (docs/design.md §3.3).

The integrals are computed by deterministic quadrature in float64, so the measured values are
reproducible; they are quoted in the docstrings (measured with torch 2.13 CPU).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from swatch.maps import Svbrdf
from swatch.render.brdf import cook_torrance, ggx_distribution, schlick_fresnel, shade

F64 = torch.float64


def _t(x) -> torch.Tensor:
    return torch.as_tensor(np.asarray(x), dtype=F64)


# --------------------------------------------------------------------------- D
def _theta_nodes(alpha: float, order: int = 32) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes on [0, π/2] in panels that double from α/8, so the narrow peak of a
    smooth GGX lobe (width ≈ α in θ) is resolved as well as the tail."""
    edges = [0.0]
    w = alpha / 8
    while w < math.pi / 2:
        edges.append(w)
        w *= 2
    edges.append(math.pi / 2)
    x, wt = np.polynomial.legendre.leggauss(order)
    theta = np.concatenate(
        [(b - a) / 2 * x + (b + a) / 2 for a, b in zip(edges[:-1], edges[1:], strict=True)]
    )
    weight = np.concatenate([(b - a) / 2 * wt for a, b in zip(edges[:-1], edges[1:], strict=True)])
    return theta, weight


@pytest.mark.parametrize("roughness", [0.1, 0.3, 0.5, 0.8, 1.0])
def test_ggx_is_normalised(roughness):
    """∫ D(h)(n·h) dω_h = 1 with α = r², integrated over the hemisphere (θ by Gauss-Legendre
    panels, φ by the midpoint rule; D is isotropic, so φ only checks that nothing depends on it).

    Measured: |∫ − 1| < 2e-13 for every r here. Before the fix in ggx_distribution (the
    reference's 1e-3 floor on the denominator) the integral was 0.190 at r = 0.1.
    """
    alpha = roughness**2
    theta, w_theta = _theta_nodes(alpha)
    phi = (np.arange(16) + 0.5) / 16 * 2 * math.pi
    th, ph = np.meshgrid(theta, phi, indexing="ij")
    h = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)])
    n = np.array([0.0, 0.0, 1.0])
    n_dot_h = _t(np.einsum("i,ijk->jk", n, h))
    d = ggx_distribution(n_dot_h, _t(alpha)).numpy()
    integrand = d * np.cos(th) * np.sin(th)  # D (n·h) sinθ
    integral = float(np.sum(integrand * w_theta[:, None]) * (2 * math.pi / len(phi)))
    assert integral == pytest.approx(1.0, abs=1e-6)


def test_ggx_peak_and_known_value():
    for r in (0.05, 0.3, 1.0):
        a = r * r
        assert float(ggx_distribution(_t(1.0), _t(a))) == pytest.approx(
            1 / (math.pi * a * a), rel=1e-12
        )
    # n·h = cos 30°, α = 0.25: α²/(π((n·h)²(α²−1)+1)²) by hand.
    mu2, a2 = 0.75, 0.0625
    expected = a2 / (math.pi * (mu2 * (a2 - 1) + 1) ** 2)
    assert float(ggx_distribution(_t(math.sqrt(mu2)), _t(0.25))) == pytest.approx(
        expected, rel=1e-12
    )


def test_ggx_is_finite_for_the_smoothest_material_in_float32():
    # n·h rounded a hair above 1 must not produce a negative/zero denominator.
    d = ggx_distribution(torch.tensor([1.0, 1.0000001, 0.9999999]), torch.tensor(1e-6))
    assert bool(torch.isfinite(d).all()) and bool((d > 0).all())


# --------------------------------------------------------------------------- F
def test_fresnel_at_normal_incidence_equals_f0():
    f0 = torch.rand(3, 5, generator=torch.Generator().manual_seed(0), dtype=F64)
    torch.testing.assert_close(schlick_fresnel(torch.ones_like(f0), f0), f0, rtol=0, atol=0)
    # ... and 1 at grazing incidence, with Schlick's (1 − cos)^5 in between.
    torch.testing.assert_close(schlick_fresnel(torch.zeros_like(f0), f0), torch.ones_like(f0))
    c = 0.6
    torch.testing.assert_close(
        schlick_fresnel(torch.full_like(f0, c), f0), f0 + (1 - f0) * (1 - c) ** 5
    )


def test_full_brdf_at_normal_incidence_by_hand():
    """wi = wo = n: h = n, F = ρs, G' = 1, D = 1/(πα²) → f = ρd(1−ρs)/π + ρs/(4πα²)."""
    rd, rs, r = 0.6, 0.25, 0.4
    a = r * r
    n = _t([0, 0, 1.0]).view(3, 1, 1)
    f, n_dot_l = cook_torrance(
        n, _t([rd] * 3).view(3, 1, 1), _t([rs] * 3).view(3, 1, 1), _t([r]).view(1, 1, 1), n, n
    )
    expected = rd * (1 - rs) / math.pi + rs / (4 * math.pi * a * a)
    torch.testing.assert_close(f.flatten(), _t([expected] * 3), rtol=1e-12, atol=0)
    assert float(n_dot_l) == 1.0


# --------------------------------------------------------------------------- reciprocity
def _random_unit(shape, gen, upper=True) -> torch.Tensor:
    v = torch.randn(*shape, generator=gen, dtype=F64)
    if upper:
        v[..., 2, :, :] = v[..., 2, :, :].abs() + 0.05
    return v / v.norm(dim=-3, keepdim=True)


def test_reciprocity():
    gen = torch.Generator().manual_seed(1)
    shape = (4, 3, 16, 16)
    n = _random_unit(shape, gen)
    wi, wo = _random_unit(shape, gen), _random_unit(shape, gen)
    rd = torch.rand(4, 3, 16, 16, generator=gen, dtype=F64)
    rs = torch.rand(4, 3, 16, 16, generator=gen, dtype=F64)
    r = torch.rand(4, 1, 16, 16, generator=gen, dtype=F64) * 0.95 + 0.05
    f_io, _ = cook_torrance(n, rd, rs, r, wi, wo)
    f_oi, _ = cook_torrance(n, rd, rs, r, wo, wi)
    torch.testing.assert_close(f_io, f_oi, rtol=1e-12, atol=1e-12)
    # Not trivially symmetric: the two cosines really differ on most samples.
    assert float(((n * wi).sum(-3) - (n * wo).sum(-3)).abs().mean()) > 0.1


def test_shade_applies_the_sky_dome_boost():
    m = Svbrdf.constant(1, 2, 2, diffuse=0.3, specular=0.2, roughness=0.5, dtype=F64)
    wi = _t([0.3, 0.0, math.sqrt(1 - 0.09)]).view(1, 1, 3, 1, 1)
    wo = _t([0.0, 0.0, 1.0]).view(1, 1, 3, 1, 1)
    f0, _ = shade(m, wi, wo)
    f1, _ = shade(m, wi, wo, diffuse_boost=0.15)
    torch.testing.assert_close(f1 - f0, torch.full_like(f0, 0.15 * 0.2 * (1 - 0.2) / math.pi))


# --------------------------------------------------------------------------- energy
def directional_albedo(
    roughness: float,
    theta_v_deg: np.ndarray,
    rho_s: np.ndarray,
    rho_d: float,
    n_xi: int = 192,
    n_phi: int = 48,
) -> np.ndarray:
    """Directional-hemispherical reflectance R(wo) = ∫ f(wi, wo) (n·wi) dω_i of the renderer's BRDF.

    Integrated over the half vector with the GGX-warped grid cos²θ_h = (1−ξ)/(1+(α²−1)ξ)
    (midpoint rule in ξ and φ), whose density D(h)(n·h) absorbs the narrow lobe, and the Jacobian
    dω_i = 4(wo·h) dω_h. The pdf is the textbook GGX written here, independent of the code under
    test. The diffuse lobe (full BRDF minus the ρd = 0 BRDF) is integrated on a cosine-weighted
    grid. Doubling both grids changes no reported digit. Returns ``R[len(theta), len(rho_s)]``.
    """
    a2 = roughness**4
    xi = (np.arange(n_xi) + 0.5) / n_xi
    phi = (np.arange(n_phi) + 0.5) / n_phi * 2 * math.pi
    xx, pp = np.meshgrid(xi, phi, indexing="ij")
    cos2 = (1 - xx) / (1 + (a2 - 1) * xx)
    ct, st = np.sqrt(cos2), np.sqrt(1 - cos2)
    h = np.stack([st * np.cos(pp), st * np.sin(pp), ct])  # [3, ξ, φ]
    pdf = a2 / (math.pi * ((a2 - 1) * cos2 + 1) ** 2) * ct
    tv = np.radians(theta_v_deg)
    v = np.stack([np.sin(tv), np.zeros_like(tv), np.cos(tv)], -1)  # [T, 3]
    v_dot_h = np.einsum("ti,ijk->tjk", v, h)
    wi = 2 * v_dot_h[:, None] * h[None] - v[:, :, None, None]  # mirror of v about h, [T, 3, ξ, φ]
    valid = (wi[:, 2] > 0) & (v_dot_h > 0)
    n = _t([0.0, 0.0, 1.0]).view(1, 1, 3, 1, 1)
    rs = _t(rho_s).view(1, -1, 1, 1, 1).expand(1, -1, 3, 1, 1)  # [1, S, 3, 1, 1]
    rough = _t([roughness]).view(1, 1, 1, 1, 1)
    wo = _t(v).view(-1, 1, 3, 1, 1)  # [T, 1, 3, 1, 1]

    def brdf(rd: float, w: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        return cook_torrance(n, torch.full_like(rs, rd), rs, rough, _t(w), wo)

    # Specular lobe (ρd = 0) on the half-vector grid: E[f·(n·wi)·4(wo·h)/pdf(h)].
    f_spec, n_dot_l = brdf(0.0, wi[:, None])
    g = (f_spec * n_dot_l)[:, :, 0].numpy() * (4 * np.abs(v_dot_h) / pdf)[:, None]
    spec = np.where(valid[:, None], g, 0.0).mean((-1, -2))
    # Diffuse lobe (full minus specular) on a cosine-weighted grid: E[f·π].
    u = (np.arange(64) + 0.5) / 64
    uu, pc = np.meshgrid(u, phi, indexing="ij")
    wi_c = np.stack([np.sqrt(uu) * np.cos(pc), np.sqrt(uu) * np.sin(pc), np.sqrt(1 - uu)])
    f_full, _ = brdf(rho_d, wi_c)
    f_lobe, _ = brdf(0.0, wi_c)
    diffuse = ((f_full - f_lobe)[:, :, 0].numpy() * math.pi).mean((-1, -2))
    return spec + diffuse


ROUGHNESS = [0.1, 0.2, 0.3, 0.5, 0.8, 1.0]
RHO_S = np.array([0.0, 0.02, 0.04, 0.1, 0.25, 0.5, 0.75, 1.0])


def test_quadrature_is_accurate():
    """Guard the integrator itself: a pure mirror-like lobe with F = 1 at r = 1 has the closed
    form 1 − ln 2 at normal view (D = 1/π, G1(l) = 2 n·l/(1+n·l)); the Lambertian part gives ρd."""
    r = directional_albedo(1.0, np.array([0.0]), np.array([1.0]), rho_d=0.0)
    assert float(r[0, 0]) == pytest.approx(1 - math.log(2), abs=1e-4)
    r = directional_albedo(0.5, np.array([0.0, 60.0]), np.array([0.0]), rho_d=0.7)
    spec_only = directional_albedo(0.5, np.array([0.0, 60.0]), np.array([0.0]), rho_d=0.0)
    np.testing.assert_allclose(r - spec_only, 0.7, atol=1e-9)


def test_specular_lobe_never_gains_energy():
    """ρd = 0: R ≤ 1 at every roughness and view angle up to 89°.

    Smith–Schlick with k = α/2 is below the exact Smith G1 for GGX (the square root in the
    exact form is convex, so it lies under Schlick's chord), so the lobe loses energy.
    Measured maximum: 0.99999 (ρs = 1, r = 0.1, θv = 0°); at r = 1 and θv = 0 it is
    1 − ln 2 = 0.307 (single scattering only). Tolerance 1e-4 covers the quadrature (3e-6 on
    the closed form below).
    """
    worst = 0.0
    for r in ROUGHNESS:
        worst = max(
            worst, float(directional_albedo(r, np.array([0.0, 30, 60, 80, 89]), RHO_S, 0.0).max())
        )
    assert worst <= 1 + 1e-4, worst


def test_full_brdf_energy_bound_up_to_45_degrees():
    """White furnace, ρd = 1, ρs ∈ [0, 1], f_d = ρd(1−ρs)/π: R ≤ 1 + 5e-3 for θv ≤ 45°.

    The paper's energy split removes the constant ρs from the diffuse lobe but Schlick adds
    (1−ρs)(1−v·h)^5 on top, so the sum *gains* energy away from normal view; the gain is
    largest at ρs = 0. Measured maxima of R over r ∈ {0.1 … 1} and ρs ∈ [0, 1]:
    1.00004 at 0°, 1.0001 at 15°, 1.0005 at 30°, 1.0037 at 45° (r = 0.5), 1.031 at 60°,
    1.12 at 70°, 1.36 at 80° and 1.57 at 89° (r = 0.1). So the bound holds (to 0.4 %) up to
    45° only.
    """
    worst = 0.0
    for r in ROUGHNESS:
        worst = max(
            worst, float(directional_albedo(r, np.array([0.0, 15, 30, 45]), RHO_S, 1.0).max())
        )
    assert worst <= 1 + 5e-3, worst


def test_full_brdf_grazing_gain_stays_where_documented():
    """Regression guard on the documented grazing-angle gain (see the test above): a change in
    F, G or the energy split that makes it worse shows up here. Measured max 1.568."""
    worst = 0.0
    for r in ROUGHNESS:
        worst = max(worst, float(directional_albedo(r, np.array([60.0, 80, 89]), RHO_S, 1.0).max()))
    assert 1.0 < worst <= 1.6, worst
