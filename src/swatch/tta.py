"""Test-time augmentation: average a prediction over the dihedral group of the tile.

The network is trained with random 90° rotations and flips, but it is not exactly equivariant:
a rotated photo gives maps that differ from the rotated maps by more than float noise. Averaging
the predictions for the 2, 4 or 8 rotated/mirrored copies of each tile (each mapped back, normal
*vectors* included, by :mod:`swatch.augment`) removes that orientation-dependent part of the
error; the cost is one forward pass per copy, i.e. inference only, never fine-tuning.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from swatch.augment import flip, rotate90
from swatch.errors import SwatchError
from swatch.maps import Svbrdf, normalize

TTA_COUNTS = (1, 2, 4, 8)


def dihedral_transforms(count: int) -> list[tuple[int, bool]]:
    """The (quarter turns, mirror) pairs used for ``count`` copies.

    2 = identity and mirror; 4 = the four rotations; 8 = the whole dihedral group D4.
    """
    if count not in TTA_COUNTS:
        raise SwatchError(
            f"--tta must be one of {', '.join(map(str, TTA_COUNTS))}, got {count}",
            fix="use 1 (off), 2 (mirror), 4 (rotations) or 8 (rotations and mirrors)",
        )
    if count == 2:
        return [(0, False), (0, True)]
    return [(k, m) for m in (False, True) for k in range(4)][:count]


def _transform_image(image: torch.Tensor, k: int, mirror: bool) -> torch.Tensor:
    out = torch.rot90(image, k, dims=(2, 3)) if k else image
    return torch.flip(out, dims=(3,)) if mirror else out


def _untransform_maps(maps: Svbrdf, k: int, mirror: bool) -> Svbrdf:
    """Inverse of :func:`_transform_image`, applied to predicted maps (vectors included)."""
    out = flip(maps, horizontal=True) if mirror else maps
    return rotate90(out, -k)


def dihedral_predict(
    predict: Callable[[torch.Tensor], Svbrdf], count: int = 8
) -> Callable[[torch.Tensor], Svbrdf]:
    """Wrap ``predict`` (``[N, 3, S, S]`` image → :class:`Svbrdf`) to average ``count`` copies.

    Args:
        predict: e.g. ``model.predict`` with the model in eval mode. Tiles must be square when
            ``count`` > 2 (quarter turns swap height and width).
        count: 1 (returns ``predict`` unchanged), 2, 4 or 8.

    Returns:
        A function with the same signature; albedos and roughness are averaged linearly, normals
        are averaged and renormalised.
    """
    transforms = dihedral_transforms(count)
    if count == 1:
        return predict

    def averaged(image: torch.Tensor) -> Svbrdf:
        if image.ndim != 4:
            raise ValueError(f"expected [N, C, H, W], got {list(image.shape)}")
        if count > 2 and image.shape[-1] != image.shape[-2]:
            raise ValueError(f"rotations need square tiles, got {list(image.shape[-2:])}")
        total = None
        for k, mirror in transforms:
            maps = _untransform_maps(predict(_transform_image(image, k, mirror)), k, mirror)
            channels = torch.cat([maps.normal, maps.diffuse, maps.roughness, maps.specular], 1)
            total = channels if total is None else total + channels
        mean = total / len(transforms)
        return Svbrdf(normalize(mean[:, 0:3]), mean[:, 3:6], mean[:, 6:7], mean[:, 7:10])

    return averaged
