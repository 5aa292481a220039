"""The patch method run over a photo of any size, one band of rows at a time.

:class:`PatchMatcher` is prepared once per photo — light fit and exemplar scales from a
downsampled copy and a few full-resolution strips, then one library and one index — and
:meth:`PatchMatcher.bands` matches and votes the photo band by band. Each band is computed with
``MARGIN`` extra rows above and below, so matches propagate and votes reach across band
boundaries; the band layout depends only on the photo's size, so a photo read whole and the same
photo read row by row from its file give the same maps.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Iterator

import numpy as np
import torch
import torch.nn.functional as F

from swatch.maps import Svbrdf
from swatch.methods.patch import shrinkage
from swatch.methods.patch.config import AUTO_SCALES, PatchConfig
from swatch.methods.patch.library import (
    Index,
    Library,
    build_library,
    gaussian,
    log_image,
    render_block,
    scaled,
)
from swatch.methods.patch.light import FittedLight, fit_light
from swatch.render.geometry import PlaneWindow

# About this many photo pixels are matched per band (≈ 60 MB of features; with the next band
# made while this one is written, larger bands raise the peak memory and run no faster).
BAND_PIXELS = 3 << 18
# Rows computed above and below each band and then dropped: propagation context and the vote's
# reach across the band boundary.
MARGIN = 16
# Rows of a band that one propagation run scans (runs go in parallel; each takes the row before
# it as the pass began).
PROPAGATION_ROWS = 32
# The long side of the downsampled photo the light is fitted on.
PREVIEW_SIDE = 1024
# Photo pixels whose matches vote for each exemplar's scale.
SCALE_QUERIES = 30_000
# The share of them, the most textured, whose matches vote.
SCALE_VOTE_SHARE = 0.25
# How many times more votes an enlarging scale (> 1) needs than the best other to be chosen.
SCALE_MARGIN = 1.5
# Fewer votes than this for an exemplar leave it at the scale nearest 1.
SCALE_MIN_VOTES = 8
# Neighbourhoods of each exemplar at each candidate scale in the scale vote (as many at every
# scale: a scale with more entries would win more matches by their number alone).
SCALE_ENTRIES = 20_000
# Most held-out pixels per exemplar matched to fit its maps' shrinkage.
SHRINK_PIXELS = 1 << 15
# The scale vote's candidates shrink an exemplar to no less than this many pixels on its short
# side (or half its side if that is less): a few thousand neighbourhoods match too few queries.
SCALE_MIN_SIDE = 128

Rows = Callable[[np.ndarray], torch.Tensor]
"""``rows(index)``: the linear, exposure-corrected ``[1, 3, len(index), W]`` photo rows."""


def preview_rows(height: int, width: int) -> tuple[np.ndarray, int]:
    """The rows (every ``f``-th) and column step ``f`` of the photo's downsampled copy."""
    f = max(1, -(-max(height, width) // PREVIEW_SIDE))
    return np.arange(0, height, f), f


def band_rows(height: int, width: int, stride: int) -> int:
    """Rows per band: about :data:`BAND_PIXELS`, a multiple of the query stride."""
    rows = max(4 * MARGIN, BAND_PIXELS // max(width, 1))
    return min(height, max(stride, rows // stride * stride))


def _reflect(index: np.ndarray, n: int) -> np.ndarray:
    """Row indices mirrored at the photo's edges (as ``F.pad(mode="reflect")``)."""
    index = np.abs(index)
    return np.where(index >= n, 2 * (n - 1) - index, index)


def _return_freed_memory() -> None:
    """Hand the heap memory freed by the library's construction back to the system.

    The renders and feature blocks it made (≈ 400 MB for two 1024² exemplars) are freed, but
    glibc keeps such memory for later allocations, and the bands' own allocations do not fit
    into it: without this, the process's peak grows by that much. Elsewhere: nothing.
    """
    import ctypes
    import ctypes.util

    name = ctypes.util.find_library("c")
    try:
        trim = ctypes.CDLL(name).malloc_trim if name else None
    except (OSError, AttributeError):  # not glibc
        return
    if trim is not None:
        trim(0)


class PatchMatcher:
    """The patch method prepared for one photo.

    Args:
        exemplars: batch-1 materials on the CPU, float32.
        rows: reads the photo's rows (see :data:`Rows`).
        photo_hw: the photo's ``(height, width)``.
        config: the settings.
        allowed: ``[H, W]`` int8 exemplar each pixel may copy from (−1: any), or ``None``.

    Raises:
        ValueError: an exemplar smaller than the patch.
    """

    def __init__(
        self,
        exemplars: list[Svbrdf],
        rows: Rows,
        photo_hw: tuple[int, int],
        config: PatchConfig,
        allowed: np.ndarray | None = None,
    ):
        self.cfg, self.rows, self.hw, self.allowed = config, rows, photo_hw, allowed
        self.r = config.patch_size // 2
        self.timings: dict[str, float] = {}
        clock = time.perf_counter()
        g = torch.Generator().manual_seed(config.seed)
        h, w = photo_hw
        index, f = preview_rows(h, w)
        self.preview = rows(index)[..., ::f]
        self.fitted: FittedLight | None = None
        if config.lights == "fit":
            self.fitted = fit_light(
                self.preview,
                exemplars,
                exposure_prior=config.exposure_prior,
                ambient=config.fit_ambient,
                gradient=config.fit_gradient,
                white_balance=config.fit_white_balance,
            )
        clock = self._lap("fit_light_s", clock)
        if config.exemplar_scale is not None:
            self.scales = [config.exemplar_scale] * len(exemplars)
            self.scale_votes = None
        else:
            self.scales, self.scale_votes = self._choose_scales(exemplars, g)
        clock = self._lap("scales_s", clock)
        self.lib = build_library(
            photo_hw, exemplars, [[s] for s in self.scales], config, self.fitted, g
        )
        clock = self._lap("library_s", clock)
        self.index = Index(self.lib, config, g)
        self.exemplar_indexes: dict[int, Index] = {}
        if allowed is not None:
            for k in np.unique(allowed):
                if k >= 0:
                    self.exemplar_indexes[int(k)] = Index(
                        self.lib, config, g, self.lib.entries_of(int(k))
                    )
        clock = self._lap("index_s", clock)
        self.weights = (
            gaussian(config.vote_size).numpy()
            if config.vote_size > 1
            else np.ones((1, 1), np.float32)
        )
        self.centre = self._map_means()
        self.slopes = np.ones_like(self.centre)
        channels = tuple(c for m in config.shrink for c in shrinkage.MAP_CHANNELS[m])
        if channels and self.fitted is not None:
            self.slopes = self._fit_shrinkage(exemplars, channels, g)
        self._lap("shrinkage_s", clock)
        _return_freed_memory()

    def _lap(self, name: str, since: float) -> float:
        now = time.perf_counter()
        self.timings[name] = self.timings.get(name, 0.0) + now - since
        return now

    # ------------------------------------------------------------------ features
    def features(self, ya: int, yb: int, lib: Library | None = None) -> np.ndarray:
        """``[yb − ya, W, D]`` matching features of photo rows ``ya … yb − 1`` (without the place
        on the plane: see :meth:`place`)."""
        lib = lib or self.lib
        h, w = self.hw
        r = self.r
        log = log_image(self.rows(_reflect(np.arange(ya - r, yb + r), h)))
        if self.fitted is not None:
            log = log - self._light_field(ya - r, yb + r)
        return lib.features_of(F.pad(log, (r, r, 0, 0), mode="reflect")).numpy()

    def _light_field(self, ya: int, yb: int) -> torch.Tensor | float:
        """``[1, 3, yb − ya, W]`` log light of photo rows ``ya … yb − 1`` that the library's
        renders do not have: the fitted gradient and white balance (the exposure is on the
        renders)."""
        fl = self.fitted
        gx, gy = fl.gradient
        if gx == gy == 0 and not any(fl.white_balance):
            return 0.0
        h, w = self.hw
        pitch = 2 / max(max(h, w) - 1, 1)
        xs = (torch.arange(w, dtype=torch.float32) - (w - 1) / 2) * pitch
        ys = ((h - 1) / 2 - torch.arange(ya, yb, dtype=torch.float32)) * pitch
        field = gx * xs[None, :] + gy * ys[:, None]
        wb = torch.tensor(fl.white_balance, dtype=torch.float32).view(1, 3, 1, 1)
        return field[None, None] + wb

    def place(self, ya: int, position_weight: float | None = None) -> tuple[float, ...]:
        """``(row, cx, cy, pitch)`` that put band pixels on the plane as the library's last two
        feature columns (see :mod:`~swatch.methods.patch.kernels`)."""
        if position_weight is None:
            position_weight = self.cfg.position_weight
        h, w = self.hw
        pitch = 2 / max(max(h, w) - 1, 1) * position_weight
        return (float(ya), (w - 1) / 2, (h - 1) / 2, pitch)

    def queries(
        self, q: np.ndarray, rows: np.ndarray, cols: np.ndarray, place, lib: Library | None = None
    ) -> np.ndarray:
        """Full feature vectors (with the place on the plane when the library has it) of the
        band pixels ``q[rows][:, cols]``, ``[len(rows)·len(cols), D']``."""
        lib = lib or self.lib
        sub = q[rows][:, cols]
        n = sub.shape[0] * sub.shape[1]
        if lib.features.shape[1] == q.shape[2]:
            return sub.reshape(n, -1)
        row0, cx, cy, pitch = place
        px = (cols - cx) * pitch
        py = (cy - (row0 + rows)) * pitch
        xy = np.stack(np.broadcast_arrays(px[None, :], py[:, None]), -1).astype(np.float32)
        return np.concatenate([sub, xy], -1).reshape(n, -1)

    # ------------------------------------------------------------------ scales
    def _choose_scales(
        self, exemplars: list[Svbrdf], g: torch.Generator
    ) -> tuple[list[float], list[dict]]:
        """Each exemplar's scale: the one whose neighbourhoods most photo pixels match.

        A library of every exemplar at every scale of :data:`AUTO_SCALES` (one place on the
        plane each, as many neighbourhoods at every scale) is searched for the textured pixels
        of a few full-resolution strips of the photo; each exemplar takes the scale of most of
        the matches that landed on it (an enlarging scale only by :data:`SCALE_MARGIN`; ties and
        exemplars matched fewer than :data:`SCALE_MIN_VOTES` times: the scale nearest 1).
        """
        # The place on the plane is left out: with one render per scale, a larger scale covers
        # more of the plane and would win on position alone.
        cfg = dataclasses.replace(self.cfg, position_weight=0.0)
        cands = []
        for e in exemplars:
            side = min(e.height, e.width)
            least = max(min(SCALE_MIN_SIDE, side / 2), 2 * cfg.patch_size)
            cands.append([s for s in AUTO_SCALES if side * s >= least])
        cands = [c or [1.0] for c in cands]
        lib = build_library(self.hw, exemplars, cands, cfg, self.fitted, g, windows=1)
        entries = self._scale_entries(lib, g)
        index = Index(lib, dataclasses.replace(cfg, library_size=len(entries)), g, entries)
        h, w = self.hw
        strips = min(8, max(1, h // 32))
        q = []
        for k in range(strips):
            y = min(max(0, round((k + 0.5) * h / strips) - 16), max(0, h - 32))
            f = self.features(y, min(h, y + 32), lib)
            rows, cols = np.arange(0, f.shape[0], 4), np.arange(0, w, 4)
            q.append(self.queries(f, rows, cols, self.place(y, 0.0), lib))
        q = np.concatenate(q)
        # Only textured neighbourhoods vote: a smooth one is matched about as well by an
        # exemplar at any scale, and best by a blurred (enlarged) one.
        texture = np.square(q[:, : cfg.pca_dims]).sum(1)
        q = q[texture >= np.quantile(texture, 1 - SCALE_VOTE_SHARE)]
        if len(q) > SCALE_QUERIES:
            q = q[torch.randperm(len(q), generator=g)[:SCALE_QUERIES].sort().values.numpy()]
        _, entry = index.query(q)
        b, _, _ = lib.split(entry[:, 0])
        votes = np.bincount(lib.bmap[b], minlength=len(lib.mw))
        map_ex = np.empty(len(lib.mw), np.int64)
        map_ex[lib.bmap] = lib.bex
        scales, report = [], []
        for i in range(len(exemplars)):
            mine = np.flatnonzero(map_ex == i)
            counts = votes[mine]
            sc = lib.map_scale[mine]
            rank = [(counts[j], -abs(math.log(sc[j]))) for j in range(len(mine))]
            best = max(range(len(mine)), key=rank.__getitem__)
            kept = [j for j in range(len(mine)) if sc[j] <= 1]
            if counts.sum() < SCALE_MIN_VOTES:  # too few matches to tell: the scale nearest 1
                best = max(range(len(mine)), key=lambda j: -abs(math.log(sc[j])))
            # An enlarged exemplar must win clearly: enlarging smooths it, and smooth
            # neighbourhoods match a photo's at any scale.
            elif kept and sc[best] > 1:
                unscaled = max(kept, key=rank.__getitem__)
                if counts[best] < SCALE_MARGIN * counts[unscaled]:
                    best = unscaled
            scales.append(float(sc[best]))
            report.append(
                {
                    "scale": float(sc[best]),
                    "votes": dict(zip(sc.tolist(), counts.tolist(), strict=True)),
                }
            )
        return scales, report

    @staticmethod
    def _scale_entries(lib: Library, g: torch.Generator) -> np.ndarray:
        """A seeded subsample of the scale vote's library: as many entries from every block of
        an exemplar (at most :data:`SCALE_ENTRIES`; all of the smallest block's)."""
        sizes = lib.bh.astype(np.int64) * lib.bw
        picked = []
        for i in np.unique(lib.bex):
            blocks = np.flatnonzero(lib.bex == i)
            n = int(min(SCALE_ENTRIES, sizes[blocks].min()))
            for b in blocks:
                pick = torch.randperm(int(sizes[b]), generator=g)[:n].sort().values.numpy()
                picked.append(lib.base[b] + pick)
        return np.concatenate(picked)

    # ------------------------------------------------------------------ matching
    def _grid(
        self,
        q: np.ndarray,
        ya: int,
        yb: int,
        place,
        index: Index | None = None,
        lib: Library | None = None,
    ) -> tuple[np.ndarray, ...]:
        """Index matches of the grid pixels (rows and columns that are multiples of the
        stride) among band rows ``ya … yb − 1``: ``(b, y, x)`` ``[gh, gw, k]`` and the first
        grid row, band-local. ``index``: another index (of ``lib``), unconstrained."""
        lib = lib or self.lib
        s = self.cfg.query_stride
        row0 = -ya % s
        rows, cols = np.arange(row0, yb - ya, s), np.arange(0, q.shape[1], s)
        gh, gw = len(rows), len(cols)
        flat = self.queries(q, rows, cols, place, lib)
        k = self.cfg.candidates
        entry = np.empty((gh * gw, k), np.int64)
        if index is not None:
            entry[:] = index.query(flat, k)[1]
        elif self.allowed is None:
            entry[:] = self.index.query(flat, k)[1]
        else:
            rows = np.arange(ya + row0, yb, s)
            labels = self.allowed[rows][:, ::s].reshape(-1)
            for label in np.unique(labels):
                sel = labels == label
                idx = self.index if label < 0 else self.exemplar_indexes[int(label)]
                entry[sel] = idx.query(flat[sel], k)[1]
        b, y, x = (t.reshape(gh, gw, k) for t in lib.split(entry))
        return b, y, x, row0

    def _field(self, q: np.ndarray, ya: int, place, lib: Library, index: Index) -> tuple:
        """The propagated nearest-neighbour field ``(b, y, x, dist)`` of the ``q`` pixels
        (photo rows from ``ya``) in ``lib`` through ``index``, unconstrained."""
        from swatch.methods.patch import kernels

        cfg = self.cfg
        none = np.zeros((0, 0), np.int8)
        gb, gy, gx, row0 = self._grid(q, ya, ya + q.shape[0], place, index, lib)
        fb, fy, fx, fd = kernels.start_field(
            q, gb, gy, gx, row0, cfg.query_stride, place, lib.features, lib.base, lib.bh,
            lib.bw, lib.bex, none,
        )  # fmt: skip
        kernels.propagate(
            q, fb, fy, fx, fd, place, lib.features, lib.base, lib.bh, lib.bw, lib.bex, none,
            1.0 / (1.0 + cfg.coherence), cfg.propagation_passes, PROPAGATION_ROWS,
        )  # fmt: skip
        return fb, fy, fx, fd

    def band(self, y0: int, y1: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Maps ``[10, y1 − y0, W]``, source exemplar and match distance ``[y1 − y0, W]`` of
        photo rows ``y0 … y1 − 1``."""
        # Imported here: numba (and what it loads, SciPy when installed) only when patch runs.
        from swatch.methods.patch import kernels

        h, _ = self.hw
        lib, cfg = self.lib, self.cfg
        ya, yb = max(0, y0 - MARGIN), min(h, y1 + MARGIN)
        clock = time.perf_counter()
        q = self.features(ya, yb)
        clock = self._lap("features_s", clock)
        place = self.place(ya)
        gb, gy, gx, row0 = self._grid(q, ya, yb, place)
        clock = self._lap("search_s", clock)
        allowed = np.zeros((0, 0), np.int8) if self.allowed is None else self.allowed[ya:yb]
        fb, fy, fx, fd = kernels.start_field(
            q, gb, gy, gx, row0, cfg.query_stride, place, lib.features, lib.base, lib.bh,
            lib.bw, lib.bex, allowed,
        )  # fmt: skip
        clock = self._lap("start_s", clock)
        kernels.propagate(
            q, fb, fy, fx, fd, place, lib.features, lib.base, lib.bh, lib.bw, lib.bex, allowed,
            1.0 / (1.0 + cfg.coherence), cfg.propagation_passes, PROPAGATION_ROWS,
        )  # fmt: skip
        if self.allowed is not None:
            self._match_unmatched(q, place, ya, fb, fy, fx, fd)
        clock = self._lap("propagate_s", clock)
        maps = kernels.vote_band(
            fb,
            fy,
            fx,
            y0 - ya,
            y1 - y0,
            lib.bmap,
            lib.moff,
            lib.mw,
            lib.table,
            self.r,
            self.weights,
        )
        rows = slice(y0 - ya, y1 - ya)
        source = lib.bex[fb[rows]]
        shrinkage.apply_slopes(maps, source, self.centre, self.slopes)
        self._lap("vote_s", clock)
        return maps, source.astype(np.int8), fd[rows]

    # ------------------------------------------------------------------ shrinkage
    def _map_means(self) -> np.ndarray:
        """``[E, 10]`` each exemplar's mean map values (over its first map image)."""
        lib = self.lib
        n_ex = int(lib.bex.max()) + 1
        out = np.zeros((n_ex, 10), np.float32)
        for e in range(n_ex):
            m = lib.bmap[np.flatnonzero(lib.bex == e)[0]]
            end = lib.moff[m + 1] if m + 1 < len(lib.moff) else len(lib.table)
            out[e] = lib.table[lib.moff[m] : end].mean(0)
        return out

    def _fit_shrinkage(
        self, exemplars: list[Svbrdf], channels: tuple[int, ...], g: torch.Generator
    ) -> np.ndarray:
        """``[E, 10]`` slopes of :mod:`~swatch.methods.patch.shrinkage`: each exemplar's
        held-out squares, rendered under the photo's light at random places on its plane,
        matched as photos are against an index of the rest of that exemplar alone (what the look tells of the maps
        within one material; which material a pixel is, is the match's or the regions'
        business)."""
        from swatch.methods.patch import kernels

        lib, cfg, r = self.lib, self.cfg, self.r
        h, w = self.hw
        longest = max(h, w, 2)
        unit = 2 / (longest - 1)  # the photo's pixel pitch on the plane
        n = shrinkage.CELL
        copied, truth, source = [], [], []
        for e in range(len(exemplars)):
            es = scaled(exemplars[e], self.scales[e])
            cells = shrinkage.held_out_cells(es.height, es.width, r)
            budget = max(1, SHRINK_PIXELS // (n * n))
            if len(cells) > budget:  # a seeded few of a large exemplar's
                pick = torch.randperm(len(cells), generator=g)[:budget].sort().values
                cells = [cells[i] for i in pick.tolist()]
            if not cells:
                continue
            blocks = np.flatnonzero(lib.bex == e)
            keep = [
                lib.base[b] + shrinkage.kept_entries(int(lib.bh[b]), int(lib.bw[b]), cells, r)
                for b in blocks
            ]
            # As many indexed neighbourhoods per exemplar as the photo's index holds.
            share = dataclasses.replace(cfg, library_size=cfg.library_size // len(exemplars))
            index = Index(lib, share, g, np.concatenate(keep))
            true = torch.cat([es.normal, es.diffuse, es.roughness, es.specular], 1)[0].numpy()
            where = torch.rand(len(cells), 2, generator=g).tolist()
            for (y, x), (u, v) in zip(cells, where, strict=True):
                # The square and the context its neighbourhoods reach (cells lie ≥ r inside
                # the exemplar), rendered at a random place on the photo's plane.
                cx, cy = (u - 0.5) * (w - 1) * unit, (0.5 - v) * (h - 1) * unit
                part = es.crop(y - r, x - r, n + 2 * r, n + 2 * r)
                log = log_image(render_block(part, self.fitted, PlaneWindow(cx, cy, longest)))
                q = lib.features_of(log).numpy()
                mid = (n + 2 * r - 1) / 2 - r
                place = (0.0, mid - cx / unit, mid + cy / unit, unit * cfg.position_weight)
                fb, fy, fx, _ = self._field(q, 0, place, lib, index)
                maps = kernels.vote_band(
                    fb, fy, fx, 0, n, lib.bmap, lib.moff, lib.mw, lib.table, r, self.weights
                )
                copied.append(maps.reshape(10, -1))
                truth.append(true[:, y : y + n, x : x + n].reshape(10, -1))
                source.append(np.full(n * n, e))
        if not copied:
            return np.ones_like(self.centre)
        return shrinkage.fit_slopes(
            np.concatenate(copied, 1),
            np.concatenate(truth, 1),
            np.concatenate(source),
            self.centre,
            channels,
        )

    def _match_unmatched(self, q, place, ya, fb, fy, fx, fd) -> None:
        """Search the index of its own exemplar for every band pixel that neither its searched
        neighbours nor propagation gave an allowed match (a pixel of one region among another's,
        e.g. dithered on a soft edge), in place."""
        ii, jj = np.nonzero(~np.isfinite(fd))
        if len(ii) == 0:
            return
        row0, cx, cy, pitch = place
        flat = q[ii, jj]
        if self.lib.features.shape[1] > q.shape[2]:
            xy = np.stack([(jj - cx) * pitch, (cy - (row0 + ii)) * pitch], -1).astype(np.float32)
            flat = np.concatenate([flat, xy], -1)
        labels = self.allowed[ya + ii, jj]
        for label in np.unique(labels):
            sel = labels == label
            idx = self.index if label < 0 else self.exemplar_indexes[int(label)]
            d, entry = idx.query(flat[sel], 1)
            b, y, x = self.lib.split(entry[:, 0])
            found = b >= 0
            pick = (ii[sel][found], jj[sel][found])
            fb[pick], fy[pick], fx[pick], fd[pick] = b[found], y[found], x[found], d[found, 0]

    def bands(
        self, on_band: Callable[[int, int], None] | None = None
    ) -> Iterator[tuple[int, np.ndarray, np.ndarray, np.ndarray]]:
        """``(y0, maps, source, distance)`` of each band, top to bottom (see :meth:`band`);
        ``on_band(done, total)`` after each."""
        h, w = self.hw
        step = band_rows(h, w, self.cfg.query_stride)
        total = -(-h // step)
        for k, y0 in enumerate(range(0, h, step)):
            y1 = min(h, y0 + step)
            yield (y0, *self.band(y0, y1))
            if on_band is not None:
                on_band(k + 1, total)

    def info(self) -> dict:
        """What was found and how long each stage took (JSON)."""
        out = {
            "index": self.index.kind,
            "library_entries": int(self.lib.features.shape[0]),
            "indexed_entries": int(len(self.index.ids)),
            "exemplar_scales": self.scales,
            "stage_s": dict(self.timings),
        }
        if self.scale_votes is not None:
            out["scale_votes"] = self.scale_votes
        if self.fitted is not None:
            out["fitted_light"] = self.fitted.to_dict()
        if (self.slopes < 1).any():
            out["shrinkage"] = self.slopes.round(4).tolist()
        return out
