"""Maps a material folder ships besides the four swatch models: ambient occlusion, height
(displacement) and opacity.

The material readers ignore them (``swatch info`` lists them as ignored), but an export should
not throw them away: a vendor's AO and displacement are usually baked from the real geometry
and better than what :mod:`swatch.export.height` derives from the normals, and opacity cannot
be derived at all. :func:`read_vendor_maps` finds them with the file-name rules
(:func:`swatch.readers.names.classify_extra`) and resamples them to the material's size;
:func:`swatch.export.prepare.prepare_maps` then uses them instead of derived maps.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import torch

from swatch.errors import SwatchError
from swatch.images.decode import IMAGE_SUFFIXES, read_image_with_info
from swatch.maps import resample
from swatch.readers import FOLDER_READER, reader_for
from swatch.readers.names import classify_extra

VENDOR_ROLES = ("ao", "height", "opacity")


@dataclass
class VendorMaps:
    """The vendor maps of one material, each ``[1, 1, H, W]`` linear in [0, 1] or None.

    Attributes:
        ao: ambient occlusion (1 = unoccluded).
        height: height (displacement), 0 = lowest; its scale is the vendor's, unknown in pixels.
        opacity: 1 = opaque.
        files: the file each map was read from.
    """

    ao: torch.Tensor | None = None
    height: torch.Tensor | None = None
    opacity: torch.Tensor | None = None
    files: dict[str, Path] = field(default_factory=dict)

    def get(self, role: str) -> torch.Tensor | None:
        """The map of ``role`` (``ao``, ``height`` or ``opacity``), or None."""
        return getattr(self, role)


def find_vendor_files(folder: str | os.PathLike) -> dict[str, Path]:
    """``{role: file}`` of the AO, height and opacity maps in a plain material folder.

    Documents, archives and ``swatch export`` folders give ``{}`` (their extra maps are not
    passed through). Two files for one role is an error naming both, as in the loader.
    """
    folder = Path(folder)
    if not folder.is_dir() or reader_for(folder) is not FOLDER_READER:
        return {}
    found: dict[str, list[Path]] = {}
    for p in sorted(folder.iterdir(), key=lambda p: p.name.lower()):
        if p.is_file() and not p.name.startswith(".") and p.suffix.lower() in IMAGE_SUFFIXES:
            role = classify_extra(p.name)
            if role is not None:
                found.setdefault(role, []).append(p)
    for role, paths in found.items():
        if len(paths) > 1:
            names = " and ".join(p.name for p in paths[:3])
            raise SwatchError(
                f"two candidate files for the {role} map: {names}",
                path=folder,
                fix="remove or rename all but one of them",
            )
    return {role: paths[0] for role, paths in found.items()}


def read_vendor_maps(folder: str | os.PathLike, height: int, width: int) -> VendorMaps:
    """Read the vendor maps of a material folder, resampled to ``height`` × ``width``.

    Args:
        folder: the material folder (anything else gives no vendor maps).
        height, width: the size of the loaded material (after any resampling).

    Returns:
        A :class:`VendorMaps`; gray files are used as they are, colour files by the mean of RGB.
        Integer files are read as linear data (AO, height and opacity are not colours); a
        float height outside [0, 1] is rescaled to it.
    """
    out = VendorMaps()
    for role, path in find_vendor_files(folder).items():
        arr, _ = read_image_with_info(path)
        t = torch.from_numpy(arr.copy()).permute(2, 0, 1)[None].float()
        t = t.mean(1, keepdim=True) if t.shape[1] > 1 else t
        lo, hi = float(t.min()), float(t.max())
        if role == "height" and (lo < 0 or hi > 1) and hi > lo:
            t = (t - lo) / (hi - lo)  # a float displacement in scene units: only its shape is kept
        setattr(out, role, resample(t.clamp(0, 1), height, width).clamp(0, 1).contiguous())
        out.files[role] = path
    return out
