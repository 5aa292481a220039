"""Previews written beside every transfer result: renders under three lights and a sheet
(photo | normal | diffuse | roughness | specular | re-render) a person can judge at a glance."""

from __future__ import annotations

from pathlib import Path

import torch
import torch.nn.functional as F

from swatch.color import linear_to_srgb
from swatch.maps import Svbrdf, encode_normal
from swatch.outputs import write_image
from swatch.render.scenes import light_from, render_under

PREVIEW_LIGHTS = {  # name: (polar°, azimuth°)
    "top": (0.0, 0.0),
    "left": (40.0, 180.0),
    "top_right": (40.0, 45.0),
}


def _fit(svbrdf: Svbrdf, max_size: int) -> Svbrdf:
    if max(svbrdf.height, svbrdf.width) <= max_size:
        return svbrdf
    f = max_size / max(svbrdf.height, svbrdf.width)
    return svbrdf.resize(max(1, round(svbrdf.height * f)), max(1, round(svbrdf.width * f)))


@torch.no_grad()
def preview_renders(svbrdf: Svbrdf, max_size: int = 1024) -> dict[str, torch.Tensor]:
    """sRGB renders ``[3, h, w]`` under the preview lights."""
    s = _fit(svbrdf, max_size)
    return {
        name: linear_to_srgb(render_under(s, light_from(*tp))[0].clamp(0, 1))
        for name, tp in PREVIEW_LIGHTS.items()
    }


def _panel(img: torch.Tensor, height: int) -> torch.Tensor:
    if img.shape[0] == 1:
        img = img.expand(3, -1, -1)
    w = max(1, round(img.shape[2] * height / img.shape[1]))
    return F.interpolate(
        img[None], size=(height, w), mode="area" if img.shape[1] > height else "bilinear"
    )[0]


@torch.no_grad()
def preview_sheet(
    photo_linear: torch.Tensor | None, svbrdf: Svbrdf, height: int = 256
) -> torch.Tensor:
    """One row: photo (if given), the four maps as stored, and a render under the top light."""
    s = _fit(svbrdf, 4 * height)
    panels = []
    if photo_linear is not None:
        panels.append(linear_to_srgb(photo_linear[0].clamp(0, 1)))
    panels += [
        encode_normal(s.normal)[0],
        linear_to_srgb(s.diffuse)[0],
        s.roughness[0],
        linear_to_srgb(s.specular)[0],
    ]
    panels.append(
        linear_to_srgb(render_under(s, light_from(*PREVIEW_LIGHTS["top"]))[0].clamp(0, 1))
    )
    gap = torch.ones(3, height, 4)
    row = []
    for p in panels:
        row += [_panel(p.float(), height), gap]
    return torch.cat(row[:-1], 2).clamp(0, 1)


def write_previews(folder: Path, photo_linear: torch.Tensor | None, svbrdf: Svbrdf) -> list[str]:
    """Write ``render_<light>.png`` and ``preview.png`` into ``folder``; returns the file names."""
    names = []
    for name, img in preview_renders(svbrdf).items():
        write_image(img, folder / f"render_{name}.png")
        names.append(f"render_{name}.png")
    write_image(preview_sheet(photo_linear, svbrdf), folder / "preview.png")
    names.append("preview.png")
    return names
