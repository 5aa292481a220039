"""Tileable swatches cut out of a large material: a crop made seamless by a minimum-error cut.

A transfer's result is one large non-repeating material; a user who wants a texture cuts a
region out of it (``swatch export --tile-crop X,Y,W,H --tileable``). :func:`tile_crop` takes the
region plus an overlap beyond it (to the right and below, or to the left and above at the
material's edge) and, one axis at a time, lays the overlap's strip over the region's first
columns (rows) and cuts between the two along the path of least difference — a dynamic-
programming seam, as in image quilting (Efros & Freeman 2001) — with a 2-pixel feather across
the path. Every texel of the result is a texel of the material except along that one path, so
the texture keeps its structure (bricks stay bricks) where the offset-and-blend of
:func:`~swatch.export.height.make_tileable` superimposes two shifted copies in its bands.

:func:`patch_coherence_error` measures the difference: the mean distance of every patch of the
tiled texture (across its wrap-around edges too) to its nearest patch of the source region.
A copy scores 0; ghosted or misaligned structure scores high.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from swatch.errors import ParameterError
from swatch.maps import Svbrdf

# The overlap beyond the crop, as a fraction of the crop's side (the offset blend's band).
DEFAULT_OVERLAP = 0.15
# Half-width in pixels of the feather across the cut.
_FEATHER = 2.0
_MIN_OVERLAP = 4


def min_error_path(error: np.ndarray) -> np.ndarray:
    """The column of a top-to-bottom path through ``error`` (``[H, O]``) of least total error,
    moving at most one column per row and never through the first or last column.

    Returns:
        ``[H]`` int64 column indices in ``[1, O − 2]``.
    """
    h, o = error.shape
    cost = error.astype(np.float64)
    cost[:, 0] = cost[:, -1] = np.inf
    back = np.zeros((h, o), np.int8)
    acc = cost[0].copy()
    for y in range(1, h):
        left = np.concatenate([[np.inf], acc[:-1]])
        right = np.concatenate([acc[1:], [np.inf]])
        choice = np.argmin(np.stack([left, acc, right]), axis=0)  # 0: from x−1, 1: x, 2: x+1
        acc = np.choose(choice, [left, acc, right]) + cost[y]
        back[y] = choice - 1
    path = np.empty(h, np.int64)
    path[-1] = int(np.argmin(acc))
    for y in range(h - 1, 0, -1):
        path[y - 1] = path[y] + back[y, path[y]]
    return path


def _seam_axis(stack: torch.Tensor, overlap: int, weights: torch.Tensor) -> torch.Tensor:
    """``[C, H, N]`` → ``[C, H, N − overlap]`` seamless along the last axis (see the module)."""
    n = stack.shape[-1]
    a, b = stack[..., n - overlap :], stack[..., :overlap]  # what follows the crop, its start
    err = (((a - b) ** 2) * weights.view(-1, 1, 1)).sum(0).double().numpy()
    path = torch.from_numpy(min_error_path(err)).to(stack.dtype)
    x = torch.arange(overlap, dtype=stack.dtype)
    # 0 (the strip that continues the right edge) left of the path, 1 (the crop) right of it.
    m = ((x[None, :] - path[:, None]) / (2 * _FEATHER) + 0.5).clamp(0, 1)
    out = stack[..., : n - overlap].clone()
    out[..., :overlap] = a * (1 - m) + b * m
    return out


def _channel_weights(stack: torch.Tensor, groups: list[int]) -> torch.Tensor:
    """Per channel, 1 / (the variance of its map × its channel count): each map counts once."""
    weights = []
    start = 0
    for size in groups:
        var = float(stack[start : start + size].var()) + 1e-6
        weights += [1.0 / (var * size)] * size
        start += size
    return torch.tensor(weights, dtype=stack.dtype)


def _extended_range(start: int, size: int, total: int, overlap: int, what: str) -> int:
    """The first index of ``size + overlap`` samples holding ``[start, start + size)``."""
    if start + size + overlap <= total:
        return start
    first = total - size - overlap
    if first < 0:
        raise ParameterError(
            "crop",
            f"leaves no room for the {overlap}-pixel overlap that makes it tileable "
            f"({what}: {size} of {total} pixels)",
            fix=f"crop at most {total - overlap} pixels",
        )
    return first


def tile_crop(
    svbrdf: Svbrdf,
    crop: tuple[int, int, int, int],
    *,
    tileable: bool = True,
    overlap: float = DEFAULT_OVERLAP,
    extra: dict[str, torch.Tensor] | None = None,
) -> tuple[Svbrdf, dict[str, torch.Tensor]]:
    """Cut ``crop`` = ``(x, y, width, height)`` out of a material, seamless if ``tileable``.

    Args:
        svbrdf: one material (batch 1).
        crop: the region in pixels, left/top corner and size.
        tileable: make it repeat seamlessly (the module docstring's minimum-error cut).
        overlap: the strip beyond the crop that is cut into it, as a fraction of its side
            (at least 4 pixels).
        extra: maps ``[1, C, H, W]`` to cut the same way (a vendor's AO, height, opacity).

    Returns:
        ``(material, extra maps)``, ``width × height`` pixels.

    Raises:
        ParameterError: a crop outside the material, or without room for the overlap.
    """
    x, y, w, h = (int(v) for v in crop)
    if w < 8 or h < 8 or x < 0 or y < 0 or x + w > svbrdf.width or y + h > svbrdf.height:
        raise ParameterError(
            "crop",
            f"({x}, {y}, {w}, {h}) must lie inside the {svbrdf.width}x{svbrdf.height} material "
            "and be at least 8 pixels across",
        )
    if not 0 < overlap < 0.5:
        raise ParameterError("overlap", f"must lie in (0, 0.5), got {overlap}")
    extra = dict(extra or {})
    names = [name for name, _ in svbrdf.items()]
    tensors = [t for _, t in svbrdf.items()] + list(extra.values())
    groups = [t.shape[1] for t in tensors]
    stack = torch.cat([t[0] for t in tensors], 0).float()
    if not tileable:
        stack = stack[:, y : y + h, x : x + w]
    else:
        ox, oy = max(_MIN_OVERLAP, round(overlap * w)), max(_MIN_OVERLAP, round(overlap * h))
        x0 = _extended_range(x, w, svbrdf.width, ox, "width")
        y0 = _extended_range(y, h, svbrdf.height, oy, "height")
        stack = stack[:, y0 : y0 + h + oy, x0 : x0 + w + ox]
        # Only the material's maps decide where to cut; the extra maps follow.
        weights = _channel_weights(stack, groups)
        weights[sum(groups[: len(names)]) :] = 0
        stack = _seam_axis(stack, ox, weights)
        stack = _seam_axis(stack.transpose(1, 2), oy, weights).transpose(1, 2)
    parts = list(torch.split(stack[None].contiguous(), groups, dim=1))
    maps = dict(zip(names, parts[: len(names)], strict=True))
    maps["normal"] = F.normalize(maps["normal"], dim=1)
    out = Svbrdf(**maps)
    return out, dict(zip(extra, parts[len(names) :], strict=True))


def patch_coherence_error(tile: torch.Tensor, source: torch.Tensor, patch: int = 5) -> float:
    """Mean squared distance of each patch of ``tile`` repeated (its wrap-around edges
    included) to its nearest patch of ``source``, per channel and pixel.

    0 for a texture made only of the source's own patches; seams, blur and ghosting raise it.

    Args:
        tile: ``[1, C, H, W]``.
        source: ``[1, C, H', W']``, the region the tile was made from.
        patch: patch side in pixels.
    """
    r = patch // 2
    wrapped = F.pad(tile.float(), (r, r, r, r), mode="circular")
    queries = F.unfold(wrapped, patch)[0].T  # [H·W, C·p²]
    base = F.unfold(source.float(), patch)[0].T
    best = []
    for chunk in torch.split(queries, 2048):
        best.append(torch.cdist(chunk, base).min(dim=1).values ** 2)
    return float(torch.cat(best).mean()) / queries.shape[1]
