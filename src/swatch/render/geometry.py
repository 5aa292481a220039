"""Scene geometry: the material plane z = 0 and the camera above it (notes §3).

Pixel (i, j) sits at x = linspace(−1, 1, W)[j], y = −linspace(−1, 1, H)[i]: x right, y up (top
row y = +1), z towards the camera, so normal maps are OpenGL style. Non-square images keep
square pixels: the longer side spans [−1, 1].
"""

from __future__ import annotations

import math

import torch

# Camera on the optical axis at (0, 0, 2.75): a ≈ 40° field of view over the [−1, 1]² plane.
CAMERA_DISTANCE = 2.75
FIELD_OF_VIEW_DEG = math.degrees(2 * math.atan(1 / CAMERA_DISTANCE))


def plane_grid(
    height: int,
    width: int,
    device: torch.device | str | None = None,
    dtype: torch.dtype = torch.float32,
) -> torch.Tensor:
    """World positions of the pixel centres, ``[1, 3, H, W]`` (z = 0).

    Example:
        >>> plane_grid(2, 2)[0, :, 0, 0].tolist()
        [-1.0, 1.0, 0.0]
    """
    if height < 1 or width < 1:
        raise ValueError(f"plane_grid needs a positive size, got {height}x{width}")
    longest = max(height, width)

    def axis(n: int) -> torch.Tensor:
        if longest == 1:
            return torch.zeros(n, device=device, dtype=dtype)
        half = (n - 1) / (longest - 1)  # keep square pixels on non-square images
        return torch.linspace(-half, half, n, device=device, dtype=dtype)

    y, x = torch.meshgrid(-axis(height), axis(width), indexing="ij")
    return torch.stack([x, y, torch.zeros_like(x)], dim=0).unsqueeze(0)


def camera_position(batch: int = 1, device=None, dtype=torch.float32) -> torch.Tensor:
    """The default camera, ``[B, 3]``."""
    pos = torch.tensor([0.0, 0.0, CAMERA_DISTANCE], device=device, dtype=dtype)
    return pos.expand(batch, 3).clone()


def directions_to(points: torch.Tensor, grid: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Unit vectors and squared distances from every pixel to every point.

    Args:
        points: ``[B, K, 3]`` world positions.
        grid: ``[1, 3, H, W]`` from :func:`plane_grid`.

    Returns:
        ``(dirs [B, K, 3, H, W], dist2 [B, K, 1, H, W])``.
    """
    if points.ndim != 3 or points.shape[-1] != 3:
        raise ValueError(f"points must be [B, K, 3], got {list(points.shape)}")
    delta = points[..., None, None] - grid.unsqueeze(1)
    dist2 = (delta * delta).sum(2, keepdim=True)
    return delta * torch.rsqrt(dist2.clamp_min(1e-12)), dist2
