"""The assignment out: which exemplar swatch chose where, and its files.

Every pixel is given the exemplar a Gaussian-weighted vote of its neighbourhood chose
(:func:`vote_assignment`): of the exemplar a method copied from, or for the network of the
exemplar nearest by appearance (:func:`appearance_source`), with a confidence (the winner's
share of the vote); user regions override it (:func:`apply_user_regions`).
:func:`write_region_outputs` writes ``assignment.png`` (painted with
:data:`~swatch.regions.masks.PALETTE`, so it can be edited and read back as a regions image),
``confidence.png`` and ``legend.png``, which shows which colour is which exemplar.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from swatch.maps import Svbrdf
from swatch.regions.constraint import feather
from swatch.regions.masks import NAMES, PALETTE, Regions, hex_colour

# The assignment is decided on a copy of at most this many pixels on the long side and
# scaled back: a decision over neighbourhoods of 1 % of the long side needs no more, and a
# 16k photo costs the same as a 1k one.
ASSIGN_SIDE = 1024


def working_size(h: int, w: int) -> tuple[int, int]:
    """The ``(h, w)`` the assignment is decided at: at most :data:`ASSIGN_SIDE` on the long side."""
    s = min(1.0, ASSIGN_SIDE / max(h, w))
    return max(1, round(h * s)), max(1, round(w * s))


def decide(share: torch.Tensor, size: tuple[int, int]) -> tuple[torch.Tensor, torch.Tensor]:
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
    small_hw = working_size(h, w)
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
    return decide(source_shares(source, n_exemplars, window), size)


@torch.no_grad()
def appearance_source(photo: torch.Tensor, exemplars: Sequence[Svbrdf]) -> torch.Tensor:
    """``[1, 1, h, w]``: the exemplar whose appearance each pixel of the photo, shrunk to at
    most :data:`ASSIGN_SIDE` px, is nearest to (the colour lookup's source,
    :func:`swatch.methods.lookup.nearest_colour_lookup`)."""
    from swatch.methods.lookup import nearest_colour_lookup

    h, w = photo.shape[-2:]
    small_hw = working_size(h, w)
    small = photo if small_hw == (h, w) else F.interpolate(photo, size=small_hw, mode="area")
    found: dict = {}
    nearest_colour_lookup(
        small.float().cpu(), [e.to("cpu", torch.float32) for e in exemplars], info=found
    )
    return found["source_exemplar"]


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
