"""Regions: which exemplar goes where (masks in) and which one swatch chose (masks out).

**Masks in.** A user says where each exemplar belongs in one of two ways:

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

**Masks used** (:func:`match_region_statistics`). The transfer runs as without regions; then,
inside each region, every channel of the constrained maps (roughness and specular by
default) is moved to that region's exemplar's statistics: y = μ_e + g·(x − μ_r), where μ_r,
σ_r are the region's weighted mean and spread in the prediction, μ_e, σ_e the exemplar's, and
g = min(σ_e / σ_r, ``max_gain``) (the net's within-region detail is kept, never amplified
into noise). The corrected maps are blended in with the region's weights feathered by a
Gaussian, so unmasked pixels stay exactly as they were. It costs a few array passes, no
second fine-tune.

**Masks out** (:func:`assign`). Every pixel is given the exemplar whose maps its own
neighbourhood of the result most resembles (Gaussian-weighted local means of diffuse,
roughness and specular against each exemplar's, in units of the exemplars' spread), and a
confidence (the chosen exemplar's softmax share). ``assignment.png`` paints the choice with
:data:`PALETTE`, so it can be edited and read back as a regions image; ``legend.png`` beside it
shows which colour is which exemplar.
"""

from __future__ import annotations

import functools
import logging
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from swatch.errors import ParameterError, SwatchError
from swatch.maps import Svbrdf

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
MAPS = ("diffuse", "roughness", "specular")
# The assignment is decided on a copy of at most this many pixels on the long side and
# scaled back: a decision over neighbourhoods of 1 % of the long side needs no more, and a
# 16k photo costs the same as a 1k one.
ASSIGN_SIDE = 1024


@dataclass(frozen=True)
class RegionConfig:
    """How regions constrain the result (:func:`match_region_statistics`)."""

    maps: tuple[str, ...] = ("roughness", "specular")  # maps moved to the exemplar's statistics
    feather: float = 0.005  # Gaussian σ of the blend edge, as a share of the photo's long side
    max_gain: float = 1.0  # most the prediction's spread is scaled up by inside a region

    def __post_init__(self) -> None:
        maps = tuple(self.maps)
        bad = [m for m in maps if m not in MAPS]
        if bad or not maps:
            raise ParameterError(
                "maps",
                f"must name some of {', '.join(MAPS)}, got {list(self.maps)}",
                fix="use maps=('roughness', 'specular')",
            )
        object.__setattr__(self, "maps", maps)
        if not (math.isfinite(self.feather) and 0 <= self.feather <= 0.25):
            raise ParameterError(
                "feather", f"must lie in [0, 0.25], got {self.feather}", fix="use feather=0.005"
            )
        if not (math.isfinite(self.max_gain) and self.max_gain > 0):
            raise ParameterError(
                "max_gain", f"must be a positive number, got {self.max_gain}", fix="use max_gain=1"
            )

    def to_dict(self) -> dict:
        return asdict(self)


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
        if w.ndim != 4 or w.shape[0] != 1 or w.shape[1] < 1:
            raise ValueError(f"region weights must be [1, K, H, W], got {list(w.shape)}")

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


# ---------------------------------------------------------------------------- masks used
def allowed_exemplars(regions: Regions) -> torch.Tensor:
    """``[H, W]`` int8: the exemplar (0-based) each pixel's region gives it, −1 where the pixel
    is mostly free — what a method that honours regions while matching may copy from there.
    A soft edge goes to the larger share; the method's vote blends across it."""
    w = regions.weights[0]
    shares = torch.cat([regions.free[0], w])  # [1 + K, H, W]
    return (shares.argmax(0) - 1).to(torch.int8)


def feather(weights: torch.Tensor, sigma: float) -> torch.Tensor:
    """Blur ``[1, K, H, W]`` weights (and the free share with them, so sums stay ≤ 1) with a
    separable Gaussian of ``sigma`` pixels; ``sigma`` < 0.5 returns them as they are."""
    if sigma < 0.5:
        return weights
    r = max(1, math.ceil(3 * sigma))
    x = torch.arange(-r, r + 1, dtype=torch.float32)
    g = torch.exp(-0.5 * (x / sigma) ** 2)
    g = g / g.sum()
    k = weights.shape[1]
    pad_mode = "reflect" if min(weights.shape[-2:]) > r else "replicate"
    y = F.pad(weights, (r, r, 0, 0), mode=pad_mode)
    y = F.conv2d(y, g.view(1, 1, 1, -1).expand(k, 1, 1, -1), groups=k)
    y = F.pad(y, (0, 0, r, r), mode=pad_mode)
    y = F.conv2d(y, g.view(1, 1, -1, 1).expand(k, 1, -1, 1), groups=k)
    return y.clamp(0, 1)


def _weighted_moments(x: torch.Tensor, w: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-channel weighted mean and standard deviation of ``x [1, C, H, W]`` under ``w``."""
    total = w.sum().clamp_min(1e-12)
    mean = (x * w).sum((0, 2, 3)) / total
    var = ((x - mean.view(1, -1, 1, 1)) ** 2 * w).sum((0, 2, 3)) / total
    return mean, var.clamp_min(0).sqrt()


def match_region_statistics(
    svbrdf: Svbrdf,
    exemplars: Sequence[Svbrdf],
    regions: Regions | torch.Tensor,
    config: RegionConfig | None = None,
) -> tuple[Svbrdf, dict]:
    """Move each region's maps to its exemplar's statistics (see the module docstring).

    Args:
        svbrdf: the transfer's result, batch 1, ``H × W``.
        exemplars: the K exemplars, in the order of the region planes.
        regions: :class:`Regions` or ``[1, K, H, W]`` weights at ``H × W``.
        config: :class:`RegionConfig`.

    Returns:
        ``(svbrdf, info)``: the constrained result (a new object) and, per exemplar and map,
        the region's mean before and after and the exemplar's mean.

    Raises:
        ValueError: the weights do not match the result's size or the exemplars' count.
    """
    cfg = config or RegionConfig()
    w = regions.weights if isinstance(regions, Regions) else regions
    if w.shape[-2:] != (svbrdf.height, svbrdf.width) or w.shape[1] != len(exemplars):
        raise ValueError(
            f"region weights {list(w.shape)} do not fit a {svbrdf.width}x{svbrdf.height} "
            f"result with {len(exemplars)} exemplars"
        )
    w = w.to(svbrdf.diffuse.device, svbrdf.diffuse.dtype)
    blend = feather(w, cfg.feather * max(svbrdf.height, svbrdf.width))
    out = svbrdf.clone()
    info: dict = {}
    for name in cfg.maps:
        x = getattr(svbrdf, name)
        acc = x * (1 - blend.sum(1, keepdim=True)).clamp(0, 1)
        for k, e in enumerate(exemplars):
            wk = w[:, k : k + 1]
            if float(wk.sum()) < 1:
                acc = acc + blend[:, k : k + 1] * x
                continue
            mu_r, sd_r = _weighted_moments(x, wk)
            ex_map = getattr(e, name).to(x.device, x.dtype)
            mu_e, sd_e = _weighted_moments(ex_map, torch.ones_like(ex_map[:, :1]))
            gain = torch.where(
                sd_r > 1e-6, (sd_e / sd_r.clamp_min(1e-6)).clamp(max=cfg.max_gain), 0.0
            )
            y = mu_e.view(1, -1, 1, 1) + gain.view(1, -1, 1, 1) * (x - mu_r.view(1, -1, 1, 1))
            acc = acc + blend[:, k : k + 1] * y.clamp(0, 1)
            info.setdefault(f"exemplar_{k + 1}", {})[name] = {
                "region_mean_before": mu_r.mean().item(),
                "exemplar_mean": mu_e.mean().item(),
                "gain": gain.mean().item(),
            }
        setattr(out, name, acc.clamp(0, 1))
    return out, info


# ---------------------------------------------------------------------------- masks out
def _features(svbrdf: Svbrdf) -> torch.Tensor:
    """``[1, 5, H, W]``: log diffuse luminance and chroma, roughness, log specular level."""
    d = svbrdf.diffuse.clamp_min(0)
    lum = d.mean(1, keepdim=True)
    chroma = (d / lum.clamp_min(1e-3))[:, :2] - 1
    spec = svbrdf.specular.mean(1, keepdim=True).clamp_min(0)
    return torch.cat(
        [torch.log(lum + 0.02), 0.5 * chroma, svbrdf.roughness, torch.log(spec + 0.02)], 1
    )


def _local_mean(x: torch.Tensor, sigma: float) -> torch.Tensor:
    if sigma < 0.5:
        return x
    # feather() blurs in the same way; weights in [0, 1] are not required for it.
    lo, hi = x.amin(), x.amax()
    span = (hi - lo).clamp_min(1e-12)
    return feather((x - lo) / span, sigma) * span + lo


@torch.no_grad()
def map_shares(svbrdf: Svbrdf, exemplars: Sequence[Svbrdf], window: float = 0.01) -> torch.Tensor:
    """``[1, K, h, w]``: how much each pixel of a result resembles each exemplar, on a copy of
    at most :data:`ASSIGN_SIDE` px (see :func:`assign`)."""
    h, w = svbrdf.height, svbrdf.width
    small_hw = _assign_size(h, w)
    scale = small_hw[0] / h
    result = svbrdf.detach().to("cpu", torch.float32)
    if small_hw != (h, w):
        result = result.resize(*small_hw)
    sigma = window * max(small_hw)
    f = _local_mean(_features(result), sigma)
    stats = []
    for e in exemplars:
        small = e.detach().to("cpu", torch.float32)
        if scale < 1:  # the photo's pixel scale, so the neighbourhoods match
            small = small.resize(
                max(1, round(small.height * scale)), max(1, round(small.width * scale))
            )
        fe = _local_mean(_features(small), sigma)
        stats.append((fe.mean((0, 2, 3)), fe.std((0, 2, 3))))
    mu = torch.stack([m for m, _ in stats])  # [K, 5]
    spread = torch.stack([s for _, s in stats]).pow(2).mean(0).sqrt()
    spread = torch.maximum(spread, 0.05 * mu.std(0) + 0.02)
    z = (f[0][None] - mu[:, :, None, None]) / spread[None, :, None, None]  # [K, 5, h, w]
    return torch.softmax(-0.5 * (z**2).sum(1), 0)[None]


@torch.no_grad()
def assign(
    svbrdf: Svbrdf, exemplars: Sequence[Svbrdf], window: float = 0.01
) -> tuple[torch.Tensor, torch.Tensor]:
    """Which exemplar each pixel of a result most resembles, and how sure that is.

    Each pixel's features (log diffuse level and chroma, roughness, log specular level),
    averaged over a Gaussian neighbourhood of σ = ``window`` × the long side, are compared with
    each exemplar's mean features, in units of the exemplars' pooled per-feature spread.

    Args:
        svbrdf: the result, batch 1.
        exemplars: the K exemplars.
        window: neighbourhood σ as a share of the long side.

    Returns:
        ``(index [1, 1, H, W] int64 in 0 … K−1, confidence [1, 1, H, W] in [1/K, 1])``: the
        confidence is the chosen exemplar's softmax share of −distance²/2.
    """
    if not exemplars:
        raise ValueError("exemplars must hold at least one material")
    h, w = svbrdf.height, svbrdf.width
    if len(exemplars) == 1:
        return torch.zeros(1, 1, h, w, dtype=torch.long), torch.ones(1, 1, h, w)
    return _decide(map_shares(svbrdf, exemplars, window), (h, w))


def _assign_size(h: int, w: int) -> tuple[int, int]:
    s = min(1.0, ASSIGN_SIDE / max(h, w))
    return max(1, round(h * s)), max(1, round(w * s))


def _decide(share: torch.Tensor, size: tuple[int, int]) -> tuple[torch.Tensor, torch.Tensor]:
    """``(index, confidence)`` at ``size`` from per-exemplar shares ``[1, K, h, w]``."""
    conf, idx = share.max(1, keepdim=True)
    if tuple(share.shape[-2:]) != tuple(size):
        idx = F.interpolate(idx.float(), size=size, mode="nearest").long()
        conf = F.interpolate(conf, size=size, mode="bilinear", align_corners=False)
    return idx, conf


@torch.no_grad()
def source_shares(source: torch.Tensor, n_exemplars: int, window: float = 0.01) -> torch.Tensor:
    """``[1, K, h, w]``: each exemplar's share of a Gaussian-weighted vote of the per-pixel
    source exemplar, on a copy of at most :data:`ASSIGN_SIDE` px (see :func:`vote_assignment`)."""
    h, w = source.shape[-2:]
    small_hw = _assign_size(h, w)
    src = source.cpu()
    # Each exemplar's share of every small pixel, without a full-size one-hot tensor.
    one_hot = torch.cat(
        [
            F.interpolate((src == k).float(), size=small_hw, mode="area")
            if small_hw != (h, w)
            else (src == k).float()
            for k in range(n_exemplars)
        ],
        1,
    )
    share = feather(one_hot, window * max(small_hw))
    return share / share.sum(1, keepdim=True).clamp_min(1e-12)


def vote_assignment(
    source: torch.Tensor,
    n_exemplars: int,
    window: float = 0.01,
    size: tuple[int, int] | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Smooth a per-pixel source exemplar (``[1, 1, H, W]`` int64, e.g. the exemplar a patch
    match or a colour lookup copied from) by a Gaussian-weighted vote of σ = ``window`` × the
    long side; the confidence is the winner's share of the vote. ``size``: the ``(H, W)`` to
    answer at (default the source's)."""
    size = tuple(size or source.shape[-2:])
    if n_exemplars == 1:
        return torch.zeros(1, 1, *size, dtype=torch.long), torch.ones(1, 1, *size)
    return _decide(source_shares(source, n_exemplars, window), size)


@torch.no_grad()
def appearance_source(photo: torch.Tensor, exemplars: Sequence[Svbrdf]) -> torch.Tensor:
    """``[1, 1, h, w]``: the exemplar whose appearance each pixel of the photo, shrunk to at
    most :data:`ASSIGN_SIDE` px, is nearest to (the colour lookup's source,
    :func:`swatch.methods.lookup.nearest_colour_lookup`)."""
    from swatch.methods.lookup import nearest_colour_lookup

    h, w = photo.shape[-2:]
    small_hw = _assign_size(h, w)
    small = photo if small_hw == (h, w) else F.interpolate(photo, size=small_hw, mode="area")
    found: dict = {}
    nearest_colour_lookup(
        small.float().cpu(), [e.to("cpu", torch.float32) for e in exemplars], info=found
    )
    return found["source_exemplar"]


def combined_assignment(
    shares: Sequence[torch.Tensor], size: tuple[int, int]
) -> tuple[torch.Tensor, torch.Tensor]:
    """Several opinions ``[1, K, h, w]`` (e.g. :func:`map_shares` and :func:`source_shares`)
    multiplied and renormalised, decided at ``size``."""
    p = shares[0]
    for q in shares[1:]:
        p = p * q
    return _decide(p / p.sum(1, keepdim=True).clamp_min(1e-12), size)


def encode_assignment(index: torch.Tensor) -> np.ndarray:
    """``H×W×3`` uint8: exemplar k (index k − 1) painted in ``PALETTE[k − 1]``."""
    idx = index.reshape(index.shape[-2:]).cpu().numpy()
    if idx.size and (idx.min() < 0 or idx.max() >= len(PALETTE)):
        raise ValueError(f"assignment indices must lie in 0 … {len(PALETTE) - 1}")
    return np.asarray(PALETTE, dtype=np.uint8)[idx]


def area_fractions(index: torch.Tensor, n_exemplars: int) -> list[float]:
    """Each exemplar's share of the image in an assignment."""
    counts = torch.bincount(index.flatten().cpu(), minlength=n_exemplars).float()
    return [float(v) for v in counts / max(1, index.numel())]


def apply_user_regions(
    index: torch.Tensor, confidence: torch.Tensor, regions: Regions
) -> tuple[torch.Tensor, torch.Tensor]:
    """Where a user region holds at least half a pixel, it is the assignment; its weight is
    the confidence."""
    w = regions.weights.to(confidence.device)
    top, k = w.max(1, keepdim=True)
    user = top >= 0.5
    return torch.where(user, k, index), torch.where(user, top, confidence)


def encode_legend(n_exemplars: int, names: Sequence[str] | None = None) -> np.ndarray:
    """``H×W×3`` uint8: one row per exemplar, its palette swatch, number, hex value, colour name
    and (with one name per exemplar) its name, the key to ``assignment.png``."""
    from PIL import Image, ImageDraw, ImageFont

    if not 1 <= n_exemplars <= len(PALETTE):
        raise ValueError(f"n_exemplars must lie in 1 … {len(PALETTE)}, got {n_exemplars}")
    named = names is not None and len(names) == n_exemplars
    row, pad = 40, 8
    lines = [
        f"{k + 1}  {hex_colour(PALETTE[k])}  {NAMES[k]}" + (f"  {names[k]}" if named else "")
        for k in range(n_exemplars)
    ]
    # Pillow's own font (a scalable one with FreeType, a bitmap one without): no font file to
    # find, and no text anchors, which bitmap fonts lack.
    font = ImageFont.load_default(size=18)
    boxes = [font.getbbox(t) for t in lines]
    width = row + 3 * pad + max(int(b[2]) for b in boxes)
    img = Image.new("RGB", (width, pad + n_exemplars * row), (255, 255, 255))
    draw = ImageDraw.Draw(img)
    for k, (text, box) in enumerate(zip(lines, boxes, strict=True)):
        y = pad + k * row
        draw.rectangle((pad, y, pad + row - pad, y + row - pad - 1), fill=PALETTE[k])
        middle = y + (row - pad) / 2 - (box[1] + box[3]) / 2
        draw.text((row + 2 * pad, middle), text, fill=(0, 0, 0), font=font)
    return np.asarray(img)


def write_region_outputs(
    folder: str | Path,
    index: torch.Tensor,
    confidence: torch.Tensor,
    n_exemplars: int | None = None,
    names: Sequence[str] | None = None,
) -> dict:
    """Write ``assignment.png`` (palette colours), ``confidence.png`` (8-bit gray) and
    ``legend.png`` (:func:`encode_legend`) into ``folder``; returns their names for
    ``material.json``.

    Args:
        n_exemplars: how many exemplars the legend lists (default: those the assignment uses).
        names: the exemplars' names for the legend.
    """
    from swatch.outputs import write_image

    folder = Path(folder)
    if n_exemplars is None:
        n_exemplars = int(index.max()) + 1 if index.numel() else 1
    write_image(encode_assignment(index).astype(np.float32) / 255.0, folder / "assignment.png")
    write_image(confidence.reshape(1, *confidence.shape[-2:]).cpu(), folder / "confidence.png")
    write_image(encode_legend(n_exemplars, names).astype(np.float32) / 255.0, folder / "legend.png")
    return {"assignment": "assignment.png", "confidence": "confidence.png", "legend": "legend.png"}
