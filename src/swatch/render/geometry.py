"""Scene geometry: the material plane z = 0 and the camera above it (docs/design.md §3.1).

Pixel (i, j) sits at x = linspace(−1, 1, W)[j], y = −linspace(−1, 1, H)[i]: x right, y up (top
row y = +1), z towards the camera, so normal maps are OpenGL style. Non-square images keep
square pixels: the longer side spans [−1, 1].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from swatch.shapes import check_shape

# Camera on the optical axis at (0, 0, 2.75): a ≈ 40° field of view over the [−1, 1]² plane.
CAMERA_DISTANCE = 2.75
FIELD_OF_VIEW_DEG = math.degrees(2 * math.atan(1 / CAMERA_DISTANCE))


@dataclass(frozen=True)
class PlaneWindow:
    """Where a crop sits on the plane of a larger photo.

    The photo's long side spans [−1, 1] as in :func:`plane_grid`, so its pixel pitch is
    ``2 / (photo_long_side − 1)``; a crop rendered through a window keeps that pitch and is centred
    at ``(center_x, center_y)``. Fine-tuning renders its crops this way so that they see the
    photo's light falloff and view angles at the photo's scale, not a whole plane per crop.
    """

    center_x: float
    center_y: float
    photo_long_side: int

    def __post_init__(self) -> None:
        if self.photo_long_side < 2:
            raise ValueError(f"a photo window needs a long side ≥ 2, got {self.photo_long_side}")


def crop_window(
    top: int, left: int, height: int, width: int, photo_height: int, photo_width: int
) -> PlaneWindow:
    """The window of the pixel block ``[top:top+height, left:left+width]`` of a photo.

    Example:
        >>> w = crop_window(0, 0, 2, 2, 3, 3)
        >>> (w.center_x, w.center_y, w.photo_long_side)
        (-0.5, 0.5, 3)
    """
    longest = max(photo_height, photo_width, 2)
    pitch = 2 / (longest - 1)
    cx = (left + (width - 1) / 2 - (photo_width - 1) / 2) * pitch
    cy = -(top + (height - 1) / 2 - (photo_height - 1) / 2) * pitch
    return PlaneWindow(cx, cy, longest)


def sample_plane_window(
    crop_height: int,
    crop_width: int,
    photo_height: int,
    photo_width: int,
    generator: torch.Generator | None = None,
) -> PlaneWindow:
    """A uniformly placed window of a ``crop`` inside a ``photo_height × photo_width`` photo.

    Example:
        >>> w = sample_plane_window(256, 256, 1024, 1024, torch.Generator().manual_seed(0))
        >>> abs(w.center_x) <= 1 - 255 / 1023 and w.photo_long_side
        1024
    """
    if min(crop_height, crop_width, photo_height, photo_width) < 1:
        raise ValueError("sample_plane_window needs positive sizes")
    pitch = 2 / max(max(photo_height, photo_width) - 1, 1)

    def centre(crop: int, photo: int) -> float:
        slack = max(photo - crop, 0) * pitch / 2  # how far the crop centre may move
        return float(torch.rand((), generator=generator)) * 2 * slack - slack

    cx = centre(crop_width, photo_width)
    cy = centre(crop_height, photo_height)
    return PlaneWindow(cx, cy, max(photo_height, photo_width, 2))


def plane_grid(
    height: int,
    width: int,
    device: torch.device | str | None = None,
    dtype: torch.dtype = torch.float32,
    window: PlaneWindow | None = None,
) -> torch.Tensor:
    """World positions of the pixel centres, ``[1, 3, H, W]`` (z = 0).

    Args:
        window: place the image as a crop of a larger photo (see :class:`PlaneWindow`);
            ``None``: the image is the whole photo.

    Example:
        >>> plane_grid(2, 2)[0, :, 0, 0].tolist()
        [-1.0, 1.0, 0.0]
    """
    if height < 1 or width < 1:
        raise ValueError(f"plane_grid needs a positive size, got {height}x{width}")
    if window is not None:
        pitch = 2 / (window.photo_long_side - 1)

        def offsets(n: int) -> torch.Tensor:
            return (torch.arange(n, device=device, dtype=dtype) - (n - 1) / 2) * pitch

        y, x = torch.meshgrid(
            window.center_y - offsets(height), window.center_x + offsets(width), indexing="ij"
        )
        return torch.stack([x, y, torch.zeros_like(x)], dim=0).unsqueeze(0)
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
    check_shape(points, "B,K,3", name="points")
    delta = points[..., None, None] - grid.unsqueeze(1)
    dist2 = (delta * delta).sum(2, keepdim=True)
    return delta * torch.rsqrt(dist2.clamp_min(1e-12)), dist2
