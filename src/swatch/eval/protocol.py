"""The paper's Table 1 protocol on materials with ground truth (Deschaintre et al. 2020, §4;
docs/design.md §1.3).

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

from swatch.eval.lightings import UNSEEN_LIGHTINGS, render_unseen
from swatch.maps import Svbrdf
from swatch.render.lights import PointLight
from swatch.render.scenes import render_input, render_point_light, sensor

CONDITIONS = ("pretrained", "random_init", "no_augment", "ours", "mean", "lookup", "patch")


LIGHTINGS = ("ambient", "mixed", *UNSEEN_LIGHTINGS)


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
        elif lighting in UNSEEN_LIGHTINGS:
            photo = render_unseen(lighting, gt, g)
        else:
            raise ValueError(f"lighting must be one of {LIGHTINGS}, got {lighting!r}")
    size = min(exemplar_size, gt.height, gt.width)
    exemplars = []
    for _ in range(k):
        top = int(torch.randint(0, gt.height - size + 1, (), generator=g))
        left = int(torch.randint(0, gt.width - size + 1, (), generator=g))
        exemplars.append(gt.crop(top, left, size, size).clone())
    return Case(name, gt, photo, exemplars)


FINETUNED = ("random_init", "no_augment", "ours")


def finetune_setup(condition: str) -> tuple[str, dict]:
    """``(init, FinetuneConfig overrides)`` of a fine-tuned condition (one place, so a fused
    snapshot run and a plain run cannot drift apart)."""
    if condition == "ours":
        return "prior", {}
    if condition == "random_init":
        return "random", {}
    if condition == "no_augment":
        return "prior", {"augment": False}
    raise ValueError(f"{condition!r} is not a fine-tuned condition; choose from {FINETUNED}")


def condition_config(
    condition: str,
    iterations: int,
    seed: int = 0,
    weights=None,
    tile: int = 512,
    overlap: int = 256,
):
    """The :class:`~swatch.transfer_config.TransferConfig` a condition (but ``mean``) runs."""
    from swatch.transfer_config import TransferConfig

    # PyTorch, not ONNX Runtime: the convergence snapshots run the net in PyTorch between
    # steps, and a table row must equal its snapshot bit for bit (the runtimes agree only
    # within float rounding).
    base = TransferConfig(
        runtime="torch",
        exposure="none",
        tile=tile,
        overlap=overlap,
        weights=None if weights is None else str(weights),
    ).updated(iterations=iterations, seed=seed)
    if condition in ("lookup", "patch"):
        return base.updated(method=condition)
    if condition == "pretrained":
        return base.updated(method="net", do_finetune=False)
    if condition in FINETUNED:
        init, overrides = finetune_setup(condition)
        return base.updated(method="net", init=init, **overrides)
    raise ValueError(f"unknown condition {condition!r}; choose from {CONDITIONS}")


def run_condition(
    case: Case,
    condition: str,
    iterations: int,
    seed: int = 0,
    weights=None,
    tile: int = 512,
    overlap: int = 256,
    on_step: Callable[[int, float], None] | None = None,
) -> tuple[Svbrdf, float, object]:
    """Run one condition; returns the prediction, its wall time in seconds and the
    :class:`~swatch.pipeline.TransferResult` (``None`` for the mean material)."""
    from swatch.eval.baselines import mean_material
    from swatch.pipeline import run_transfer

    t = time.perf_counter()
    if condition == "mean":
        pred = mean_material(case.exemplars, case.gt.height, case.gt.width)
        return pred, time.perf_counter() - t, None
    config = condition_config(condition, iterations, seed, weights, tile, overlap)
    result = run_transfer(case.photo, case.exemplars, config, on_step=on_step)
    return result.svbrdf, time.perf_counter() - t, result


@dataclass
class Snapshot:
    """A fine-tuned condition's whole-photo prediction after ``step`` fine-tune steps."""

    step: int
    pred: Svbrdf
    shifted: Svbrdf | None  # the same net on the half-stride-shifted grid (seam reference)
    seconds: float  # wall time of a run that stopped here: setup + ``step`` steps + inference


def run_snapshots(
    case: Case,
    condition: str,
    steps: list[int] | tuple[int, ...],
    on_snapshot: Callable[[Snapshot], None],
    seed: int = 0,
    weights=None,
    tile: int = 512,
    overlap: int = 256,
    on_step: Callable[[int, float], None] | None = None,
    **finetune_overrides,
) -> None:
    """Fine-tune ONCE up to ``max(steps)`` and predict the whole photo after each of ``steps``.

    With the constant learning rate and every random draw taken from the fine-tune's own seeded
    streams (eval-mode inference draws none), the snapshot at step N is bit-identical to
    :func:`run_condition` with ``iterations=N`` — one run gives both the table row and the
    convergence curve. ``Snapshot.seconds`` excludes the time spent on earlier snapshots and on
    the shifted (seam-reference) inference, so it is what the N-step run alone would have cost.

    Args:
        steps: fine-tune step counts (0 = the initial network).
        on_snapshot: called with each :class:`Snapshot` in step order (score it there; the
            model keeps training afterwards).
        finetune_overrides: :class:`~swatch.train.finetune.FinetuneConfig` settings by name or
            dotted path (e.g. ``lr`` or ``optim.lr``; see ``FinetuneConfig.updated``).
    """
    from swatch.color import log_encode
    from swatch.methods.net import keeps_pretrained_normals, load_network, resolve_inference
    from swatch.tiling import predict_tiled, predict_whole
    from swatch.train.finetune import finetune

    steps = sorted({int(s) for s in steps})
    if not steps or steps[0] < 0:
        raise ValueError(f"snapshot steps must be ≥ 0 and not empty, got {steps}")
    if condition not in FINETUNED:
        raise ValueError(f"{condition!r} is not a fine-tuned condition; choose from {FINETUNED}")
    t0 = time.perf_counter()
    config = condition_config(condition, steps[-1], seed, weights, tile, overlap)
    cfg, init = config.finetune.updated(**finetune_overrides), config.init
    # As run_transfer with exposure "none": a gain of 1, then the same clamp.
    encoded = log_encode((case.photo * 1.0).clamp(0, 1))
    exemplars = [e.index(i) for e in case.exemplars for i in range(e.batch)]
    model, _ = load_network(weights, init, cfg.seed, "cpu")
    shift = (tile - overlap) // 2
    # The net method's inference: one pass over a photo that fits (no seams to measure then),
    # tiles above.
    whole = resolve_inference("auto", *case.photo.shape[-2:]) == "whole"

    def predict(net, sh: int = 0) -> Svbrdf | None:
        if whole:
            return predict_whole(net.predict, encoded) if sh == 0 else None
        return predict_tiled(net.predict, encoded, tile, overlap, shift=sh)

    # The same rule as run_transfer (keep_pretrained_normals="auto"): with only flat exemplars
    # every snapshot takes its normals from the initial network.
    base = None
    if keeps_pretrained_normals(exemplars, "auto", init, "net", {}):
        base = tuple(predict(model.eval(), sh) for sh in (0, shift))
    excluded = 0.0  # seconds spent on snapshots, not part of any single run

    def snapshot(step: int, net) -> None:
        nonlocal excluded
        t = time.perf_counter()
        pred = predict(net)
        if base is not None:
            pred.normal = base[0].normal
        t_pred = time.perf_counter()
        seconds = t_pred - t0 - excluded
        shifted = predict(net, shift)
        if base is not None and shifted is not None:
            shifted.normal = base[1].normal
        on_snapshot(Snapshot(step, pred, shifted, seconds))
        # The prediction itself counts for this snapshot only, not for later ones.
        excluded += time.perf_counter() - t

    if steps[0] == 0:
        snapshot(0, model.eval())
    if steps[-1] > 0:
        finetune(
            model,
            exemplars,
            cfg,
            on_step=on_step,
            checkpoints=tuple(s for s in steps if s > 0),
            on_checkpoint=snapshot,
        )


def shifted_prediction(result, tile: int = 512, overlap: int = 256) -> Svbrdf | None:
    """The same network and photo on a tile grid shifted by half a stride (the seam metric's
    reference, see :func:`swatch.tiling.seam_ratio`); ``None`` for untiled methods."""
    from swatch.color import log_encode
    from swatch.tiling import predict_tiled

    if result is None or result.model is None or result.photo is None:
        return None
    if result.info.get("inference") == "whole":  # one pass: no tile seams
        return None
    encoded = log_encode(result.photo)
    predict = result.model.eval().predict
    return predict_tiled(predict, encoded, tile, overlap, shift=(tile - overlap) // 2)
