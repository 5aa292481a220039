"""Height from normals (periodic and mirrored Poisson), AO from height, seamless tiling."""

from __future__ import annotations

import math

import pytest
import torch

from swatch.errors import SwatchError
from swatch.export.height import (
    ambient_occlusion,
    height_from_normals,
    is_periodic_height,
    is_tileable,
    make_tileable,
    normalize_height,
    normals_from_height,
    seam_ratio,
    slopes_from_normals,
)
from swatch.maps import Svbrdf

pytestmark = pytest.mark.usefixtures("single_thread")


def _periodic_height(h: int = 64, w: int = 96) -> torch.Tensor:
    y, x = torch.meshgrid(
        torch.arange(h, dtype=torch.float64), torch.arange(w, dtype=torch.float64), indexing="ij"
    )
    z = 3 * torch.sin(2 * math.pi * 2 * x / w) * torch.cos(2 * math.pi * 3 * y / h)
    z = z + 1.5 * torch.cos(2 * math.pi * (x / w + 2 * y / h))
    return z[None, None]


def _analytic_normals(z: torch.Tensor) -> torch.Tensor:
    # Exact derivatives of _periodic_height, so the test checks the integration, not a finite difference.
    h, w = z.shape[-2:]
    y, x = torch.meshgrid(
        torch.arange(h, dtype=torch.float64), torch.arange(w, dtype=torch.float64), indexing="ij"
    )
    dx = (
        3
        * (2 * math.pi * 2 / w)
        * torch.cos(2 * math.pi * 2 * x / w)
        * torch.cos(2 * math.pi * 3 * y / h)
    )
    dx = dx - 1.5 * (2 * math.pi / w) * torch.sin(2 * math.pi * (x / w + 2 * y / h))
    dy = (
        -3
        * (2 * math.pi * 3 / h)
        * torch.sin(2 * math.pi * 2 * x / w)
        * torch.sin(2 * math.pi * 3 * y / h)
    )
    dy = dy - 1.5 * (2 * math.pi * 2 / h) * torch.sin(2 * math.pi * (x / w + 2 * y / h))
    n = torch.stack([-dx, dy, torch.ones_like(dx)])[None]  # OpenGL: n ∝ (−dh/dcol, +dh/drow, 1)
    return (n / n.norm(dim=1, keepdim=True)).float()


def _rel_rmse(a: torch.Tensor, b: torch.Tensor) -> float:
    a = a - a.mean()
    b = b - b.mean()
    return float((a - b).pow(2).mean().sqrt() / b.pow(2).mean().sqrt())


def test_flat_normals_give_flat_height():
    n = torch.zeros(2, 3, 16, 20)
    n[:, 2] = 1
    assert height_from_normals(n).abs().max() == 0
    assert height_from_normals(n, periodic=False).abs().max() < 1e-6


def test_periodic_integration_recovers_the_height():
    z = _periodic_height()
    rec = height_from_normals(_analytic_normals(z), periodic=True)
    assert rec.shape == (1, 1, 64, 96)
    assert _rel_rmse(rec.double(), z) < 0.01


def test_slope_signs_follow_the_opengl_frame():
    # Height rising to the right and towards the bottom row.
    y, x = torch.meshgrid(torch.arange(8.0), torch.arange(8.0), indexing="ij")
    n = normals_from_height((0.5 * x + 0.25 * y)[None, None], periodic=False)
    gx, gy = slopes_from_normals(n)
    assert torch.allclose(gx[..., 2:-2, 2:-2], torch.tensor(0.5), atol=1e-5)
    assert torch.allclose(gy[..., 2:-2, 2:-2], torch.tensor(0.25), atol=1e-5)
    assert float(n[0, 0].mean()) < 0 and float(n[0, 1].mean()) > 0  # faces left and up


def test_non_periodic_map_needs_the_mirrored_solver():
    # A tilted plane with a bump: its slopes do not wrap around, so the plain FFT solution is
    # wrong near the edges while the mirrored (Neumann) one is right.
    h, w = 48, 64
    y, x = torch.meshgrid(
        torch.arange(h, dtype=torch.float64), torch.arange(w, dtype=torch.float64), indexing="ij"
    )
    z = 0.3 * x + 0.1 * y + 6 * torch.exp(-((x - 20) ** 2 + (y - 30) ** 2) / 60)
    n = normals_from_height(z[None, None], periodic=False).float()
    mirrored = height_from_normals(n, periodic=False).double()
    wrapped = height_from_normals(n, periodic=True).double()
    inner = (
        slice(None),
        slice(None),
        slice(2, -2),
        slice(2, -2),
    )  # one-sided differences at the border
    err_m = _rel_rmse(mirrored[inner], z[None, None][inner])
    err_w = _rel_rmse(wrapped[inner], z[None, None][inner])
    assert err_m < 0.02
    assert err_w > 5 * err_m
    # The edges of this normal map match, but its mean slope does not vanish: auto-detection
    # must still choose the mirrored solver.
    assert not is_periodic_height(n)
    assert torch.allclose(height_from_normals(n), mirrored.float())


def test_periodic_detection():
    z = _periodic_height()
    n = _analytic_normals(z)
    assert is_tileable(n) and is_periodic_height(n)
    cut = n[..., :, : 96 * 2 // 3]  # two thirds of the period: the edges no longer continue
    assert not is_tileable(cut) and not is_periodic_height(cut)


def test_normalize_height():
    z = torch.tensor([[[[-2.0, 0.0], [1.0, 2.0]]]])
    h01, lo, span = normalize_height(z)
    assert (lo, span) == (-2.0, 4.0)
    assert torch.allclose(lo + h01 * span, z)
    flat, _, zero = normalize_height(torch.zeros(1, 1, 3, 3))
    assert zero == 0 and torch.all(flat == 0.5)


def test_ambient_occlusion_darkens_pits_not_peaks():
    y, x = torch.meshgrid(torch.arange(65.0), torch.arange(65.0), indexing="ij")
    bump = 10 * torch.exp(-((x - 32) ** 2 + (y - 32) ** 2) / 50)
    flat = torch.zeros(1, 1, 65, 65)
    assert torch.allclose(ambient_occlusion(flat), torch.ones_like(flat))
    peak = ambient_occlusion(bump[None, None], radius=16)
    pit = ambient_occlusion(-bump[None, None], radius=16)
    assert float(peak[0, 0, 32, 32]) == pytest.approx(1.0)
    assert float(pit[0, 0, 32, 32]) < 0.6  # horizon ≈ 42° up: cos² ≈ 0.55
    assert float(pit.min()) >= 0 and float(pit.max()) <= 1
    # A horizon at 45° in every sampled direction leaves cos²45° = 1/2 of the cosine-weighted sky;
    # along the diagonals the same one-pixel well rises at atan(1/√2), leaving 2/3.
    well = torch.zeros(1, 1, 41, 41)
    well[..., 20, 20] = -1.0
    assert float(
        ambient_occlusion(well, radius=2, directions=4, steps=2)[0, 0, 20, 20]
    ) == pytest.approx(0.5)
    assert float(
        ambient_occlusion(well, radius=2, directions=8, steps=2)[0, 0, 20, 20]
    ) == pytest.approx(7 / 12)
    with pytest.raises(SwatchError):
        ambient_occlusion(flat, radius=0.5)


def _ramp_material(h: int = 64, w: int = 80) -> Svbrdf:
    y, x = torch.meshgrid(torch.linspace(0, 1, h), torch.linspace(0, 1, w), indexing="ij")
    m = Svbrdf.constant(1, h, w)
    m.diffuse = torch.stack([x, y, 0.5 * (x + y)])[None] * 0.8 + 0.1
    m.roughness = (0.2 + 0.6 * x * y)[None, None]
    bumps = 2 * torch.sin(2 * math.pi * 2.3 * x) + 1.5 * y * 4
    m.normal = normals_from_height(bumps[None, None] * 3, periodic=False)
    return m


def test_make_tileable_removes_the_seams_and_keeps_the_middle():
    m = _ramp_material()
    assert seam_ratio(m.diffuse) > 10  # a ramp jumps from one edge to the other
    t = make_tileable(m)
    for name in ("diffuse", "roughness", "normal", "specular"):
        assert seam_ratio(getattr(t, name)) < 1.5, name
        assert getattr(t, name).shape == getattr(m, name).shape
    t.validate()
    # The middle (1 − 2·0.15 of each axis) is the original material.
    mid = (slice(None), slice(None), slice(12, 52), slice(14, 66))
    assert torch.allclose(t.diffuse[mid], m.diffuse[mid], atol=1e-6)
    assert torch.allclose(t.normal[mid], m.normal[mid], atol=1e-5)
    assert is_tileable(t.normal)


def test_make_tileable_rejects_bad_arguments():
    m = _ramp_material()
    with pytest.raises(SwatchError):
        make_tileable(m, band=0.6)
    with pytest.raises(SwatchError):
        make_tileable(Svbrdf.constant(1, 4, 4))
