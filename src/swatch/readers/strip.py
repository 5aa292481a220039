"""The Deschaintre strip reader: one image of K exemplars, four square tiles a row.

Each row is ``[normal | diffuse | roughness | specular]``, all values linear (no sRGB decode),
normals (n+1)/2 in the OpenGL frame (``crane1_example.png``: 1024×512 = 2 rows of 256 px
tiles). The Deschaintre-2019 test layout (14 tiles in one row: 10 renderings, then the four
maps) is read too.
"""

from __future__ import annotations

import os
from pathlib import Path

from swatch.errors import SwatchError
from swatch.images.decode import read_image_with_info
from swatch.maps import Svbrdf, long_side_size, normal_from_encoded
from swatch.readers.decode import BACKFACING_WARN, to_tensor
from swatch.readers.report import MapSource, MaterialReport

STRIP_MAPS = ("normal", "diffuse", "roughness", "specular")
_STRIP_2019_TILES = 14  # 10 renderings, then normal, diffuse, roughness, specular
# More inward-pointing normals than this in a strip's first tile means it is no normal map.
_STRIP_MAX_INWARD = 0.05


def strip_layout(width: int, height: int) -> tuple[str, int, int, int] | None:
    """``(layout, tile, rows, first map tile)`` for a strip image's size, or None.

    Example:
        >>> strip_layout(1024, 512)
        ('Deschaintre strip', 256, 2, 0)
        >>> strip_layout(3584, 256)
        ('Deschaintre 2019', 256, 1, 10)
    """
    if height > 0 and width == _STRIP_2019_TILES * height:
        return "Deschaintre 2019", height, 1, 10
    if width % 4 == 0 and width > 0:
        tile = width // 4
        if height % tile == 0 and height > 0:
            return "Deschaintre strip", tile, height // tile, 0
    return None


def read(
    path: str | os.PathLike, size: int | None = None, normal_convention: str = "auto"
) -> tuple[list[Svbrdf], MaterialReport]:
    """Read a Deschaintre strip: K rows of square tiles ``[normal | diffuse | roughness | specular]``.

    All values are linear (the authors' code reads value/255 with no decoding); normals are
    (n+1)/2 in the OpenGL frame; roughness is the mean of the tile's RGB.

    Args:
        path: the strip image (e.g. ``crane1_example.png``).
        size: resample each material to this many pixels on a side.
        normal_convention: not used: a strip's normals are OpenGL by its format.

    Returns:
        ``(materials, report)``: K validated batch-1 materials.
    """
    path = Path(path)
    arr, info = read_image_with_info(path)
    h, w = arr.shape[:2]
    layout = strip_layout(w, h)
    if layout is None:
        raise SwatchError(
            f"is {w}x{h}, not a Deschaintre strip (K rows of four square tiles "
            "[normal | diffuse | roughness | specular]: width = 4 x tile, height = K x tile)",
            path=path,
            fix="pass a material folder or a strip of that shape",
        )
    name, tile, rows, first = layout
    if arr.shape[2] != 3:
        raise SwatchError("a strip must be an RGB image", path=path, fix="export it as RGB")
    report = MaterialReport(path, layout=name, model="diffuse-specular", count=rows)
    if info.had_alpha:
        report.warn("alpha channel dropped")
    if first:
        report.choose(f"the first {first} tiles are input renderings and are skipped")
    t = to_tensor(arr)
    materials = []
    inward_max = 0.0
    for k in range(rows):
        tiles = [
            t[:, :, k * tile : (k + 1) * tile, (first + j) * tile : (first + j + 1) * tile]
            for j in range(4)
        ]
        normal, inward = normal_from_encoded(tiles[0])
        if inward > _STRIP_MAX_INWARD:
            # A photo of the right shape would otherwise be "read" as nonsense materials.
            raise SwatchError(
                f"tile 1 of row {k + 1} does not look like a normal map ({inward:.0%} of its "
                "normals point into the surface); is this a photo rather than a Deschaintre strip?",
                path=path,
                fix="pass a material folder, or a strip of rows [normal | diffuse | roughness | specular]",
            )
        inward_max = max(inward_max, inward)
        m = Svbrdf(normal, tiles[1].clone(), tiles[2].mean(1, keepdim=True), tiles[3].clone())
        if size is not None:
            m = m.resize(*long_side_size(tile, tile, size))
        materials.append(m.map(lambda x: x.contiguous()).validate(source=f"{path} (row {k + 1})"))
    if inward_max > BACKFACING_WARN:
        report.warn(
            f"up to {inward_max:.1%} of a tile's normals point into the surface; folded onto it"
        )
    for j, mname in enumerate(STRIP_MAPS):
        report.maps.append(
            MapSource(
                mname,
                path,
                "mean of RGB" if mname == "roughness" else "RGB",
                "linear",
                (tile, tile),
                info.bits,
                "OpenGL" if mname == "normal" else None,
                note=f"tile column {first + j + 1} of each row",
            )
        )
    report.size = (materials[0].width, materials[0].height)
    return materials, report
