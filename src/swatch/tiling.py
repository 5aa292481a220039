"""Tiled inference over photos of any size at constant memory (Deschaintre et al. 2020, §3.5;
docs/design.md §7).

The photo is reflect-padded so every pixel lies well inside some tile, cut into ``tile``-pixel
tiles at stride ``tile − overlap``, each tile goes through the network, and the predictions are
blended with Gaussian weights w(u, v) = g(u)·g(v) (σ = 0.2·tile, lowered to reach 0 at the tile
edge) in **linear** space. Normals are
renormalised after blending. Only the accumulators of the output size are kept (memory-mapped
above ``memmap_pixels``), so memory does not grow with the photo beyond the output arrays.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from swatch.errors import ParameterError, SwatchError
from swatch.maps import Svbrdf
from swatch.shapes import check_shape

# 10 output channels: normal (3), diffuse (3), roughness (1), specular (3).
_CHANNELS = 10
# Above this many output pixels the accumulators live in a memory-mapped temp file (≈ 176 MB).
MEMMAP_PIXELS = 4096 * 4096
NETWORK_MULTIPLE = 256
# Weight of a tile's outermost pixels (1-D profile): 0 would leave them unweighted at overlap 0.
EDGE_WEIGHT = 1e-4


@dataclass(frozen=True)
class TileGrid:
    """Where tiles go: ``pad`` pixels of reflection on the top/left, ``ny × nx`` tiles at ``stride``."""

    height: int
    width: int
    tile: int
    stride: int
    pad_top: int
    pad_left: int
    padded_height: int
    padded_width: int

    @property
    def ny(self) -> int:
        return (self.padded_height - self.tile) // self.stride + 1

    @property
    def nx(self) -> int:
        return (self.padded_width - self.tile) // self.stride + 1

    @property
    def count(self) -> int:
        return self.ny * self.nx

    def origins(self) -> Iterator[tuple[int, int]]:
        """Top-left corners in padded coordinates, row by row."""
        for iy in range(self.ny):
            for ix in range(self.nx):
                yield iy * self.stride, ix * self.stride


def check_tiling(tile: int, overlap: int) -> None:
    if tile <= 0 or tile % NETWORK_MULTIPLE:
        raise ParameterError(
            "tile",
            f"must be a positive multiple of {NETWORK_MULTIPLE} (the network halves the size 8 times), got {tile}",
            fix="use tile=256, 512 or 768",
        )
    if overlap < 0 or overlap >= tile:
        raise ParameterError(
            "overlap", f"must be in [0, tile), got {overlap}", fix="use overlap=256 with tile=512"
        )


def plan_grid(
    height: int, width: int, tile: int = 512, overlap: int = 256, shift: int = 0
) -> TileGrid:
    """Pad by half an overlap on every side (so image borders are not tile borders), then up to
    the grid.

    Args:
        shift: move every tile edge by this many pixels (down and right), e.g. half a stride to
            put the tile borders of the unshifted grid in tile interiors (see :func:`seam_ratio`).
    """
    check_tiling(tile, overlap)
    if shift < 0:
        raise ValueError(f"grid shift must be >= 0, got {shift}")
    stride = tile - overlap
    margin = overlap // 2

    def axis(n: int) -> tuple[int, int]:
        need = max(n + 2 * margin, tile)
        k = math.ceil((need - tile) / stride)
        total = tile + k * stride
        pad = (total - n) // 2
        if shift % stride:  # one more tile row/column before the image absorbs the shift
            return pad + stride - shift % stride, total + stride
        return pad, total

    pt, ph = axis(height)
    pl, pw = axis(width)
    return TileGrid(height, width, tile, stride, pt, pl, ph, pw)


def pad_image(image: torch.Tensor, grid: TileGrid) -> torch.Tensor:
    """Reflect-pad ``[B, C, H, W]`` to the grid (repeating the reflection for tiny images)."""
    top, left = grid.pad_top, grid.pad_left
    bottom = grid.padded_height - grid.height - top
    right = grid.padded_width - grid.width - left
    x = image
    while top or bottom or left or right:
        h, w = x.shape[-2:]
        if h == 1 or w == 1:  # reflection needs two pixels
            return F.pad(x, (left, right, top, bottom), mode="replicate")
        step = [min(v, n - 1) for v, n in ((left, w), (right, w), (top, h), (bottom, h))]
        x = F.pad(x, tuple(step), mode="reflect")
        left, right, top, bottom = (
            v - s for v, s in zip((left, right, top, bottom), step, strict=True)
        )
    return x


def gaussian_window(tile: int, sigma: float = 0.2, dtype=torch.float32) -> torch.Tensor:
    """``[tile, tile]`` Gaussian weights (σ = ``sigma``·tile), 1 at the centre and lowered so they
    reach exactly 0 at the tile edge.

    The plain Gaussian is ≈ 0.044 at an edge (docs/design.md §7.2), so a tile's share of the
    blend *jumps* from 0 to 4 % where it begins, and any disagreement between neighbouring tiles
    shows as a one-pixel line. Subtracting the edge value makes the blend continuous: the
    content-controlled seam ratio of the pre-trained net's diffuse map fell from 1.04–1.18 to
    0.97–1.05 on four shared materials (docs/decisions.md).
    """
    u = torch.linspace(0, 1, tile, dtype=torch.float64)
    g = torch.exp(-0.5 * ((u - 0.5) / sigma) ** 2)
    # A tiny floor keeps every pixel weighted when tiles do not overlap (--overlap 0).
    g = ((g - g[0]) / (1 - g[0])).clamp_min(EDGE_WEIGHT)
    return (g[:, None] * g[None, :]).to(dtype)


def reflect_indices(n: int, before: int, after: int) -> np.ndarray:
    """Source index of every padded position along one axis, as :func:`pad_image` pads it.

    ``pad_image`` reflects repeatedly (each pass by at most ``n − 1``), so tiny images mirror
    back and forth; an axis of one pixel is replicated. Gathering with these indices gives the
    same values as padding, without ever holding the padded photo.
    """
    idx = np.arange(n, dtype=np.int64)
    if n == 1:
        return np.zeros(before + n + after, dtype=np.int64)
    while before or after:
        m = len(idx)
        b, a = min(before, m - 1), min(after, m - 1)
        idx = np.concatenate([idx[1 : b + 1][::-1], idx, idx[m - 1 - a : m - 1][::-1]])
        before, after = before - b, after - a
    return idx


def grid_indices(grid: TileGrid) -> tuple[np.ndarray, np.ndarray]:
    """Row and column source indices of the padded photo (see :func:`reflect_indices`).

    An image one pixel high or wide is replicated on both axes, as :func:`pad_image` does.
    """
    bottom = grid.padded_height - grid.height - grid.pad_top
    right = grid.padded_width - grid.width - grid.pad_left
    if grid.height == 1 or grid.width == 1:
        rows = np.clip(np.arange(grid.padded_height) - grid.pad_top, 0, grid.height - 1)
        cols = np.clip(np.arange(grid.padded_width) - grid.pad_left, 0, grid.width - 1)
        return rows, cols
    return (
        reflect_indices(grid.height, grid.pad_top, bottom),
        reflect_indices(grid.width, grid.pad_left, right),
    )


RowSource = Callable[[np.ndarray], torch.Tensor]
"""Gives the encoded photo's rows at the given source indices as ``[1, 3, len(rows), W]``."""


def tensor_rows(encoded: torch.Tensor) -> RowSource:
    """A :data:`RowSource` over an encoded ``[1, 3, H, W]`` tensor already in memory."""
    return lambda rows: encoded[:, :, torch.from_numpy(rows)]


def _finish_rows(block: np.ndarray) -> np.ndarray:
    """Divide by the weights, renormalise normals and clip, in place; returns the 10 channels."""
    block[:_CHANNELS] /= np.maximum(block[_CHANNELS : _CHANNELS + 1], 1e-12)
    n = block[0:3]
    n /= np.maximum(np.sqrt((n * n).sum(0, keepdims=True)), 1e-12)
    np.clip(block[3:_CHANNELS], 0, 1, out=block[3:_CHANNELS])
    return block[:_CHANNELS]


def blend_rows(
    predict: Callable[[torch.Tensor], Svbrdf],
    rows: RowSource,
    height: int,
    width: int,
    tile: int = 512,
    overlap: int = 256,
    batch_size: int = 1,
    sigma: float = 0.2,
    on_tile: Callable[[int, int], None] | None = None,
    shift: int = 0,
) -> Iterator[tuple[int, np.ndarray]]:
    """Run ``predict`` over the photo one row of tiles at a time and yield finished map rows.

    The streaming core of :func:`predict_tiled`: only a band of ``tile`` rows of accumulators
    (44 bytes per pixel of the band) is kept. Tiles are visited in the same order as the whole-
    image path, so every pixel sums the same contributions in the same order and the maps are
    identical bit for bit.

    Args:
        predict: maps a ``[N, 3, tile, tile]`` batch to an :class:`Svbrdf`.
        rows: gives encoded photo rows by source index (:func:`tensor_rows` for a tensor).
        height: the photo's height.
        width: the photo's width.
        batch_size: tiles per forward pass (results do not depend on it).
        on_tile: progress callback ``(done, total)``.
        shift: move the tile grid by this many pixels (see :func:`plan_grid`).

    Yields:
        ``(y0, block)``: rows ``y0 … y0 + len`` of the maps, top to bottom without gaps, as a
        float32 ``[10, rows, width]`` array (normal, diffuse, roughness, specular; normals unit
        length, the rest clipped to [0, 1]). A block is only valid until the next one is asked
        for.
    """
    if batch_size < 1:
        raise SwatchError(f"tile batch size must be ≥ 1, got {batch_size}")
    grid = plan_grid(height, width, tile, overlap, shift)
    row_idx, col_idx = grid_indices(grid)
    cols = torch.from_numpy(col_idx)
    window = gaussian_window(tile, sigma).numpy()
    stride = grid.stride
    acc = np.zeros((_CHANNELS + 1, tile, width), dtype=np.float32)
    x_origins = [ix * stride for ix in range(grid.nx)]
    total, done = grid.count, 0
    emitted = 0  # image rows already yielded
    for iy in range(grid.ny):
        y = iy * stride  # padded row of this tile row; acc row 0 is image row y − pad_top
        with torch.inference_mode():  # nothing here is kept for autograd
            band = rows(row_idx[y : y + tile]).index_select(3, cols)
        for start in range(0, grid.nx, batch_size):
            chunk = x_origins[start : start + batch_size]
            with torch.inference_mode():
                batch = torch.cat([band[:, :, :, x : x + tile] for x in chunk])
                maps = _svbrdf_channels(predict(batch)).float().cpu().numpy()
            for x, m in zip(chunk, maps, strict=True):
                y0, x0 = max(y, grid.pad_top), max(x, grid.pad_left)
                y1 = min(y + tile, grid.pad_top + height)
                x1 = min(x + tile, grid.pad_left + width)
                if y0 >= y1 or x0 >= x1:
                    continue
                ty, tx = slice(y0 - y, y1 - y), slice(x0 - x, x1 - x)
                ox = slice(x0 - grid.pad_left, x1 - grid.pad_left)
                w = window[ty, tx]
                acc[:_CHANNELS, ty, ox] += m[:, ty, tx] * w
                acc[_CHANNELS, ty, ox] += w
            done += len(chunk)
            if on_tile is not None:
                on_tile(done, total)
        # Rows above the next tile row are final (the last tile row finishes all of its rows).
        last = iy == grid.ny - 1
        end = min(y + (tile if last else stride) - grid.pad_top, height)
        if end > emitted:
            a = emitted - (y - grid.pad_top)
            # A copy: the caller may hold it while the next tile row is blended into acc.
            yield emitted, _finish_rows(acc[:, a : a + end - emitted]).copy()
            emitted = end
        if not last:
            acc[:, : tile - stride] = acc[:, stride:]
            acc[:, tile - stride :] = 0
    if emitted != height:  # pragma: no cover - the grid covers the image by construction
        raise AssertionError(f"tiling emitted {emitted} of {height} rows")


def _svbrdf_channels(s: Svbrdf) -> torch.Tensor:
    return torch.cat([s.normal, s.diffuse, s.roughness, s.specular], 1)


def _accumulators(height: int, width: int, memmap_pixels: int, tmpdir: Path | None):
    shape = (_CHANNELS, height, width)
    if height * width <= memmap_pixels:
        return np.empty(shape, dtype=np.float32), None
    # Kept open for the lifetime of the maps (the memmap reads from it); closed by GC.
    handle = tempfile.NamedTemporaryFile(dir=tmpdir, prefix="swatch-tiles-", suffix=".f32")  # noqa: SIM115
    return np.memmap(handle, dtype=np.float32, mode="w+", shape=shape), handle


@torch.no_grad()
def predict_tiled(
    predict: Callable[[torch.Tensor], Svbrdf],
    encoded: torch.Tensor,
    tile: int = 512,
    overlap: int = 256,
    batch_size: int = 1,
    sigma: float = 0.2,
    on_tile: Callable[[int, int], None] | None = None,
    memmap_pixels: int = MEMMAP_PIXELS,
    tmpdir: Path | None = None,
    shift: int = 0,
) -> Svbrdf:
    """Run ``predict`` tile by tile over a network-encoded photo and blend the maps.

    Collects the rows of :func:`blend_rows` into one ``[1, 10, H, W]`` array (memory-mapped
    above ``memmap_pixels``); writers that can take rows as they come should use
    :func:`blend_rows` directly and never hold the whole maps.

    Args:
        predict: maps a ``[N, 3, tile, tile]`` batch to an :class:`Svbrdf` (e.g.
            ``model.predict`` with the model in eval mode).
        encoded: ``[1, 3, H, W]`` photo, already log-encoded to [−1, 1].
        batch_size: tiles per forward pass (results do not depend on it).
        on_tile: progress callback ``(done, total)``.
        shift: move the tile grid by this many pixels (see :func:`plan_grid`).

    Returns:
        The blended ``[1, C, H, W]`` SVBRDF (normals unit length).
    """
    check_shape(encoded, "1,3,H,W", name="encoded")
    if batch_size < 1:
        raise SwatchError(f"tile batch size must be ≥ 1, got {batch_size}")
    height, width = encoded.shape[-2:]
    acc, handle = _accumulators(height, width, memmap_pixels, tmpdir)
    for y0, block in blend_rows(
        predict,
        tensor_rows(encoded),
        height,
        width,
        tile,
        overlap,
        batch_size,
        sigma,
        on_tile,
        shift,
    ):
        acc[:, y0 : y0 + block.shape[1]] = block
    t = torch.from_numpy(acc if handle is None else np.asarray(acc)).unsqueeze(0)
    out = Svbrdf(t[:, 0:3], t[:, 3:6], t[:, 6:7], t[:, 7:10])
    if handle is not None:
        out._tile_buffer = handle  # keep the temp file alive as long as the maps
    return out


def whole_image_grid(height: int, width: int, multiple: int = NETWORK_MULTIPLE) -> TileGrid:
    """One "tile" covering the whole photo, reflect-padded up to ``multiple`` on each axis (the
    padding split evenly, the extra pixel on the bottom/right), as :func:`predict_whole` runs it."""
    if height < 1 or width < 1:
        raise ValueError(f"photo must be at least 1×1, got {height}×{width}")
    ph, pw = (-(-n // multiple) * multiple for n in (height, width))
    return TileGrid(
        height, width, max(ph, pw), multiple, (ph - height) // 2, (pw - width) // 2, ph, pw
    )


def whole_image_pixels(height: int, width: int, multiple: int = NETWORK_MULTIPLE) -> int:
    """Pixels the network sees in one pass over a ``height × width`` photo (padded to ``multiple``)."""
    g = whole_image_grid(height, width, multiple)
    return g.padded_height * g.padded_width


@torch.no_grad()
def predict_whole(
    predict: Callable[[torch.Tensor], Svbrdf],
    encoded: torch.Tensor,
    on_tile: Callable[[int, int], None] | None = None,
    multiple: int = NETWORK_MULTIPLE,
) -> Svbrdf:
    """Run ``predict`` once over the whole network-encoded photo (docs/design.md §7.6).

    The photo is reflect-padded up to ``multiple`` on each axis (as :func:`pad_image` pads for
    tiles), predicted in one pass and cropped back; the maps are finished as the tiler finishes
    them (normals unit length, the rest clipped to [0, 1]). The network then sees the whole
    photo as context, with no tile borders to blend.

    Args:
        predict: maps a ``[1, 3, H', W']`` batch (H', W' multiples of ``multiple``) to an
            :class:`Svbrdf`.
        encoded: ``[1, 3, H, W]`` photo, already log-encoded to [−1, 1].
        on_tile: progress callback, called once with ``(1, 1)``.

    Returns:
        The ``[1, C, H, W]`` SVBRDF, float32 on the CPU like :func:`predict_tiled`'s.
    """
    check_shape(encoded, "1,3,H,W", name="encoded")
    height, width = encoded.shape[-2:]
    grid = whole_image_grid(height, width, multiple)
    maps = _svbrdf_channels(predict(pad_image(encoded, grid))).float().cpu()
    y, x = grid.pad_top, grid.pad_left
    t = maps[:, :, y : y + height, x : x + width].clone(memory_format=torch.contiguous_format)
    del maps
    n = t[:, 0:3]
    n /= n.square().sum(1, keepdim=True).sqrt().clamp_min(1e-12)
    t[:, 3:_CHANNELS].clamp_(0, 1)
    if on_tile is not None:
        on_tile(1, 1)
    return Svbrdf(t[:, 0:3], t[:, 3:6], t[:, 6:7], t[:, 7:10])


def _border_lines(length: int, grid_origins: Iterator[int], tile: int) -> list[int]:
    """Gradient indices (between pixel i and i+1) that straddle a tile edge."""
    edges = {o + off for o in grid_origins for off in (0, tile)}
    return sorted(e - 1 for e in edges if 1 <= e < length)


def _gradients(image: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    if image.ndim == 3:
        image = image.unsqueeze(0)
    gx = (image[..., :, 1:] - image[..., :, :-1]).pow(2).sum(1)[0]  # [H, W-1]
    gy = (image[..., 1:, :] - image[..., :-1, :]).pow(2).sum(1)[0]  # [H-1, W]
    return gx, gy


def seam_ratio(
    image: torch.Tensor,
    tile: int = 512,
    overlap: int = 256,
    reference: torch.Tensor | None = None,
) -> float:
    """Gradient energy on tile borders over that of the interior (the goal is ≤ 1.1).

    Borders are the columns/rows where the stride grid puts a tile edge, in image coordinates.

    Without ``reference`` the interior is the whole image, so content that happens to line up
    with the grid (a facade whose windows repeat every 256 px) reads as a seam. With
    ``reference`` — the same photo predicted on a grid shifted by half a stride
    (``predict_tiled(..., shift=stride // 2)``), where those lines are tile interiors — the ratio
    compares the *same pixels* once on a border and once inside a tile, so content cancels and
    only the tiling's own discontinuities remain.
    """
    height, width = image.shape[-2:]
    grid = plan_grid(height, width, tile, overlap)
    gx, gy = _gradients(image)
    cols = _border_lines(width, (i * grid.stride - grid.pad_left for i in range(grid.nx)), tile)
    rows = _border_lines(height, (i * grid.stride - grid.pad_top for i in range(grid.ny)), tile)
    if not cols and not rows:
        return 1.0

    def border_mean(gx: torch.Tensor, gy: torch.Tensor) -> torch.Tensor:
        parts = [gx[:, cols].flatten()] if cols else []
        parts += [gy[rows, :].flatten()] if rows else []
        return torch.cat(parts).mean()

    if reference is not None:
        if reference.shape[-2:] != image.shape[-2:]:
            raise ValueError("seam_ratio: reference must have the image's size")
        interior = border_mean(*_gradients(reference))
    else:
        interior = torch.cat([gx.flatten(), gy.flatten()]).mean()
    if interior < 1e-10:  # a constant image has no seams
        return 1.0
    return float(border_mean(gx, gy) / interior)


class BoxDownsampler:
    """Average ``factor × factor`` pixel boxes of an image that arrives in row strips of any
    height, keeping only the small result (the last box row and column may be partial).

    Args:
        channels: channels of the strips.
        height: full image height.
        width: full image width.
        factor: box side in pixels (≥ 1).
    """

    def __init__(self, channels: int, height: int, width: int, factor: int) -> None:
        if factor < 1:
            raise ValueError(f"factor must be ≥ 1, got {factor}")
        self.factor, self.height, self.width = factor, height, width
        self.sums = np.zeros((channels, -(-height // factor), -(-width // factor)), np.float64)
        self._col_starts = np.arange(0, width, factor)
        col_counts = np.minimum(self._col_starts + factor, width) - self._col_starts
        row_starts = np.arange(0, height, factor)
        row_counts = np.minimum(row_starts + factor, height) - row_starts
        self.counts = row_counts[:, None] * col_counts[None, :]

    def add(self, y0: int, strip: np.ndarray) -> None:
        """Add rows ``y0 … y0 + h`` of a ``[C, h, W]`` strip."""
        h = strip.shape[1]
        # Box rows are summed in float32 (≤ factor² values each), then added up in float64.
        cols = np.add.reduceat(strip.astype(np.float32, copy=False), self._col_starts, axis=2)
        targets = (y0 + np.arange(h)) // self.factor
        starts = np.flatnonzero(np.r_[True, targets[1:] != targets[:-1]])
        self.sums[:, targets[starts]] += np.add.reduceat(cols, starts, axis=1, dtype=np.float64)

    def result(self) -> np.ndarray:
        """The float32 ``[C, ceil(H / factor), ceil(W / factor)]`` box means."""
        return (self.sums / self.counts).astype(np.float32)
