"""From stored texture samples to map tensors: the steps every reader shares.

:func:`read_texture` reads a texture's stored values with alpha kept (8/16-bit exact), through
the one image decoder (:func:`swatch.images.decode.read_image_with_info`);
:func:`with_alpha` adds a file's alpha to the colour channels the image decoder gave;
:class:`Fit` brings each map to the output size, warning when a file's size differs from the
colour map's; :func:`decode_normals` turns stored (n+1)/2 values into unit OpenGL normals.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from swatch.color import srgb_to_linear
from swatch.errors import SwatchError
from swatch.images.decode import read_image_with_info
from swatch.maps import long_side_size, normal_from_encoded, resample
from swatch.readers.report import MaterialReport

# Fraction of normals pointing into the surface above which a reader warns (JPEG noise gives a
# few).
BACKFACING_WARN = 1e-3


def to_tensor(arr: np.ndarray) -> torch.Tensor:
    """``H×W×C`` numpy → ``[1, C, H, W]`` float32 tensor."""
    return (
        torch.from_numpy(np.ascontiguousarray(arr, dtype=np.float32))
        .permute(2, 0, 1)
        .unsqueeze(0)
        .contiguous()
    )


def read_texture(path: str | Path, colorspace: str = "linear") -> torch.Tensor:
    """Read a texture back to linear ``[1, C, H, W]`` float32 values (alpha kept).

    Args:
        path: a PNG (8/16-bit), JPEG or EXR file.
        colorspace: ``srgb`` to decode the sRGB curve from the colour channels (ignored for EXR,
            which is linear by convention).

    Returns:
        The texture's channels, alpha last where the file has one.

    Raises:
        SwatchError: the file is missing or not an image, or EXR support is not installed.
    """
    path = Path(path)
    if not path.is_file():
        raise SwatchError("texture not found", path=path)
    x, info = read_image_with_info(path, alpha=True)
    if info.is_float:  # EXR: linear by convention
        return to_tensor(x)
    t = torch.from_numpy(np.ascontiguousarray(x)).permute(2, 0, 1).unsqueeze(0)
    if colorspace == "srgb":
        t = torch.cat([srgb_to_linear(t[:, :3]), t[:, 3:]], dim=1)
    return t


def with_alpha(arr: np.ndarray, path: Path) -> np.ndarray:
    """``arr`` (the ``H×W×C`` colour channels of ``path``) with the file's alpha appended.

    The image decoder drops alpha; :func:`read_texture` keeps it, 8/16-bit exact.

    Raises:
        SwatchError: the alpha and colour channels differ in size.
    """
    alpha = read_texture(path)[0, -1].numpy()
    if alpha.shape != arr.shape[:2]:
        raise SwatchError(
            "alpha channel and colour channels differ in size",
            path=path,
            fix="re-export the file",
        )
    return np.concatenate([arr, alpha[..., None]], axis=2)


@dataclass
class Fit:
    """Bring every map to the output size: warn when a file's size differs from the colour map's.

    Each map is resampled once, straight from its own size to the output size, right after it
    is decoded to linear values, so big sources cost one pass at full resolution and the
    conversions run at the output size (as texture mip-mapping does).

    Attributes:
        ref: the colour map's ``(height, width)``.
        target: the output's ``(height, width)``.
        report: where size differences are warned about.
    """

    ref: tuple[int, int]
    target: tuple[int, int]
    report: MaterialReport

    @classmethod
    def to_size(cls, ref: tuple[int, int], size: int | None, report: MaterialReport) -> Fit:
        """The fit of maps whose colour map is ``ref`` to ``size`` px on the long side (None:
        ``ref`` itself)."""
        return cls(ref, long_side_size(*ref, size) if size is not None else ref, report)

    def __call__(self, t: torch.Tensor, label: str, name: str) -> torch.Tensor:
        """``t`` (the ``name`` map, read from the file ``label``) resampled to :attr:`target`."""
        h, w = self.ref
        if tuple(t.shape[-2:]) != (h, w):
            self.report.warn(
                f"{label}: {name} is {t.shape[-1]}x{t.shape[-2]}, resampled to the colour "
                f"map's {w}x{h}"
            )
        return resample(t, *self.target).contiguous()


def decode_normals(
    encoded: torch.Tensor, directx: bool, label: str, report: MaterialReport
) -> torch.Tensor:
    """:func:`swatch.maps.normal_from_encoded`, warning in ``report`` when normals were folded."""
    n, inward = normal_from_encoded(encoded, directx=directx)
    if inward > BACKFACING_WARN:
        report.warn(f"{label}: {inward:.1%} of the normals point into the surface; folded onto it")
    return n
