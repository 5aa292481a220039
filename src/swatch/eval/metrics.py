"""Error metrics of the paper's Table 1 protocol (Deschaintre et al. 2020, §4; docs/design.md §1.3).

* map RMSE in [0, 1] encodings: normals as (n+1)/2, diffuse and specular as linear albedos,
  roughness as stored;
* re-rendering RMSE and SSIM under nine novel point lights
  (:func:`swatch.render.scenes.novel_light_views`), on sRGB-encoded renders clipped to [0, 1] —
  what a viewer of the material sees.
"""

from __future__ import annotations

import math

import torch
from pytorch_msssim import ssim

from swatch.color import linear_to_srgb
from swatch.maps import Svbrdf
from swatch.render.lights import PointLight
from swatch.render.scenes import novel_light_views, render_point_light

MAP_KEYS = ("normal", "diffuse", "roughness", "specular")


def _rmse(a: torch.Tensor, b: torch.Tensor) -> float:
    return math.sqrt(float(((a.double() - b.double()) ** 2).mean()))


def map_rmse(pred: Svbrdf, gt: Svbrdf) -> dict[str, float]:
    """RMSE of each map in its [0, 1] encoding."""
    if (pred.height, pred.width) != (gt.height, gt.width):
        raise ValueError(f"sizes differ: {pred.width}x{pred.height} vs {gt.width}x{gt.height}")
    return {
        "normal": _rmse((pred.normal + 1) / 2, (gt.normal + 1) / 2),
        "diffuse": _rmse(pred.diffuse, gt.diffuse),
        "roughness": _rmse(pred.roughness, gt.roughness),
        "specular": _rmse(pred.specular, gt.specular),
    }


@torch.no_grad()
def novel_renders(svbrdf: Svbrdf, max_size: int = 512) -> torch.Tensor:
    """sRGB renders under the nine novel lights, ``[9, 3, h, w]`` (downscaled to ``max_size``)."""
    s = svbrdf
    if max(s.height, s.width) > max_size:
        f = max_size / max(s.height, s.width)
        s = s.resize(max(1, round(s.height * f)), max(1, round(s.width * f)))
    lights = novel_light_views(1)
    out = []
    for k in range(lights.position.shape[1]):
        one = PointLight(lights.position[:, k : k + 1], lights.intensity[:, k : k + 1])
        out.append(linear_to_srgb(render_point_light(s, one)[0, 0].clamp(0, 1)))
    return torch.stack(out)


def rerender_metrics(pred: Svbrdf, gt: Svbrdf, max_size: int = 512) -> dict[str, float]:
    """RMSE and SSIM of the novel-light renders."""
    a, b = novel_renders(pred, max_size), novel_renders(gt, max_size)
    out = {"render_rmse": _rmse(a, b)}
    if min(a.shape[-2:]) >= 11:
        out["render_ssim"] = float(ssim(a, b, data_range=1.0, size_average=True))
    return out


def all_metrics(pred: Svbrdf, gt: Svbrdf, max_size: int = 512) -> dict[str, float]:
    return {**map_rmse(pred, gt), **rerender_metrics(pred, gt, max_size)}
