"""The paper's Table 1 protocol on materials with ground truth (DESIGN §9, issue 4).

For a ground-truth material: render a "large photo" of it under the ambient input scene (or the
harder ``mixed`` lighting), cut K exemplars from its ground truth at seeded positions, run every
condition, and score maps and novel-light re-renderings against the truth.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import torch

from swatch.maps import Svbrdf
from swatch.render.lights import PointLight
from swatch.render.scenes import render_input, render_point_light, sensor

CONDITIONS = ("pretrained", "random_init", "no_augment", "ours", "mean", "lookup")


@dataclass
class Case:
    name: str
    gt: Svbrdf
    photo: torch.Tensor  # linear [1, 3, H, W]
    exemplars: list[Svbrdf]


def render_mixed(svbrdf: Svbrdf, generator: torch.Generator) -> torch.Tensor:
    """A lighting the networks never saw: three area-like lights (clusters of 4 points), a sky
    term and a soft illumination gradient across the surface, then the sensor model."""
    lights = []
    for _ in range(3):
        theta = float(torch.rand((), generator=generator)) * math.radians(60)
        phi = float(torch.rand((), generator=generator)) * 2 * math.pi
        centre = (
            torch.tensor(
                [math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), math.cos(theta)]
            )
            * 2.5
        )
        for _ in range(4):
            lights.append(centre + (torch.rand(3, generator=generator) - 0.5) * 0.6)
    pos = torch.stack(lights).view(1, -1, 3)
    intensity = torch.full((1, pos.shape[1], 1), 5.0 / 6)
    img = render_point_light(svbrdf, PointLight(pos, intensity), diffuse_boost=0.0).sum(1)
    sky = 0.25 * (svbrdf.diffuse * (1 - svbrdf.specular) + svbrdf.specular)
    ramp = torch.linspace(0.75, 1.25, svbrdf.width).view(1, 1, 1, -1)
    return sensor((img + sky) * ramp, generator)


def make_case(
    name: str,
    gt: Svbrdf,
    photo_size: int = 1024,
    exemplar_size: int = 256,
    k: int = 1,
    seed: int = 0,
    lighting: str = "ambient",
) -> Case:
    """Photo of ``gt`` (long side ``photo_size``) and ``k`` ground-truth exemplar crops."""
    g = torch.Generator().manual_seed(seed)
    f = photo_size / max(gt.height, gt.width)
    gt = gt.resize(max(1, round(gt.height * f)), max(1, round(gt.width * f)))
    with torch.no_grad():
        if lighting == "ambient":
            photo = render_input(gt, g, augment=False)
        elif lighting == "mixed":
            photo = render_mixed(gt, g)
        else:
            raise ValueError(f"lighting must be ambient or mixed, got {lighting!r}")
    size = min(exemplar_size, gt.height, gt.width)
    exemplars = []
    for _ in range(k):
        top = int(torch.randint(0, gt.height - size + 1, (), generator=g))
        left = int(torch.randint(0, gt.width - size + 1, (), generator=g))
        exemplars.append(gt.crop(top, left, size, size).clone())
    return Case(name, gt, photo, exemplars)


def run_condition(
    case: Case,
    condition: str,
    iterations: int,
    seed: int = 0,
    weights=None,
    tile: int = 512,
    overlap: int = 256,
    on_step: Callable[[int, float], None] | None = None,
) -> tuple[Svbrdf, float]:
    """Run one condition; returns the prediction and its wall time in seconds."""
    from swatch.eval.baselines import mean_material
    from swatch.pipeline import run_transfer
    from swatch.train.finetune import FinetuneConfig

    t = time.perf_counter()
    if condition == "mean":
        pred = mean_material(case.exemplars, case.gt.height, case.gt.width)
        return pred, time.perf_counter() - t
    kw: dict = {
        "exposure": "none",
        "tile": tile,
        "overlap": overlap,
        "weights": weights,
        "on_step": on_step,
    }
    cfg = FinetuneConfig(iterations=iterations, seed=seed)
    if condition == "lookup":
        kw["method"] = "lookup"
    elif condition == "pretrained":
        kw["do_finetune"] = False
    elif condition == "random_init":
        kw["init"] = "random"
    elif condition == "no_augment":
        cfg.augment = False
    elif condition != "ours":
        raise ValueError(f"unknown condition {condition!r}; choose from {CONDITIONS}")
    result = run_transfer(case.photo, case.exemplars, finetune_config=cfg, **kw)
    return result.svbrdf, time.perf_counter() - t
