"""How far the photo's look predicts each map: held-out shrinkage of the copied maps.

The patch method copies the maps of the exemplar neighbourhoods that look most alike. Where a
map barely shows in the look — a smooth roughness field under a light whose highlight misses
it, a specular level that shading cannot separate from the albedo — the match is right about
the look and arbitrary about the map: a coherent copy of an unrelated stretch of the map, off by
about √2 × the map's spread, where the map's mean would be off by its spread alone.

How much of the copied variation to keep is measured on the exemplars themselves: each is cut
into squares held out and the rest, which stays in the library; the squares, rendered under the
photo's light, are matched like a photo (:func:`held_out_cells`). The least-squares slope of the held-out truth on what was copied,
per exemplar and map channel (clamped to [0, 1]), then scales every copied value's distance to
that exemplar's mean map value: ``mean + slope · (copied − mean)``. A map the look predicts
keeps a slope near 1; one it does not predict falls towards its mean.
"""

from __future__ import annotations

import numpy as np

# Map channels of the library's table (normal 0–2, diffuse 3–5, roughness 6, specular 7–9); a
# normal is shrunk in its tilt, its z follows.
MAP_CHANNELS = {"normal": (0, 1), "diffuse": (3, 4, 5), "roughness": (6,), "specular": (7, 8, 9)}
# Fewer held-out pixels than this matched to an exemplar leave its maps unshrunk.
MIN_PIXELS = 256
# Side of a held-out square, and the period of their grid, in exemplar pixels.
CELL = 32
PERIOD = 64
# Library neighbourhoods are kept at least this far from a held-out square: nearer ones share
# its maps' low frequencies without looking like it.
MARGIN = 8


def held_out_cells(height: int, width: int, radius: int) -> list[tuple[int, int]]:
    """Top-left corners of the :data:`CELL` × :data:`CELL` squares of an exemplar that are held
    out: one in every :data:`PERIOD` × :data:`PERIOD` block (a quarter of the exemplar, spread
    over it, so every kind of content — a tile and its grout — stays on both sides), none when
    the exemplar is too small to keep neighbourhoods beside them."""
    if min(height, width) < PERIOD + 2 * radius:
        return []
    off = max((PERIOD - CELL) // 2, radius)
    # A cell and the context its neighbourhoods reach (radius) lie inside the exemplar.
    return [
        (y, x)
        for y in range(off, height - CELL - radius + 1, PERIOD)
        for x in range(off, width - CELL - radius + 1, PERIOD)
    ]


def kept_entries(
    bh: int, bw: int, cells: list[tuple[int, int]], radius: int, margin: int = MARGIN
) -> np.ndarray:
    """Local entries ``y·bw + x`` of a ``bh × bw`` library block (a render of the whole
    exemplar; entry ``(y, x)`` spans rows ``y … y + 2r`` and columns ``x … x + 2r``) that keep
    ``margin`` pixels away from every held-out cell."""
    free = np.ones((bh, bw), bool)
    reach = margin + 2 * radius
    for y, x in cells:
        free[max(0, y - reach) : y + CELL + margin, max(0, x - reach) : x + CELL + margin] = False
    return np.flatnonzero(free.reshape(-1))


def fit_slopes(
    copied: np.ndarray,
    truth: np.ndarray,
    source: np.ndarray,
    centre: np.ndarray,
    channels: tuple[int, ...],
) -> np.ndarray:
    """``[E, 10]`` slopes (1 where not fitted) of the held-out truth on the copied maps.

    Args:
        copied, truth: ``[10, N]`` maps of the held-out pixels, as matched and as they are.
        source: ``[N]`` exemplar each pixel's match came from.
        centre: ``[E, 10]`` each exemplar's mean map values (what the slope scales towards).
        channels: the map channels fitted.
    """
    n_ex = centre.shape[0]
    slopes = np.ones((n_ex, 10), np.float32)
    for e in range(n_ex):
        pick = source == e
        if pick.sum() < MIN_PIXELS:
            continue
        for c in channels:
            p = copied[c, pick].astype(np.float64) - centre[e, c]
            t = truth[c, pick].astype(np.float64) - centre[e, c]
            # Through the exemplar's mean: the slope that best maps the copied deviation to
            # the true one (copied − mean ≈ 0 everywhere: nothing to scale).
            pp = float(np.dot(p, p))
            if pp > 1e-12:
                slopes[e, c] = np.clip(np.dot(p, t) / pp, 0.0, 1.0)
    return slopes


def apply_slopes(
    maps: np.ndarray, source: np.ndarray, centre: np.ndarray, slopes: np.ndarray
) -> np.ndarray:
    """``mean + slope · (map − mean)`` per pixel by its source exemplar, in place.

    Args:
        maps: ``[10, H, W]`` voted maps.
        source: ``[H, W]`` exemplar each pixel's match came from.
        centre, slopes: ``[E, 10]`` from :func:`fit_slopes`.
    """
    changed = np.flatnonzero((slopes < 1).any(0))
    for c in changed:
        mu = centre[:, c][source]
        maps[c] = mu + slopes[:, c][source] * (maps[c] - mu)
    if 0 in changed or 1 in changed:  # the normal's tilt shrunk: back to unit length
        maps[2] = np.sqrt(np.clip(1 - maps[0] ** 2 - maps[1] ** 2, 1e-6, 1))
    return maps
