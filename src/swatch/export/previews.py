"""``swatch preview``: an orbiting-light animation (GIF via Pillow, MP4 via imageio) and a
still contact sheet (the maps, then renders under the nine fixed novel lights of the evaluation).

Frames are rendered with :func:`swatch.render.render_point_light` (no sky term, no noise) at a
fixed exposure, clipped and sRGB-encoded, like the viewer.
"""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np
import torch

from swatch.color import linear_to_srgb
from swatch.errors import SwatchError
from swatch.export.height import height_from_normals, normalize_height
from swatch.extras import require
from swatch.maps import Svbrdf, encode_normal
from swatch.outputs import check_output_path, staged_file, write_bytes
from swatch.render import PointLight, novel_light_views, render_point_light
from swatch.render.scenes import INPUT_LIGHT_DISTANCE, INPUT_LIGHT_INTENSITY

ANIMATION_FORMATS = (".gif", ".mp4")
_CHUNK = 8  # lights rendered per batch: bounds memory at large sizes


def orbit_lights(
    frames: int,
    polar_deg: float = 40.0,
    distance: float = INPUT_LIGHT_DISTANCE,
    intensity: float = INPUT_LIGHT_INTENSITY,
) -> PointLight:
    """``frames`` point lights circling the plane's normal at a fixed polar angle, ``[1, K, 3]``."""
    if frames < 1:
        raise SwatchError(f"--frames must be at least 1, got {frames}")
    t = math.radians(polar_deg)
    phi = torch.arange(frames, dtype=torch.float64) * (2 * math.pi / frames)
    pos = torch.stack(
        [
            math.sin(t) * torch.cos(phi),
            math.sin(t) * torch.sin(phi),
            torch.full_like(phi, math.cos(t)),
        ],
        -1,
    )
    pos = (distance * pos).float().unsqueeze(0)
    return PointLight(pos, torch.full((1, frames, 1), float(intensity)))


def render_frames(svbrdf: Svbrdf, lights: PointLight, exposure: float = 0.0) -> np.ndarray:
    """sRGB 8-bit frames ``[K, H, W, 3]`` of one material under K lights."""
    if svbrdf.batch != 1:
        raise SwatchError(f"previews take one material, got a batch of {svbrdf.batch}")
    out = []
    gain = 2.0**exposure
    with torch.no_grad():
        for s in range(0, lights.position.shape[1], _CHUNK):
            chunk = PointLight(
                lights.position[:, s : s + _CHUNK], lights.intensity[:, s : s + _CHUNK]
            )
            linear = render_point_light(svbrdf, chunk)[0] * gain
            out.append(_to_u8(linear_to_srgb(linear)))
    return np.concatenate(out, 0)


def _to_u8(encoded: torch.Tensor) -> np.ndarray:
    """``[K, C, H, W]`` in [0, 1] → uint8 ``[K, H, W, C]``."""
    return np.round(encoded.clamp(0, 1).permute(0, 2, 3, 1).cpu().numpy() * 255).astype(np.uint8)


def write_animation(
    svbrdf: Svbrdf,
    path: str | Path,
    *,
    frames: int = 48,
    fps: int = 24,
    polar_deg: float = 40.0,
    exposure: float = 0.0,
    force: bool = False,
) -> Path:
    """Render an orbiting light and write it as ``.gif`` (Pillow) or ``.mp4`` (H.264, imageio-ffmpeg).

    Args:
        svbrdf: one material; sizes are used as they are (resample first for a small file).
        path: output file; the suffix picks the format.
        frames: frames per full orbit.
        fps: frames per second.
        polar_deg: light angle from the normal.
        exposure: EV applied before clipping.
        force: overwrite an existing file.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in ANIMATION_FORMATS:
        raise SwatchError("unknown animation format", path=path, fix="name the output .gif or .mp4")
    if fps < 1:
        raise SwatchError(f"--fps must be at least 1, got {fps}")
    check_output_path(path, force)
    if suffix == ".mp4" and (svbrdf.width % 2 or svbrdf.height % 2):
        # H.264 in yuv420p needs even sizes; drop one row/column rather than rescaling.
        svbrdf = svbrdf.crop(0, 0, svbrdf.height // 2 * 2, svbrdf.width // 2 * 2)
    video = render_frames(svbrdf, orbit_lights(frames, polar_deg), exposure)
    if suffix == ".gif":
        from PIL import Image

        buf = io.BytesIO()
        first, *rest = (Image.fromarray(frame) for frame in video)
        first.save(
            buf, format="GIF", save_all=True, append_images=rest, duration=1000 / fps, loop=0
        )
        return write_bytes(path, buf.getvalue(), force=force)
    fix = "pip install 'swatch[export]' or write a .gif"
    iio2 = require("imageio.v2", "export", "writing MP4 previews", package="imageio", fix=fix)
    require("imageio_ffmpeg", "export", "writing MP4 previews", package="imageio-ffmpeg", fix=fix)

    with (
        staged_file(path, force, what="the animation") as tmp,
        iio2.get_writer(
            tmp, format="FFMPEG", fps=fps, codec="libx264", quality=8, macro_block_size=1
        ) as w,
    ):
        for frame in video:
            w.append_data(frame)
    return path


def contact_sheet(
    svbrdf: Svbrdf, tile: int = 192, exposure: float = 0.0, label: bool = True
) -> np.ndarray:
    """One still image: a row of the maps and rows of renders under the 9 novel lights.

    Layout (tiles of ``tile`` px): row 1 normal, diffuse, roughness, specular and the height
    integrated from the normals; rows 2-3 the
    overhead light, the four at 25° and the four at 50° (``novel_light_views``).

    Returns:
        uint8 ``[H, W, 3]``.
    """
    if svbrdf.batch != 1:
        raise SwatchError(f"previews take one material, got a batch of {svbrdf.batch}")
    longest = max(svbrdf.width, svbrdf.height)
    if longest != tile:
        s = tile / longest
        svbrdf = svbrdf.resize(max(1, round(svbrdf.height * s)), max(1, round(svbrdf.width * s)))
    maps = torch.cat(
        [
            encode_normal(svbrdf.normal),
            linear_to_srgb(svbrdf.diffuse),
            svbrdf.roughness.expand(-1, 3, -1, -1),
            linear_to_srgb(svbrdf.specular),
        ]
    )
    h01, _, _ = normalize_height(height_from_normals(svbrdf.normal))
    maps = torch.cat([maps, h01.expand(-1, 3, -1, -1)])
    map_tiles = _to_u8(maps)
    renders = render_frames(svbrdf, novel_light_views(1), exposure)
    names = ["normal", "diffuse", "roughness", "specular", "height (from normals)"]
    names += (
        ["light 0°"]
        + [f"light 25° #{i + 1}" for i in range(4)]
        + [f"light 50° #{i + 1}" for i in range(4)]
    )
    tiles = list(map_tiles) + list(renders)
    cols = 5
    h, w = tiles[0].shape[:2]
    gap = 4
    rows = 1 + math.ceil(len(renders) / cols)
    sheet = np.full((rows * (h + gap) + gap, cols * (w + gap) + gap, 3), 24, np.uint8)
    positions = [(0, c) for c in range(5)] + [
        (1 + i // cols, i % cols) for i in range(len(renders))
    ]
    for (r, c), img in zip(positions, tiles, strict=True):
        y, x = gap + r * (h + gap), gap + c * (w + gap)
        sheet[y : y + h, x : x + w] = img
    if label:
        sheet = _label(sheet, positions, names, h, w, gap)
    return sheet


def _label(sheet: np.ndarray, positions, names, h: int, w: int, gap: int) -> np.ndarray:
    from PIL import Image, ImageDraw

    im = Image.fromarray(sheet)
    draw = ImageDraw.Draw(im)
    for (r, c), text in zip(positions, names, strict=True):
        x, y = gap + c * (w + gap) + 4, gap + r * (h + gap) + 3
        draw.text((x + 1, y + 1), text, fill=(0, 0, 0))
        draw.text((x, y), text, fill=(255, 255, 255))
    return np.asarray(im)


def write_contact_sheet(svbrdf: Svbrdf, path: str | Path, *, force: bool = False, **kwargs) -> Path:
    """Write :func:`contact_sheet` as PNG (or JPEG by suffix), atomically."""
    from PIL import Image

    path = Path(path)
    fmt = {".png": "PNG", ".jpg": "JPEG", ".jpeg": "JPEG"}.get(path.suffix.lower())
    if fmt is None:
        raise SwatchError("unknown contact sheet format", path=path, fix="name it .png or .jpg")
    buf = io.BytesIO()
    Image.fromarray(contact_sheet(svbrdf, **kwargs)).save(buf, format=fmt)
    return write_bytes(path, buf.getvalue(), force=force)
