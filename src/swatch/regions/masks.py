"""The user's regions in: a regions image or one mask per exemplar read into :class:`Regions`.

A user says where each exemplar belongs in one of two ways:

* a *regions image* (``regions``): one flat colour per exemplar, in the order the exemplars
  are given, and black (:data:`FREE`) for "let swatch decide". Exemplar k's colour is
  :data:`PALETTE` [k − 1] (the colours ``assignment.png`` uses) or whatever a person paints for
  that colour's name: the image's flat colours are found as modes of its locally flat pixels
  (JPEG noise and brush texture included) and each is read as the palette entry nearest to it
  or to one of that entry's :data:`SWATCHES` (pure red is exemplar 1, pure green exemplar 2,
  …), unless that is ambiguous. Soft (anti-aliased or blurred) edges between two flat colours
  are read as a blend of the two. The reading (:attr:`Regions.reading`) says which colour
  became which exemplar. A one-channel image is read as an index image instead: 0 free, k
  exemplar k.
* one grayscale *mask* per exemplar (``masks``), white where that exemplar belongs; masks
  may be soft and may overlap (overlapping weights are normalised to sum to one).

Both become :class:`Regions`: per-exemplar weights ``[1, K, H, W]`` in [0, 1] with sum ≤ 1
(the rest is free). Masks of another size than the photo are resampled with a warning; a
wrong count, an empty mask, an unknown or ambiguous colour is a
:class:`~swatch.errors.SwatchError` naming the file, raised before any fine-tuning.
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from swatch.errors import ParameterError, SwatchError
from swatch.shapes import check_shape

log = logging.getLogger(__name__)


# Colour of exemplar k (k = 1 … 12) in regions images and assignment.png; a 12-colour set
# chosen to stay apart for common colour blindness and under JPEG compression.
PALETTE: tuple[tuple[int, int, int], ...] = (
    (230, 25, 75),  # 1 red
    (60, 180, 75),  # 2 green
    (0, 130, 200),  # 3 blue
    (255, 225, 25),  # 4 yellow
    (245, 130, 48),  # 5 orange
    (145, 30, 180),  # 6 purple
    (70, 240, 240),  # 7 cyan
    (240, 50, 230),  # 8 magenta
    (210, 245, 60),  # 9 lime
    (250, 190, 212),  # 10 pink
    (0, 128, 128),  # 11 teal
    (170, 110, 40),  # 12 brown
)
FREE = (0, 0, 0)  # black: let swatch decide
NAMES = (
    "red",
    "green",
    "blue",
    "yellow",
    "orange",
    "purple",
    "cyan",
    "magenta",
    "lime",
    "pink",
    "teal",
    "brown",
)
# Colours people paint with, read as palette entry k besides PALETTE[k − 1] itself: the pure
# primaries and secondaries and the usual editor swatches of each name (0 is free).
SWATCHES: dict[int, tuple[tuple[int, int, int], ...]] = {
    0: ((0, 0, 0),),
    1: ((255, 0, 0),),
    2: ((0, 255, 0), (0, 128, 0)),
    3: ((0, 0, 255),),
    4: ((255, 255, 0),),
    5: ((255, 165, 0), (255, 128, 0)),
    6: ((128, 0, 128), (128, 0, 255)),
    7: ((0, 255, 255),),
    8: ((255, 0, 255),),
    9: ((191, 255, 0),),
    10: ((255, 192, 203), (255, 105, 180)),
    11: (),
    12: ((139, 69, 19),),
}
# White and grays name no exemplar: a flat colour nearest one of them is refused (without them,
# white and light gray would be read as pink, the nearest palette colour).
NEUTRALS = ((255, 255, 255), (192, 192, 192), (128, 128, 128))
# Reading a regions image (distances are 8-bit RGB levels; docs/design.md §1.5).
# 1. Flat colours. A pixel is flat (inside a painted area, not on a soft edge) when no channel
# varies by more than FLAT_RANGE across its 3×3 neighbourhood: JPEG noise and ±6 levels of brush
# texture stay inside, a soft edge of four or fewer pixels between two colours does not.
FLAT_RANGE = 24.0
# Flat pixels within CLUSTER_RADIUS of a colour's mode are that colour; distinct painted colours
# must lie further apart (the palette's closest two are ≈ 60 levels apart, JPEG noise ≈ 10).
CLUSTER_RADIUS = 40.0
# A flat colour covers at least FLAT_SHARE of the image and MIN_FLAT_PX pixels; smaller specks
# are stray pixels, read like soft edges. At most MAX_COLOURS are looked for: a regions image
# holds 13 at most, a photo given by mistake thousands.
FLAT_SHARE = 0.001
MIN_FLAT_PX = 4
MAX_COLOURS = 64
# 2. Reading. A flat colour further than READ_DISTANCE from every palette colour and swatch is
# no regions colour. One whose nearest entry is more than AMBIGUOUS_RATIO of its second
# nearest's distance away is about equally near both, so ambiguous (an editor's gold
# (255, 201, 14), 26 levels from yellow and 39 from orange, is 0.68: yellow; indigo
# (63, 72, 204), blue or purple, is 0.9).
READ_DISTANCE = 80.0
AMBIGUOUS_RATIO = 0.8
# 3. Pixels. A flat pixel within COLOUR_TOLERANCE of a flat colour is that colour (JPEG noise
# stays well inside). Any other pixel within BLEND_TOLERANCE of the segment between two flat
# colours is a soft edge, read as that blend (JPEG's chroma subsampling leaves edge pixels up to
# ≈ 35 levels off it), unless it is within SNAP_LEVELS of being exactly one colour (so a palette
# image reads back one-hot). A pixel within SPECK_TOLERANCE of black or of an exemplar's palette
# colour that no flat colour stands for is that colour (an edited assignment.png's lone pixels).
COLOUR_TOLERANCE = 30.0
BLEND_TOLERANCE = 48.0
SNAP_LEVELS = 2.0
SPECK_TOLERANCE = 8.0
# Pixels that are none of these may make up UNKNOWN_SHARE of the image (stray JPEG ringing along
# edges) before the image is refused; they count as free. Large areas of another colour are flat
# colours, read or refused as such.
UNKNOWN_SHARE = 0.01


@dataclass
class Regions:
    """Per-exemplar weights of the user's regions.

    Attributes:
        weights: ``[1, K, H, W]`` in [0, 1], summing to at most 1 per pixel (the rest is free).
        sources: the files they came from (for messages and ``material.json``).
        reading: how a regions image was read, one entry per colour (or index) found, in the
            order of the exemplars, free last: ``colour`` (RGB levels) and ``hex``, or
            ``value`` for an index image; ``pixels`` (those of that colour, soft edges not
            counted) and ``exemplar`` (1 … K, or 0 for free). Empty for masks and tensors.
    """

    weights: torch.Tensor
    sources: list[str]
    reading: list[dict] = field(default_factory=list)

    def __post_init__(self) -> None:
        w = self.weights
        check_shape(w, "1,K,H,W", name="weights")
        if w.shape[1] < 1:
            raise ParameterError("weights", "must hold at least one exemplar's plane, got none")

    @property
    def count(self) -> int:
        return int(self.weights.shape[1])

    @property
    def free(self) -> torch.Tensor:
        """``[1, 1, H, W]``: the share of each pixel left to swatch."""
        return (1 - self.weights.sum(1, keepdim=True)).clamp(0, 1)

    def area(self) -> list[float]:
        """Each exemplar's share of the image."""
        return [float(v) for v in self.weights.mean((0, 2, 3))]

    def describe(self, names: Sequence[str] | None = None) -> str:
        """The reading on one line: ``#ff0000 on 153600 px → exemplar 1; …``.

        Args:
            names: the exemplars' names, shown after their numbers when there is one per
                exemplar.
        """
        if not self.reading:
            return ""
        named = names is not None and len(names) == self.count
        parts = []
        for r in self.reading:
            what = r["hex"] if "hex" in r else f"value {r['value']}"
            k = r["exemplar"]
            to = "free" if k == 0 else f"exemplar {k}" + (f" ({names[k - 1]})" if named else "")
            parts.append(f"{what} on {r['pixels']} px → {to}")
        return "; ".join(parts)

    def to_dict(self) -> dict:
        out = {"sources": self.sources, "area": self.area(), "free": float(self.free.mean())}
        if self.reading:
            out["reading"] = self.reading
        return out


def hex_colour(colour: Sequence[float]) -> str:
    """``#rrggbb`` of an RGB colour in 8-bit levels."""
    return "#" + "".join(f"{round(float(c)):02x}" for c in colour)


def palette_text(n: int = 3) -> str:
    """The first ``n`` palette entries as ``1 red #e6194b, 2 green #3cb44b, …`` (for messages)."""
    shown = [f"{k + 1} {NAMES[k]} {hex_colour(PALETTE[k])}" for k in range(min(n, len(PALETTE)))]
    return ", ".join(shown) + (", …" if n < len(PALETTE) else "")


# ---------------------------------------------------------------------------- masks in
def _levels(path: str | Path) -> np.ndarray:
    from swatch.images.decode import read_image

    arr = read_image(path)  # float32 H×W×C in [0, 1] (C ∈ {1, 3})
    return np.clip(arr, 0, 1) * 255.0


def _index_levels(path: str | Path) -> np.ndarray:
    """The integers an index image stores, whatever its bit depth: 1 in a 16-bit PNG is
    exemplar 1, not 1/65535 of white (which :func:`_levels` would round to 0, all free)."""
    from swatch.images.decode import read_image_with_info

    arr, info = read_image_with_info(path)
    if info.is_float:  # float files hold the indices as they are
        return arr
    return np.clip(arr, 0, 1) * float(2**info.bits - 1)


def _resampled(weights: torch.Tensor, size: tuple[int, int], source: str) -> torch.Tensor:
    """Weights at the photo's ``size`` (area filter when shrinking, bilinear otherwise)."""
    h, w = weights.shape[-2:]
    if (h, w) == tuple(size):
        return weights
    log.warning(
        "%s: mask is %dx%d px, the photo %dx%d px; resampled to the photo",
        source,
        w,
        h,
        *size[::-1],
    )
    shrink = size[0] < h and size[1] < w
    mode = "area" if shrink else "bilinear"
    kwargs = {} if shrink else {"align_corners": False}
    return F.interpolate(weights, size=size, mode=mode, **kwargs).clamp(0, 1)


@functools.cache
def _anchors() -> tuple[torch.Tensor, torch.Tensor]:
    """Every colour a flat colour is compared with, ``[A, 3]``, and its entry ``[A]``: 0 free,
    k exemplar k, ``len(PALETTE) + 1`` neutral (no exemplar)."""
    colours, entries = [], []
    for k in range(len(PALETTE) + 1):
        own = (FREE,) if k == 0 else (PALETTE[k - 1],)
        for c in own + SWATCHES.get(k, ()):
            colours.append(c)
            entries.append(k)
    for c in NEUTRALS:
        colours.append(c)
        entries.append(len(PALETTE) + 1)
    return torch.tensor(colours, dtype=torch.float32), torch.tensor(entries)


def _entry_text(k: int) -> str:
    return "free" if k == 0 else f"exemplar {k} ({NAMES[k - 1]})"


def read_colour(colour: Sequence[float]) -> tuple[int | None, str]:
    """Which entry a flat colour of a regions image means.

    Returns:
        ``(entry, why)``: entry 0 (free) or k (exemplar k) and ``""``; or ``None`` and why not
        (near no palette colour, a neutral, or about equally near two entries).
    """
    anchors, entries = _anchors()
    d = (anchors - torch.as_tensor(colour, dtype=torch.float32)).norm(dim=1)
    n = len(PALETTE) + 2
    per_entry = torch.full((n,), float("inf")).scatter_reduce(0, entries, d, "amin")
    (d1, d2), (e1, e2) = per_entry.topk(2, largest=False)
    e1, e2, d1, d2 = int(e1), int(e2), float(d1), float(d2)
    if d1 > READ_DISTANCE:
        return None, "none: near no palette colour"
    if e1 == n - 1:
        return None, "none: white and gray are no regions colours"
    if d1 > AMBIGUOUS_RATIO * d2:
        other = "none (white or gray)" if e2 == n - 1 else _entry_text(e2)
        return None, f"{_entry_text(e1)} or {other}? about equally near both"
    return e1, ""


def _weighted_median(colours: torch.Tensor, counts: torch.Tensor) -> torch.Tensor:
    """Per-channel median of ``colours [n, 3]`` each counted ``counts [n]`` times: the colour a
    JPEG or a brush leaves most pixels at, not pulled by its ringing."""
    out = []
    for c in range(3):
        v, order = colours[:, c].sort()
        cum = counts[order].cumsum(0)
        out.append(v[int((2 * cum >= cum[-1]).nonzero()[0])])
    return torch.stack(out)


def _range3(u: torch.Tensor, dim: int, pick) -> torch.Tensor:
    """``pick`` (torch.maximum or torch.minimum) of each value and its two neighbours along
    ``dim`` (one at the border)."""
    n = u.shape[dim]
    if n == 1:
        return u
    pair = pick(u.narrow(dim, 0, n - 1), u.narrow(dim, 1, n - 1))  # of j and j + 1
    ends = (pair.narrow(dim, 0, 1), pair.narrow(dim, n - 2, 1))
    inner = pick(pair.narrow(dim, 0, n - 2), pair.narrow(dim, 1, n - 2))
    return torch.cat([ends[0], inner, ends[1]], dim)


def _flat_pixels(u: torch.Tensor) -> torch.Tensor:
    """``[H·W]`` bool: pixels of ``u [3, H, W]`` (uint8) none of whose channels varies by more
    than :data:`FLAT_RANGE` over their 3×3 neighbourhood."""
    hi = _range3(_range3(u, 1, torch.maximum), 2, torch.maximum)
    lo = _range3(_range3(u, 1, torch.minimum), 2, torch.minimum)
    return ((hi - lo) <= FLAT_RANGE).all(0).flatten()


def _flat_colours(colours: torch.Tensor, counts: torch.Tensor, n_pixels: int):
    """The flat colours of a regions image of ``n_pixels``, from its distinct colours
    ``colours [D, 3]`` and how many flat pixels each has, ``counts [D]``; most common first.

    The most common colour left and every colour within :data:`CLUSTER_RADIUS` of it form one
    flat colour, represented by their per-channel median, until none is left. Colours of fewer
    than :data:`MIN_FLAT_PX` flat pixels or :data:`FLAT_SHARE` of the image are dropped
    (specks, JPEG ringing).

    Returns:
        ``(colour [3], flat pixels)`` per flat colour.
    """
    left = counts.clone()
    least = max(MIN_FLAT_PX, FLAT_SHARE * n_pixels)
    found = []
    for _ in range(MAX_COLOURS):
        peak = int(left.argmax())
        if int(left[peak]) == 0:
            break
        member = (left > 0) & ((colours - colours[peak]).norm(dim=1) <= CLUSTER_RADIUS)
        total = int(left[member].sum())
        if total >= least:
            found.append((_weighted_median(colours[member], left[member]), total))
        left[member] = 0
    return sorted(found, key=lambda f: -f[1])


def _reading_error(path: str, reading: list[dict], what: str) -> SwatchError:
    """One line listing every colour found, its pixels and what it would be read as."""

    def target(r: dict) -> str:
        if r["exemplar"] is None:
            return r["why"]
        return _entry_text(r["exemplar"]) + (f", {r['why']}" if r["why"] else "")

    listed = "; ".join(f"{r['hex']} on {r['pixels']} px → {target(r)}" for r in reading)
    return SwatchError(
        f"{what}: {listed}",
        path=path,
        fix=f"paint each exemplar's region in one colour near its palette colour "
        f"({palette_text()}; pure red, green, blue, … are read as those) and free areas black, "
        "or give one grayscale mask per exemplar",
    )


def _points(
    flat_found: list[tuple[torch.Tensor, int]], n_exemplars: int
) -> tuple[torch.Tensor, list[int | None], list[str], int]:
    """The colours a pixel may be, ``[P, 3]``, with the entry each is read as (None:
    unreadable, and why) and how many of them are flat colours (``flat_found``, first).

    After the flat colours come black and the exemplars' own palette colours that no flat
    colour stands for, for specks too small to be flat colours (an edited ``assignment.png``).
    """
    points = [c for c, _ in flat_found]
    read = [read_colour(c) for c in points]
    n_flat = len(points)
    for k, c in enumerate((FREE, *PALETTE[:n_exemplars])):
        c = torch.tensor(c, dtype=torch.float32)
        if all(float((c - q).norm()) > COLOUR_TOLERANCE for q in points[:n_flat]):
            points.append(c)
            read.append((k, ""))
    return torch.stack(points), [e for e, _ in read], [w for _, w in read], n_flat


def _check_reading(reading: list[dict], n_exemplars: int, path: str) -> None:
    """Refuse a reading with an unreadable colour, two flat colours read as one exemplar (the
    user meant two things, or one thing twice) or a colour beyond the exemplars."""
    by_entry: dict[int, list[dict]] = {}
    for r in reading:
        if r["flat"] and r["exemplar"]:
            by_entry.setdefault(r["exemplar"], []).append(r)
    shared = [rs for rs in by_entry.values() if len(rs) > 1]
    for rs in shared:
        for r in rs:
            r["why"] = "as is " + ", ".join(q["hex"] for q in rs if q is not r)
    if shared or any(r["exemplar"] is None for r in reading):
        raise _reading_error(path, reading, "cannot tell which exemplar each colour is for")
    beyond = [r for r in reading if r["exemplar"] > n_exemplars]
    if beyond:
        r = beyond[0]
        k = r["exemplar"]
        raise SwatchError(
            f"holds the colour of exemplar {k} ({NAMES[k - 1]} {hex_colour(PALETTE[k - 1])}) as "
            f"{r['hex']} on {r['pixels']} px, but only {n_exemplars} exemplar(s) were given",
            path=path,
            fix="give the exemplars in the order of the colours, or repaint that region",
        )


def _blend(
    pix: torch.Tensor, pts: torch.Tensor, ends: list[int]
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Each colour ``pix [n, 3]`` as a blend of two of the points ``ends``: ``(t, residual,
    a, b)``, the colour being nearest ``(1 − t)·pts[a] + t·pts[b]`` at ``residual`` levels
    (infinite with fewer than two ends)."""
    n = pix.shape[0]
    t_all, r_all = torch.zeros(n), torch.full((n,), float("inf"))
    a_all, b_all = torch.zeros(n, dtype=torch.long), torch.zeros(n, dtype=torch.long)
    if len(ends) < 2:
        return t_all, r_all, a_all, b_all
    pairs = torch.tensor(ends)[torch.triu_indices(len(ends), len(ends), 1)]
    a, b = pts[pairs[0]], pts[pairs[1]]  # [Q, 3]
    ab = b - a
    for chunk in torch.arange(n).split(1 << 15):
        p = pix[chunk][:, None]  # [c, 1, 3]
        t = (((p - a) * ab).sum(-1) / (ab * ab).sum(-1)).clamp(0, 1)  # [c, Q]
        r, k = (p - (a + t[..., None] * ab)).norm(dim=-1).min(1)
        t_all[chunk], r_all[chunk] = t[torch.arange(len(chunk)), k], r
        a_all[chunk], b_all[chunk] = pairs[0][k], pairs[1][k]
    return t_all, r_all, a_all, b_all


def _distinct(u: torch.Tensor, flat: torch.Tensor):
    """The distinct colours of ``u [3, H, W]`` (uint8): ``(colours [D, 3], pixels [D], flat
    pixels [D], index [H·W])``, the index being each pixel's colour's row."""
    codes = (u[0].int() << 16 | u[1].int() << 8 | u[2].int()).flatten().long()
    if codes.numel() < 1 << 22:  # sorting few pixels costs less than tables of 2^24 colours
        present, index, every = torch.unique(codes, return_inverse=True, return_counts=True)
    else:  # counted in one pass over every 24-bit colour
        every = torch.bincount(codes, minlength=1 << 24)
        present = every.nonzero()[:, 0]
        every = every[present]
        row = torch.full((1 << 24,), -1, dtype=torch.long)
        row[present] = torch.arange(len(present))
        index = row[codes]
    colours = torch.stack([present >> 16, (present >> 8) & 255, present & 255], 1).float()
    flat_n = torch.bincount(index[flat], minlength=len(present))
    return colours, every, flat_n, index


def _colour_weights(
    levels: np.ndarray, n_exemplars: int, path: str
) -> tuple[torch.Tensor, list[dict]]:
    """``[1, K, H, W]`` and the reading (:attr:`Regions.reading`) of an RGB regions image: its
    flat colours read as palette entries (:func:`read_colour`), blends of two, black.

    Every decision but flatness depends on a pixel's colour alone, so it is made once per
    distinct colour (8-bit) and looked up per pixel.
    """
    h, w, _ = levels.shape
    u = torch.from_numpy(np.ascontiguousarray(np.rint(levels).astype(np.uint8).transpose(2, 0, 1)))
    flat = _flat_pixels(u)
    colours, n_px, n_flat_px, row = _distinct(u, flat)
    pts, entry, why, n_flat = _points(_flat_colours(colours, n_flat_px, h * w), n_exemplars)
    # Each colour's nearest point within that point's reach: a flat colour's, or a speck's,
    # which must be its palette colour nearly exactly so that JPEG's edge pixels near a palette
    # colour are read as the blends they are.
    tol = torch.full((len(pts),), SPECK_TOLERANCE)
    tol[:n_flat] = COLOUR_TOLERANCE
    d = torch.cdist(colours, pts)
    best_d, best = d.masked_fill(d > tol, float("inf")).min(1)
    exact = best_d.isfinite()
    counts = torch.zeros(len(pts), dtype=torch.long).index_add_(0, best[exact], n_px[exact])
    counts = counts.tolist()
    # Every flat colour, and the specks' colours that some pixel is: by exemplar, free last.
    listed = sorted(
        (i for i in range(len(pts)) if counts[i] or i < n_flat),
        key=lambda i: (entry[i] is None, entry[i] == 0, entry[i] or 0, -counts[i]),
    )
    reading = [
        {
            "colour": [round(float(v)) for v in pts[i]],
            "hex": hex_colour(pts[i]),
            "pixels": counts[i],
            "exemplar": entry[i],
            "why": why[i],
            "flat": i < n_flat,
        }
        for i in listed
    ]
    _check_reading(reading, n_exemplars, path)

    # A flat pixel within reach of a point is that point's entry. Any other is a blend of two
    # flat colours (a soft edge; never of a colour that is nowhere flat, which could fit a blend
    # by accident), unless it is (nearly) exactly one colour or too far from every blend.
    to_entry = torch.tensor(entry)
    one = torch.zeros(len(colours), n_exemplars + 1)
    one[exact, to_entry[best[exact]]] = 1
    t, resid, a, b = _blend(colours, pts, list(range(n_flat)))
    point = exact & ((best_d <= resid + SNAP_LEVELS) | (resid > BLEND_TOLERANCE))
    mix = ~point & (resid <= BLEND_TOLERANCE)
    soft = torch.where(point[:, None], one, 0.0)
    soft[mix, to_entry[a[mix]]] += 1 - t[mix]
    soft[mix, to_entry[b[mix]]] += t[mix]
    snap = flat & exact[row]
    unknown = ~snap & ~(point | mix)[row]
    if int(unknown.sum()) > UNKNOWN_SHARE * h * w:
        i = int(torch.where(~(point | mix), n_px - n_flat_px, 0).argmax())
        raise _reading_error(
            path,
            reading,
            f"holds {int(unknown.sum())} px that are neither one of its flat colours nor a "
            f"blend of two (most often {hex_colour(colours[i])}), so it is no regions image; "
            "its flat colours",
        )
    for r in reading:
        del r["why"], r["flat"]
    weights = torch.stack(
        [torch.where(snap, one[:, k][row], soft[:, k][row]) for k in range(1, n_exemplars + 1)]
    )
    return weights.reshape(1, n_exemplars, h, w), reading


def _index_weights(
    levels: np.ndarray, n_exemplars: int, path: str
) -> tuple[torch.Tensor, list[dict]]:
    """``[1, K, H, W]`` and the reading of a one-channel index image (0 free, k exemplar k)."""
    idx = np.rint(levels[..., 0]).astype(np.int64)
    bad = np.unique(idx[(idx < 0) | (idx > n_exemplars)])
    if bad.size:
        raise SwatchError(
            f"holds value {int(bad[0])}, which is no exemplar index (0 free, 1–{n_exemplars})",
            path=path,
            fix="use an index image (0 free, k = exemplar k), a colour image in the regions "
            "palette, or one grayscale mask per exemplar",
        )
    values, counts = np.unique(idx, return_counts=True)
    order = np.argsort(np.where(values == 0, np.iinfo(np.int64).max, values))  # free last
    reading = [
        {"value": int(values[i]), "pixels": int(counts[i]), "exemplar": int(values[i])}
        for i in order
    ]
    t = torch.from_numpy(idx)
    return F.one_hot(t, n_exemplars + 1)[..., 1:].permute(2, 0, 1)[None].float(), reading


def _check_not_empty(weights: torch.Tensor, sources: Sequence[str], colour: bool) -> None:
    """An exemplar with no pixel at all is a mistake in a mask; in a regions image only when no
    free pixel is left for it either (painting only some exemplars' regions is allowed)."""
    present = weights.amax((0, 2, 3)) > 0.5
    free = float((1 - weights.sum(1)).amax()) > 0.5
    if colour and not bool(present.any()):
        raise SwatchError(
            "assigns no pixel to any exemplar (it is all black)",
            path=sources[0],
            fix=f"paint exemplar k's region in palette colour k ({palette_text()})",
        )
    for k, ok in enumerate(present.tolist()):
        if ok or (colour and free):
            continue
        what = (
            f"the colour of exemplar {k + 1} ({NAMES[k]} {hex_colour(PALETTE[k])})"
            if colour
            else "it"
        )
        raise SwatchError(
            f"gives exemplar {k + 1} no pixel: no pixel of {what} is at least half set",
            path=sources[k if not colour else 0],
            fix="paint that exemplar's region, or leave that exemplar out",
        )


def regions_from_image(
    path: str | Path, n_exemplars: int, size: tuple[int, int] | None = None
) -> Regions:
    """Read a regions image (flat colours, see the module docstring, or a one-channel index
    image).

    Args:
        path: the image.
        n_exemplars: how many exemplars the transfer has (colours beyond are refused).
        size: ``(H, W)`` of the photo; the weights are resampled to it with a warning.

    Returns:
        The weights, with :attr:`Regions.reading` saying which colour became which exemplar.

    Raises:
        SwatchError: naming ``path``: a colour that is near no palette colour or swatch, about
            equally near two, or read as the same exemplar as another (listing every colour
            found, its pixels and its reading); pixels that are neither a flat colour nor a
            blend of two; an unknown index; a colour beyond the exemplars; or an exemplar that
            would appear nowhere.
    """
    _check_count(n_exemplars)
    levels = _levels(path)
    colour = levels.shape[2] == 3 and not _is_gray(levels)
    if colour:
        weights, reading = _colour_weights(levels, n_exemplars, str(path))
    else:
        weights, reading = _index_weights(_index_levels(path), n_exemplars, str(path))
    _check_not_empty(weights, [str(path)], colour=True)
    if size is not None:
        weights = _resampled(weights, size, str(path))
    return Regions(weights, [str(path)], reading)


def _is_gray(levels: np.ndarray) -> bool:
    return bool(np.abs(levels - levels[..., :1]).max() < 0.5)


def regions_from_masks(
    paths: Sequence[str | Path], n_exemplars: int, size: tuple[int, int] | None = None
) -> Regions:
    """Read one grayscale mask per exemplar (white: that exemplar; soft values blend).

    Raises:
        ParameterError: ``masks`` has another count than there are exemplars.
        SwatchError: naming the file: a mask that sets no pixel.
    """
    _check_count(n_exemplars)
    if len(paths) != n_exemplars:
        raise ParameterError(
            "masks",
            f"has {len(paths)} mask(s) for {n_exemplars} exemplar(s)",
            fix="give one mask per exemplar, in the order of the exemplars",
        )
    planes = []
    for p in paths:
        levels = _levels(p)
        plane = torch.from_numpy(levels.mean(2) / 255.0).float()[None, None]
        if planes and plane.shape != planes[0].shape:
            plane = F.interpolate(plane, size=planes[0].shape[-2:], mode="bilinear").clamp(0, 1)
            log.warning("%s: mask size differs from the first mask's; resampled", p)
        planes.append(plane)
    weights = torch.cat(planes, 1)
    _check_not_empty(weights, [str(p) for p in paths], colour=False)
    total = weights.sum(1, keepdim=True)
    weights = torch.where(total > 1, weights / total.clamp_min(1e-12), weights)
    if size is not None:
        weights = _resampled(weights, size, str(paths[0]))
    return Regions(weights, [str(p) for p in paths])


def _check_count(n_exemplars: int) -> None:
    if not 1 <= n_exemplars <= len(PALETTE):
        raise ParameterError(
            "regions",
            f"work with 1 to {len(PALETTE)} exemplars, got {n_exemplars}",
            fix=f"give at most {len(PALETTE)} exemplars",
        )


def load_regions(
    regions=None, masks: Sequence | None = None, *, n_exemplars: int, size: tuple[int, int]
) -> Regions | None:
    """The user's regions from a regions image or tensor (``regions``) or masks (``masks``).

    ``regions`` may be a path, a :class:`Regions`, or a ``[1, K, H, W]`` weight tensor.

    Raises:
        ParameterError: both given, or a tensor of the wrong shape.
        SwatchError: see :func:`regions_from_image` and :func:`regions_from_masks`.
    """
    if regions is not None and masks:
        raise ParameterError(
            "regions", "and masks were both given", fix="give a regions image or masks, not both"
        )
    if regions is None and not masks:
        return None
    if masks:
        return regions_from_masks(list(masks), n_exemplars, size)
    if isinstance(regions, Regions | torch.Tensor):
        r = regions if isinstance(regions, Regions) else Regions(regions.float(), ["tensor"])
        if r.count != n_exemplars:
            raise ParameterError(
                "regions", f"has {r.count} weight plane(s) for {n_exemplars} exemplar(s)"
            )
        return Regions(_resampled(r.weights.clamp(0, 1), size, r.sources[0]), r.sources)
    return regions_from_image(regions, n_exemplars, size)
