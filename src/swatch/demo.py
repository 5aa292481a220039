"""``swatch demo``: the bundled example, built procedurally so nothing has to be downloaded.

A 1024×768 "wall" of three procedural materials laid out by a low-frequency mask is rendered
under the ambient input scene (the photo); a 256-px crop of each material's ground truth is an
exemplar. The demo runs the pre-trained network alone and the full guided transfer with the
shipped weights, and prints both against the known truth.

:func:`build_regions_scene` is a second wall that needs regions: two materials with the same
colour in the photo away from highlights — a glossy, strongly specular one and a rough
dielectric — so only the user can say which is where (docs/results.md, "Regions").
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import torch

from swatch.color import linear_to_srgb
from swatch.defaults import DEFAULT_ITERATIONS
from swatch.eval.metrics import all_metrics
from swatch.maps import Svbrdf
from swatch.methods.base import DEFAULT_METHOD
from swatch.outputs import staged_folder, write_image

# (family, seed) of the three materials of the wall: rough brick, shiny painted metal, tiles.
DEMO_MATERIALS = (("bricks", 11), ("painted_metal", 23), ("tiles", 5))
DEMO_SIZE = (768, 1024)  # height, width
EXEMPLAR_SIZE = 256


@dataclass
class DemoScene:
    photo: torch.Tensor  # linear [1, 3, H, W]
    truth: Svbrdf
    exemplars: list[tuple[str, Svbrdf]]
    masks: torch.Tensor | None = None  # [1, K, H, W]: where each exemplar's material lies


def _compose_wall(
    mats: list[Svbrdf], masks: list[torch.Tensor], seed: int
) -> tuple[Svbrdf, torch.Tensor]:
    """The wall laid out by ``masks`` (summing to 1) and its photo under the input scene."""
    from swatch.render.scenes import render_input

    truth = Svbrdf(
        **{
            n: sum(mask * getattr(m, n) for mask, m in zip(masks, mats, strict=True))
            for n in ("normal", "diffuse", "roughness", "specular")
        }
    )
    with torch.no_grad():
        photo = render_input(truth, torch.Generator().manual_seed(seed + 1), augment=False)
    return truth, photo


def build_scene(seed: int = 0) -> DemoScene:
    """The wall, its photo and its exemplars (deterministic)."""
    from swatch.synth.mixing import perlin_mask
    from swatch.synth.procedural import generate

    h, w = DEMO_SIZE
    mats = [generate(s, size=(h, w), family=f) for f, s in DEMO_MATERIALS]
    # Three regions from two independent masks: a | (b & not a) | rest.
    g = torch.Generator().manual_seed(seed)
    m1 = perlin_mask(h, w, g, cells=(2, 2), coverage=0.4)
    m2 = perlin_mask(h, w, g, cells=(2, 3), coverage=0.5) * (1 - m1)
    m3 = 1 - m1 - m2
    masks = [m1, m2, m3]
    truth, photo = _compose_wall(mats, masks, seed)
    exemplars = []
    for (family, _), mat, mask in zip(DEMO_MATERIALS, mats, masks, strict=True):
        # Crop the exemplar where this material covers the wall most (as a user would).
        cover = torch.nn.functional.avg_pool2d(mask, EXEMPLAR_SIZE, stride=32)[0, 0]
        iy, ix = divmod(int(cover.argmax()), cover.shape[1])
        exemplars.append((family, mat.crop(iy * 32, ix * 32, EXEMPLAR_SIZE, EXEMPLAR_SIZE).clone()))
    return DemoScene(photo, truth, exemplars, torch.cat(masks, 1))


REGIONS_SIZE = (384, 384)  # height, width
REGIONS_EXEMPLAR_SIZE = 256
# (name, roughness mean, roughness spread, specular mean, specular spread) of the two materials.
REGIONS_MATERIALS = (
    ("glossy_specular", 0.22, 0.04, 0.45, 0.03),
    ("rough_dielectric", 0.72, 0.05, 0.04, 0.01),
)


def _smooth_noise(h: int, w: int, generator: torch.Generator, cells: int = 12) -> torch.Tensor:
    """``[1, 1, H, W]`` band-limited noise with zero mean and unit spread."""
    coarse = torch.randn(1, 1, cells, cells, generator=generator)
    n = torch.nn.functional.interpolate(coarse, size=(h, w), mode="bicubic", align_corners=False)
    fine = torch.randn(1, 1, h // 4, w // 4, generator=generator)
    n = n + 0.5 * torch.nn.functional.interpolate(fine, size=(h, w), mode="bilinear")
    return (n - n.mean()) / n.std()


def build_regions_scene(seed: int = 0, size: tuple[int, int] = REGIONS_SIZE) -> DemoScene:
    """A wall of two materials of one colour that differ only in reflectance (deterministic).

    Both share one painted-wall texture (normals and colour); the glossy one has a high,
    grey specular albedo and a diffuse albedo raised by 1/(1 − ρs) so that its diffuse term
    ρd(1 − ρs) — its colour away from highlights — is that of the rough dielectric. The
    regions are a low-frequency mask; each exemplar is a crop of its material where that
    material covers the wall most.
    """
    from swatch.synth.mixing import perlin_mask
    from swatch.synth.procedural import generate

    h, w = size
    g = torch.Generator().manual_seed(seed + 100)
    base = generate(seed + 7, size=(h, w), family="painted_wall")
    term = base.diffuse * (1 - 0.04) * 0.7  # the shared diffuse term, leaving room for 1/(1 − ρs)
    mats = []
    for _, r_mean, r_sd, s_mean, s_sd in REGIONS_MATERIALS:
        rough = (r_mean + r_sd * _smooth_noise(h, w, g)).clamp(0.02, 1)
        spec = (s_mean + s_sd * _smooth_noise(h, w, g)).clamp(0, 1).expand(1, 3, h, w).clone()
        diffuse = (term / (1 - spec)).clamp(0, 1)
        mats.append(Svbrdf(base.normal.clone(), diffuse, rough, spec))
    m1 = perlin_mask(h, w, g, cells=(2, 3), coverage=0.5)
    masks = [m1, 1 - m1]
    truth, photo = _compose_wall(mats, masks, seed)
    exemplars = []
    e = REGIONS_EXEMPLAR_SIZE
    for (name, *_), mat, mask in zip(REGIONS_MATERIALS, mats, masks, strict=True):
        cover = torch.nn.functional.avg_pool2d(mask, e, stride=16)[0, 0]
        iy, ix = divmod(int(cover.argmax()), cover.shape[1])
        exemplars.append((name, mat.crop(iy * 16, ix * 16, e, e).clone()))
    return DemoScene(photo, truth, exemplars, torch.cat(masks, 1))


def run_demo(
    output: Path,
    iterations: int = DEFAULT_ITERATIONS,
    seed: int = 0,
    weights: Path | None = None,
    force: bool = False,
    on_step: Callable[[int, float], None] | None = None,
    on_tile: Callable[[int, int], None] | None = None,
    method: str = DEFAULT_METHOD,
    on_progress: Callable[[int, int], None] | None = None,
) -> dict:
    """Build the scene, run ``method`` and what it is compared with, write everything.

    ``patch`` (the default) and ``lookup`` are compared with each other and with the mean
    material (every pixel the exemplars' average maps; scored, not written); ``net`` runs the
    pre-trained network alone and fine-tuned (the paper's comparison).
    """
    from swatch.eval.baselines import mean_material
    from swatch.materials import save_material
    from swatch.pipeline import run_transfer
    from swatch.regions.assignment import write_region_outputs
    from swatch.result_previews import write_previews
    from swatch.transfer_config import TransferConfig

    # Bad values fail now, not later.
    config = TransferConfig(method=method, weights=weights).updated(
        iterations=iterations, seed=seed
    )
    t0 = time.perf_counter()
    scene = build_scene(seed)
    ex = [e for _, e in scene.exemplars]
    runs = {}
    summary = {"method": method, "seed": seed, "size": list(DEMO_SIZE[::-1])}
    summary |= {"metrics": {}, "timings": {}}
    if method == "net":
        summary["iterations"] = iterations
        pretrained = TransferConfig(method="net", do_finetune=False, weights=weights)
        runs["pretrained"] = run_transfer(scene.photo, ex, pretrained)
        runs["finetuned"] = run_transfer(scene.photo, ex, config, on_step=on_step, on_tile=on_tile)
    else:
        mean = mean_material(ex, scene.truth.height, scene.truth.width)
        summary["metrics"]["mean"] = all_metrics(mean, scene.truth)
        for name in dict.fromkeys(["lookup", method]):
            runs[name] = run_transfer(
                scene.photo, ex, config.updated(method=name), on_progress=on_progress
            )
    for name, r in runs.items():
        summary["metrics"][name] = all_metrics(r.svbrdf, scene.truth)
        summary["timings"][name] = r.info.get("timings", {})
    with staged_folder(output, force) as staged:
        staged.mkdir(parents=True)
        write_image(linear_to_srgb(scene.photo[0]), staged / "photo.png")
        save_material(scene.truth, staged / "truth", metadata={"demo": "ground truth"})
        (staged / "exemplars").mkdir()
        for family, e in scene.exemplars:
            save_material(e, staged / "exemplars" / family, metadata={"demo": f"exemplar {family}"})
        for name, r in runs.items():
            save_material(r.svbrdf, staged / name, metadata={**r.info, "demo": name})
            write_previews(staged / name, scene.photo, r.svbrdf)
            write_region_outputs(
                staged / name,
                r.assignment,
                r.confidence,
                n_exemplars=len(scene.exemplars),
                names=[family for family, _ in scene.exemplars],
            )
        summary["total_s"] = time.perf_counter() - t0
        (staged / "summary.json").write_text(json.dumps(summary, indent=2, default=str))
    return summary


def format_summary(summary: dict) -> str:
    keys = ("normal", "diffuse", "roughness", "specular", "render_rmse")
    lines = ["| RMSE vs truth | " + " | ".join(keys) + " |", "|---|" + "---|" * len(keys)]
    for name, m in summary["metrics"].items():
        lines.append(f"| {name} | " + " | ".join(f"{m[k]:.4f}" for k in keys) + " |")
    lines.append(f"total time {summary['total_s']:.0f} s")
    return "\n".join(lines)
