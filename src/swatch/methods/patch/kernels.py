"""The patch method's inner loops, compiled with numba: the nearest-neighbour field of a band
of photo rows and the vote that turns it into maps.

Both run per pixel with a handful of candidates each — loops that vectorised tensor code can
only express as full-image temporaries (one per candidate and step). ``nogil`` lets the map
encoders of the previous band run on the other core meanwhile; the vote is parallel over rows.
``cache=True`` keeps the compiled code beside this file (or in ``NUMBA_CACHE_DIR``), so only
the first run on a machine pays the compilation.

Library layout (see :mod:`swatch.methods.patch.library`): entry ``base[b] + y·bw[b] + x`` is the
neighbourhood centred at ``(y + r, x + r)`` of block ``b``'s render, whose maps are the map
image ``bmap[b]``: rows ``moff[m] + row·mw[m] + col`` of ``table`` (``[P, 10]``). A photo
pixel's features are ``q[i, j]`` followed, when the library has two more columns, by its place
on the plane: ``((j − cx)·pitch, (cy − row)·pitch)`` with ``row`` its photo row.
"""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True, nogil=True, inline="always", fastmath=True)
def _sqdist(q, i, j, feats, e, px, py) -> float:
    d = np.float32(0.0)
    n = q.shape[2]
    for k in range(n):
        t = q[i, j, k] - feats[e, k]
        d += t * t
    if feats.shape[1] > n:
        t = px - feats[e, n]
        d += t * t
        t = py - feats[e, n + 1]
        d += t * t
    return d


@nb.njit(cache=True, nogil=True, inline="always")
def _allowed(allowed, i, j, ex) -> bool:
    if allowed.shape[0] == 0:
        return True
    a = allowed[i, j]
    return a < 0 or a == ex


@nb.njit(cache=True, nogil=True, fastmath=True, parallel=True)
def start_field(
    q, grid_b, grid_y, grid_x, grid_row0, stride, place, feats, base, bh, bw, bex, allowed
):
    """The start of a band's nearest-neighbour field ``(b, y, x, dist)``, each ``[h, w]``: every
    pixel starts from the best of the matches of its four surrounding grid pixels, moved by its
    offset from each — all candidates of the nearest one, the best of the others. Pixels are
    independent, so rows run in parallel.

    Args:
        q: ``[h, w, D]`` float32 features of the band's pixels.
        grid_b, grid_y, grid_x: ``[gh, gw, k]`` int32: the ``k`` nearest indexed matches of the
            grid pixels (band rows ``grid_row0 + a·stride``, columns ``c·stride``), best first;
            block −1: none.
        place: ``(row of the band's first line, cx, cy, pitch)`` of the place on the plane.
        allowed: ``[h, w]`` int8 exemplar each pixel may copy from (−1: any), or ``[0, 0]``.
    """
    h, w = q.shape[0], q.shape[1]
    gh, gw, nk = grid_b.shape
    row_off, cx, cy, pitch = place
    fb = np.zeros((h, w), np.int32)
    fy = np.zeros((h, w), np.int32)
    fx = np.zeros((h, w), np.int32)
    fd = np.full((h, w), np.inf, np.float32)
    for i in nb.prange(h):
        py = (cy - (row_off + i)) * pitch
        a0 = (i - grid_row0) // stride
        near_a = 1 if (i - grid_row0) - a0 * stride > stride // 2 else 0
        for j in range(w):
            px = (j - cx) * pitch
            c0 = j // stride
            near_c = 1 if j - c0 * stride > stride // 2 else 0
            for da in range(2):
                a = min(max(a0 + da, 0), gh - 1)
                for dc in range(2):
                    c = min(c0 + dc, gw - 1)
                    top = nk if (da == near_a and dc == near_c) else 1
                    for n in range(top):
                        b = grid_b[a, c, n]
                        if b < 0 or not _allowed(allowed, i, j, bex[b]):
                            continue
                        y = grid_y[a, c, n] + i - (grid_row0 + a * stride)
                        x = grid_x[a, c, n] + j - c * stride
                        y = min(max(y, 0), bh[b] - 1)
                        x = min(max(x, 0), bw[b] - 1)
                        if b == fb[i, j] and y == fy[i, j] and x == fx[i, j]:
                            continue  # proposed by another grid pixel already
                        d = _sqdist(q, i, j, feats, base[b] + y * bw[b] + x, px, py)
                        if d < fd[i, j]:
                            fb[i, j], fy[i, j], fx[i, j], fd[i, j] = b, y, x, d
    return fb, fy, fx, fd


@nb.njit(cache=True, nogil=True, fastmath=True, parallel=True)
def propagate(  # noqa: C901 (one compiled loop nest)
    q, fb, fy, fx, fd, place, feats, base, bh, bw, bex, allowed, bonus, passes, chunk
):
    """Refine a band's nearest-neighbour field in place and return it (``(b, y, x, dist)``).

    Args:
        q: ``[h, w, D]`` float32 features of the band's pixels.
        fb, fy, fx, fd: ``[h, w]`` the field from :func:`start_field`.
        place: ``(row of the band's first line, cx, cy, pitch)`` of the place on the plane.
        allowed: ``[h, w]`` int8 exemplar each pixel may copy from (−1: any), or ``[0, 0]``.
        bonus: a match taken over from a neighbour wins when ``bonus · its distance`` is below
            the current score (coherence).
        passes: scan-order propagation passes (alternately forward and backward).
        chunk: rows scanned as one run; runs are independent, so they go in parallel.
    """
    h, w = q.shape[0], q.shape[1]
    row_off, cx, cy, pitch = place
    fs = fd.copy()
    runs = -(-h // chunk)
    # PatchMatch propagation in scan order (Barnes et al. 2009): a pixel tries the match of
    # the neighbour just visited, shifted by one pixel, so coherent runs grow across the band.
    # Each run of ``chunk`` rows is scanned on its own; its first row (in scan order) takes the
    # row before it from the field as the pass began, so the result does not depend on which
    # run finishes first, nor on the number of threads.
    for p in range(passes):
        step = 1 if p % 2 == 0 else -1
        sb, sy, sx, sd = fb.copy(), fy.copy(), fx.copy(), fd.copy()
        for c in nb.prange(runs):
            r0, r1 = c * chunk, min(h, (c + 1) * chunk)
            for ii in range(r1 - r0):
                i = r0 + ii if step == 1 else r1 - 1 - ii
                py = (cy - (row_off + i)) * pitch
                for jj in range(w):
                    j = jj if step == 1 else w - 1 - jj
                    px = (j - cx) * pitch
                    for k in range(2):
                        ni = i if k == 0 else i - step
                        nj = j - step if k == 0 else j
                        if ni < 0 or ni >= h or nj < 0 or nj >= w:
                            continue
                        if ni < r0 or ni >= r1:  # another run's row: as the pass began
                            b, y0, x0, d0 = sb[ni, nj], sy[ni, nj], sx[ni, nj], sd[ni, nj]
                        else:
                            b, y0, x0, d0 = fb[ni, nj], fy[ni, nj], fx[ni, nj], fd[ni, nj]
                        if not d0 < np.inf:
                            continue
                        y = y0 + (i - ni)
                        x = x0 + (j - nj)
                        if y < 0 or x < 0 or y >= bh[b] or x >= bw[b]:
                            continue
                        if b == fb[i, j] and y == fy[i, j] and x == fx[i, j]:
                            # Already this pixel's match (the common case in a coherent run):
                            # it earns the bonus without its distance computed again.
                            fs[i, j] = min(fs[i, j], fd[i, j] * bonus)
                            continue
                        if not _allowed(allowed, i, j, bex[b]):
                            continue
                        d = _sqdist(q, i, j, feats, base[b] + y * bw[b] + x, px, py)
                        s = d * bonus
                        if s < fs[i, j]:
                            fb[i, j], fy[i, j], fx[i, j], fd[i, j], fs[i, j] = b, y, x, d, s
    return fb, fy, fx, fd


@nb.njit(cache=True, nogil=True, parallel=True)
def vote_band(  # noqa: C901 (one compiled loop nest)
    fb, fy, fx, row0, rows, bmap, moff, mw, table, radius, weights
):
    """``[10, rows, w]`` maps of band rows ``row0 … row0 + rows − 1``: every pixel averages, with
    ``weights`` (``[2v+1, 2v+1]``), the maps that the matches of the neighbourhoods covering it
    propose; normals renormalised, the rest clamped to [0, 1]."""
    h, w = fb.shape
    v = weights.shape[0] // 2
    out = np.zeros((10, rows, w), np.float32)
    for t in nb.prange(rows):
        i = row0 + t
        acc = np.zeros(10, np.float32)
        for j in range(w):
            acc[:] = 0.0
            total = np.float32(0.0)
            last = -1
            pending = np.float32(0.0)
            for oy in range(-v, v + 1):
                ni = i - oy
                if ni < 0 or ni >= h:
                    continue
                for ox in range(-v, v + 1):
                    nj = j - ox
                    if nj < 0 or nj >= w:
                        continue
                    # The neighbourhood centred at (ni, nj) covers this pixel at offset
                    # (oy, ox) from its centre; its match proposes the maps there.
                    b = fb[ni, nj]
                    m = bmap[b]
                    row = moff[m] + (fy[ni, nj] + radius + oy) * mw[m] + fx[ni, nj] + radius + ox
                    g = weights[oy + v, ox + v]
                    total += g
                    # Coherent neighbours propose the same exemplar pixel: sum their weights
                    # and read the maps once.
                    if row == last:
                        pending += g
                        continue
                    if last >= 0:
                        for c in range(10):
                            acc[c] += pending * table[last, c]
                    last, pending = row, g
            if last >= 0:
                for c in range(10):
                    acc[c] += pending * table[last, c]
            inv = 1.0 / max(total, 1e-12)
            n0, n1, n2 = acc[0] * inv, acc[1] * inv, acc[2] * inv
            norm = max(np.sqrt(n0 * n0 + n1 * n1 + n2 * n2), 1e-12)
            out[0, t, j], out[1, t, j], out[2, t, j] = n0 / norm, n1 / norm, n2 / norm
            for c in range(3, 10):
                out[c, t, j] = min(max(acc[c] * inv, 0.0), 1.0)
    return out
