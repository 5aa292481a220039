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
    # Each field pixel's match as the table row of its neighbourhood's centre and the width of
    # its map image: a tap is then one addition away (rows of the band the vote reaches only).
    lo, hi = max(0, row0 - v), min(h, row0 + rows + v)
    centre = np.empty((hi - lo, w), np.int64)
    width = np.empty((hi - lo, w), np.int64)
    for i in nb.prange(hi - lo):
        for j in range(w):
            b = fb[lo + i, j]
            m = bmap[b]
            width[i, j] = mw[m]
            centre[i, j] = moff[m] + (fy[lo + i, j] + radius) * mw[m] + fx[lo + i, j] + radius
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
                    row = centre[ni - lo, nj] + oy * width[ni - lo, nj] + ox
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


# ---------------------------------------------------------------------------- inverted file
# The index's search (:class:`~swatch.methods.patch.library.Index`): k-means lists of the
# indexed entries, each stored transposed (``[D, n]``), so a query's distances to a list are
# one vectorised loop per dimension. Queries are scanned list by list — all the queries that
# probe a list while it sits in the first-level cache — which on these features is 1.5–1.9×
# faster than scanning query by query (FAISS's CPU inverted file). Distances are exact
# differences, so the lists return FAISS's neighbours.


@nb.njit(cache=True, nogil=True, fastmath=True, inline="always")
def _insert(best_d, best_e, row, s, e):
    """Put ``(s, e)`` into row ``row`` of the sorted k-best arrays (the caller checked that it
    beats the last)."""
    m = best_d.shape[1] - 1
    while m > 0 and best_d[row, m - 1] > s:
        best_d[row, m] = best_d[row, m - 1]
        best_e[row, m] = best_e[row, m - 1]
        m -= 1
    best_d[row, m] = s
    best_e[row, m] = e


@nb.njit(cache=True, nogil=True, fastmath=True, parallel=True)
def nearest_lists(x, centroids_t, k):
    """``[N, k]`` int64 nearest of the ``[D, L]`` (transposed) centroids to each ``[N, D]``
    query, nearest first."""
    nq, d = x.shape
    n = centroids_t.shape[1]
    k = min(k, n)
    best_d = np.full((nq, k), np.inf, np.float32)
    best_e = np.full((nq, k), -1, np.int64)
    chunks = min(nq, 256)
    for ch in nb.prange(chunks):
        acc = np.empty(n, np.float32)
        for q in range(ch * nq // chunks, (ch + 1) * nq // chunks):
            acc[:] = 0.0
            for c in range(d):
                v = x[q, c]
                for j in range(n):
                    t = v - centroids_t[c, j]
                    acc[j] += t * t
            # The previous query's k lists bound this one's k-th nearest from above (the
            # queries are neighbouring photo pixels): the scan then mostly just compares.
            cut = np.float32(np.inf)
            if q > ch * nq // chunks:
                cut = acc[best_e[q - 1, 0]]
                for m in range(1, k):
                    cut = max(cut, acc[best_e[q - 1, m]])
            for j in range(n):
                if acc[j] <= cut and acc[j] < best_d[q, k - 1]:
                    _insert(best_d, best_e, q, acc[j], j)
    return best_e


@nb.njit(cache=True, nogil=True, fastmath=True, parallel=True)
def _scan_lists(x, lists, pair_query, pair_row, bound, offsets, data_t, ids, best_d, best_e):
    """For every (query, list) pair: the k nearest of the list's entries closer than
    ``bound[pair]``, inserted into row ``pair_row[pair]`` of ``best_d`` / ``best_e``.

    Pairs come sorted by list (``lists[pair]``); each run of pairs of one list is one parallel
    task, which copies the list once and scans it for all of them.
    """
    d = x.shape[1]
    k = best_d.shape[1]
    longest = 0
    for g in range(len(offsets) - 1):
        longest = max(longest, offsets[g + 1] - offsets[g])
    starts = np.flatnonzero(np.diff(lists) != 0) + 1
    group_start = np.concatenate((np.zeros(1, np.int64), starts, np.full(1, len(lists))))
    for g in nb.prange(len(group_start) - 1):
        p0, p1 = group_start[g], group_start[g + 1]
        if p0 == p1:
            continue
        lst = lists[p0]
        a, b = offsets[lst], offsets[lst + 1]
        n = b - a
        block = np.ascontiguousarray(data_t[:, a:b])
        acc = np.empty(max(longest, 1), np.float32)
        near_d = np.empty((1, k), np.float32)
        near_j = np.full((1, k), -1, np.int64)
        for p in range(p0, p1):
            q, row = pair_query[p], pair_row[p]
            acc[:n] = 0.0
            for c in range(d):
                v = x[q, c]
                for j in range(n):
                    t = v - block[c, j]
                    acc[j] += t * t
            cut = bound[p]
            # Without a bound, the previous pair's k nearest (a neighbouring photo pixel's, in
            # the same list) bound this one's k-th nearest from above.
            if not cut < np.inf and near_j[0, k - 1] >= 0:
                cut = acc[near_j[0, 0]]
                for m in range(1, k):
                    cut = max(cut, acc[near_j[0, m]])
            near_d[:] = np.inf
            near_j[:] = -1
            for j in range(n):
                s = acc[j]
                if s <= cut and s < near_d[0, k - 1]:
                    _insert(near_d, near_j, 0, s, j)
            for m in range(k):
                best_d[row, m] = near_d[0, m]
                best_e[row, m] = ids[a + near_j[0, m]] if near_j[0, m] >= 0 else -1


@nb.njit(cache=True, nogil=True, parallel=True)
def _merge(best_d, best_e, more_d, more_e, per_query):
    """Insert rows ``q·per_query … (q + 1)·per_query − 1`` of ``more_*`` into row ``q`` of
    ``best_*`` (each row sorted, so a row stops at its first entry that does not beat)."""
    nq, k = best_d.shape
    for q in nb.prange(nq):
        for r in range(q * per_query, (q + 1) * per_query):
            for j in range(k):
                s = more_d[r, j]
                if not s < best_d[q, k - 1]:
                    break
                _insert(best_d, best_e, q, s, more_e[r, j])


def _by_list(lists: np.ndarray) -> np.ndarray:
    """The order that sorts pairs by their list (stable, so results do not depend on it)."""
    return np.argsort(lists, kind="stable")


def search_lists(x, centroids_t, offsets, data_t, ids, probes, k):
    """``(squared distances, entries)``, ``[N, k]`` (entry −1 where fewer were found), of the
    ``k`` nearest entries among the ``probes`` lists nearest each ``[N, D]`` float32 query.

    Args:
        centroids_t: ``[D, L]`` the lists' centroids, transposed.
        offsets: ``[L + 1]`` int64: list ``l`` is columns ``offsets[l] … offsets[l + 1] − 1``.
        data_t: ``[D, M]`` the indexed entries' features, transposed, grouped by list.
        ids: ``[M]`` int64 library entry of each column.

    The nearest list of every query is scanned first; the others then only for entries closer
    than the k-th found there, which spares most of the insertions into the k best.
    """
    nq = len(x)
    best_d = np.full((nq, k), np.inf, np.float32)
    best_e = np.full((nq, k), -1, np.int64)
    if nq == 0:
        return best_d, best_e
    near = nearest_lists(x, centroids_t, probes)
    queries = np.arange(nq, dtype=np.int64)
    order = _by_list(near[:, 0])
    unbounded = np.full(nq, np.inf, np.float32)
    _scan_lists(
        x, near[order, 0], queries[order], queries[order], unbounded, offsets, data_t, ids,
        best_d, best_e,
    )  # fmt: skip
    rest = near.shape[1] - 1
    if rest > 0:
        lists = near[:, 1:].reshape(-1)
        pair_query = np.repeat(queries, rest)
        order = _by_list(lists)
        more_d = np.full((nq * rest, k), np.inf, np.float32)
        more_e = np.full((nq * rest, k), -1, np.int64)
        _scan_lists(
            x, lists[order], pair_query[order], order.astype(np.int64),
            best_d[pair_query[order], k - 1], offsets, data_t, ids, more_d, more_e,
        )  # fmt: skip
        _merge(best_d, best_e, more_d, more_e, rest)
    return best_d, best_e
