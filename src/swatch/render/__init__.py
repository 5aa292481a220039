"""Differentiable Cook-Torrance rendering of planar SVBRDFs (docs/design.md §3).

Split like PyTorch3D: :mod:`geometry` (plane and camera), :mod:`lights`, :mod:`brdf` and
:mod:`scenes`, which compose them into the input and loss renderings of the paper.
"""

from swatch.render.brdf import cook_torrance, shade
from swatch.render.geometry import (
    CAMERA_DISTANCE,
    PlaneWindow,
    crop_window,
    plane_grid,
    sample_plane_window,
)
from swatch.render.lights import DirectionalLight, PointLight
from swatch.render.scenes import (
    LossViews,
    novel_light_views,
    render_flash_input,
    render_input,
    render_loss_views,
    render_point_light,
    sample_loss_views,
)

__all__ = [
    "CAMERA_DISTANCE",
    "DirectionalLight",
    "LossViews",
    "PlaneWindow",
    "PointLight",
    "cook_torrance",
    "crop_window",
    "novel_light_views",
    "plane_grid",
    "render_flash_input",
    "render_input",
    "render_loss_views",
    "render_point_light",
    "sample_loss_views",
    "sample_plane_window",
    "shade",
]
