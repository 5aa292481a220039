"""Guided fine-tuning on the user's exemplars (paper §3.3–3.4).

Each step draws a training SVBRDF from the exemplars (:func:`swatch.augment.exemplar_sample`:
random pair, scale, crop, rotation/flip, Perlin-mask composition), renders it under the ambient
input scene, and takes one Adam step on the pre-training loss. Everything random comes from one
``torch.Generator`` seeded by ``seed`` and the global RNG (dropout) is forked and seeded too, so
the same seed gives bit-identical weights.
"""

from __future__ import annotations

import copy
import math
import statistics
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import torch
from torch.optim.swa_utils import AveragedModel, get_ema_multi_avg_fn

from swatch.augment import exemplar_sample, jitter_albedo
from swatch.color import log_encode
from swatch.defaults import DEFAULT_ITERATIONS
from swatch.errors import SwatchError
from swatch.maps import Svbrdf
from swatch.net.unet import SvbrdfUNet
from swatch.render.geometry import crop_window, sample_plane_window
from swatch.render.lights import PointLight
from swatch.render.scenes import (
    INPUT_LIGHT_DISTANCE,
    INPUT_LIGHT_INTENSITY,
    render_input,
    sample_loss_views,
)
from swatch.train.losses import RENDER_EPS, make_loss


@dataclass
class FinetuneConfig:
    """Fine-tuning hyper-parameters (saved in material.json with every result)."""

    iterations: int = DEFAULT_ITERATIONS
    crop_size: int = 256
    # 3e-4 beat 1e-4 (and matched 1e-3 with steadier normals) on diffuse and roughness at 100,
    # 250 and 400 steps (examples/experiments/learning_rate.py; docs/decisions.md).
    lr: float = 3e-4
    # Cosine decay of the learning rate to lr·lr_final_ratio over the run (1.0: constant).
    lr_final_ratio: float = 1.0
    # Linear ramp of the rate over the first steps (0 = none). A pre-trained net's first Adam
    # steps are full size whatever its gradients, which can scramble what it already knows;
    # the ramp does not depend on ``iterations``, so step-N snapshots stay exact.
    warmup_steps: int = 0
    # Rate multiplier that falls linearly from ``boost`` at step 1 to 1 at ``boost_steps``
    # (1 / 0 = none); like the warm-up it does not depend on ``iterations``.
    boost: float = 1.0
    boost_steps: int = 0
    # Rate multiplier on the read-out of diffuse, roughness and specular (their rows of the last
    # convolution and of the global injection into it); the normal rows keep ``lr``. With
    # ``head_boost_steps`` > 0 it falls linearly to 1 over that many steps (not on ``iterations``,
    # so step-N snapshots stay exact). Off: 10 over 100 steps won on materials no evaluation
    # uses, but not from the prior on the quality bar, where it helped random initialisation
    # more and one 500-step run from the prior wandered (docs/decisions.md).
    head_lr_scale: float = 1.0
    head_boost_steps: int = 0
    # Shrink and perturb the prior before its first step (Ash & Adams 2020, "On warm-starting
    # neural network training"): every convolution and linear weight W becomes
    # ``prior_shrink``·W + ``prior_perturb``·W_fresh, W_fresh a fresh net's (seeded by ``seed``).
    # The convolutions feeding instance norms are scale-free, so shrinking them raises their
    # effective Adam rate; the read-out and global track are pulled towards zero. Applied only
    # when fine-tuning starts from a prior (``init="prior"``); a random init is fresh already.
    # Off (1 / 0): 0.5 / 0.3 closed most of the prior's 100-step diffuse and roughness gap to
    # random init on the quality bar, not all of it, and at 500 steps was worse than the plain
    # prior on every map (docs/decisions.md, session 13).
    prior_shrink: float = 1.0
    prior_perturb: float = 0.0
    beta1: float = 0.5
    augment: bool = True
    scale_range: tuple[float, float] = (0.5, 2.0)
    exemplar_scale: float = 1.0  # known photo/exemplar pixel-scale ratio; centres scale_range
    rotate: bool = True
    single_probability: float = 0.1
    # Render each training crop as a window of the photo's plane (its light falloff and view
    # angles at the photo's pixel pitch) instead of as a whole plane of its own. Off: measured
    # worse on diffuse at 500 steps (docs/decisions.md). Needs ``finetune(photo_shape=)``.
    match_photo_footprint: bool = False
    # Half-width of the log-uniform per-channel gain on the exemplar's diffuse albedo
    # (swatch.augment.jitter_albedo); 0 = off. Applies with augment only.
    albedo_jitter: float = 0.0
    # Weight of a photo self-consistency term (0 = off, the paper's method): each step also
    # predicts a random crop of the photo itself and asks that prediction, rendered under the
    # ambient scene's point light (position fitted jointly, intensity fixed by the exposure) at
    # that crop's place on the photo's plane, to reproduce the crop. Needs ``finetune(photo=)``.
    photo_weight: float = 0.0
    photo_light_lr: float = 1e-2
    # Gradient-norm ceiling (0 = none, the default, so results match earlier runs bit for bit).
    # Steps whose gradient is not finite are always skipped.
    max_grad_norm: float = 0.0
    # Dropout rate on the net's innermost decoder layers while fine-tuning (None: the rate the
    # net was pre-trained with, 0.5). Inference never drops.
    dropout: float | None = None
    # Divergence guard: if the loss stays above ``collapse_factor`` × the median of the last
    # healthy losses for ``collapse_patience`` steps, restore the last healthy snapshot (taken
    # every ``snapshot_every`` steps) and halve the learning rate; 0 turns it off. A fine-tune on
    # metal_plate_02 died at step ≈ 420 (loss 0.42 → 9, tanh outputs saturated, zero gradient
    # ever after; docs/decisions.md), and a user would get grey maps without a word.
    collapse_factor: float = 5.0
    # Decay of an exponential moving average of the weights (0 = off: the last step's weights).
    # When on, the average is what the convergence checkpoints score and what is returned: a
    # batch-1 run at a constant rate wanders, and one late excursion decides the result.
    weight_average: float = 0.0
    collapse_patience: int = 3
    snapshot_every: int = 50
    n_diffuse: int = 3
    n_specular: int = 6
    ssim_views: int = 3
    # Direct L1 weight on the exemplar maps. The paper keeps pre-training's 0.1; the exemplars'
    # maps are ground truth for this surface, and a stronger term pins roughness and specular
    # that ambient renders barely constrain (facade roughness RMSE 0.87 -> 0.07; docs/decisions.md).
    map_weight: float = 1.0
    # Eager by default: on the Intel Xeon CI machine the compiled loss is slower (0.494 vs
    # 0.380 s/step, plus ~90 s of first-run compilation); it won 2.6x on an AMD EPYC.
    compile_loss: bool = False
    seed: int = 0

    def check(self) -> None:
        if self.iterations < 0:
            raise SwatchError(
                f"--iterations must be ≥ 0, got {self.iterations}",
                fix="use --iterations 0 to skip fine-tuning, or a positive number of steps",
            )
        if self.crop_size % 256 or self.crop_size <= 0:
            raise SwatchError(
                f"fine-tune crop size must be a multiple of 256, got {self.crop_size}",
                fix="use --crop-size 256 (the default) or 512",
            )
        if not 0 < self.lr_final_ratio <= 1:
            raise SwatchError(
                f"lr_final_ratio must lie in (0, 1], got {self.lr_final_ratio}",
                fix="use 1 for a constant learning rate",
            )
        if self.warmup_steps < 0:
            raise SwatchError(
                f"warmup_steps must be ≥ 0, got {self.warmup_steps}",
                fix="use 0 for no warm-up",
            )
        if not (math.isfinite(self.boost) and self.boost > 0) or self.boost_steps < 0:
            raise SwatchError(
                f"boost must be > 0 and boost_steps ≥ 0, got {self.boost} and {self.boost_steps}",
                fix="use boost 1 and boost_steps 0 for none",
            )
        if not (math.isfinite(self.head_lr_scale) and self.head_lr_scale > 0):
            raise SwatchError(
                f"head_lr_scale must be a positive finite number, got {self.head_lr_scale}",
                fix="use 1 for one rate for the whole net",
            )
        if not (math.isfinite(self.prior_shrink) and 0 < self.prior_shrink <= 1):
            raise SwatchError(
                f"prior_shrink must lie in (0, 1], got {self.prior_shrink}",
                fix="use 1 to start from the prior's weights unchanged",
            )
        if not (math.isfinite(self.prior_perturb) and 0 <= self.prior_perturb <= 1):
            raise SwatchError(
                f"prior_perturb must lie in [0, 1], got {self.prior_perturb}",
                fix="use 0 to add no fresh weights to the prior",
            )
        if self.head_boost_steps < 0:
            raise SwatchError(
                f"head_boost_steps must be ≥ 0, got {self.head_boost_steps}",
                fix="use 0 for a constant read-out rate",
            )
        if not (math.isfinite(self.albedo_jitter) and 0 <= self.albedo_jitter <= 1):
            raise SwatchError(
                f"albedo_jitter must lie in [0, 1], got {self.albedo_jitter}",
                fix="use 0 to turn the albedo gain off",
            )
        if not (math.isfinite(self.photo_weight) and self.photo_weight >= 0):
            raise SwatchError(
                f"photo_weight must be a finite number ≥ 0, got {self.photo_weight}",
                fix="use 0 to fine-tune on the exemplars alone",
            )
        if self.dropout is not None and not (math.isfinite(self.dropout) and 0 <= self.dropout < 1):
            raise SwatchError(
                f"fine-tune dropout must lie in [0, 1), got {self.dropout}",
                fix="leave it unset to keep the pre-trained rate",
            )
        if not (math.isfinite(self.max_grad_norm) and self.max_grad_norm >= 0):
            raise SwatchError(
                f"max_grad_norm must be a finite number ≥ 0, got {self.max_grad_norm}",
                fix="use 0 for no ceiling",
            )
        if not (math.isfinite(self.collapse_factor) and self.collapse_factor >= 0):
            raise SwatchError(f"collapse_factor must be ≥ 0, got {self.collapse_factor}")
        if not (math.isfinite(self.weight_average) and 0 <= self.weight_average < 1):
            raise SwatchError(
                f"weight_average must lie in [0, 1), got {self.weight_average}",
                fix="use 0 to return the last step's weights",
            )
        if self.collapse_patience < 1 or self.snapshot_every < 1:
            raise SwatchError("collapse_patience and snapshot_every must be ≥ 1")
        if not self.photo_light_lr > 0:
            raise SwatchError(f"photo_light_lr must be positive, got {self.photo_light_lr}")
        if not math.isfinite(self.exemplar_scale) or self.exemplar_scale <= 0:
            raise SwatchError(
                f"--exemplar-scale must be a positive finite number, got {self.exemplar_scale}",
                fix="use 1 when the photo and the exemplars have the same pixel scale",
            )

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class FinetuneHistory:
    losses: list[float] = field(default_factory=list)
    seconds: float = 0.0
    photo_losses: list[float] = field(default_factory=list)
    photo_light: list[float] | None = None  # fitted light position (photo term only)
    clipped_steps: int = 0  # steps whose gradient norm exceeded max_grad_norm
    skipped_steps: int = 0  # steps with a non-finite gradient, not applied
    rollbacks: list[int] = field(default_factory=list)  # steps at which a collapse was undone


def prepare_exemplars(exemplars: list[Svbrdf], crop_size: int) -> list[Svbrdf]:
    """Validate and make every exemplar at least ``crop_size`` on its short side."""
    if not exemplars:
        raise SwatchError("at least one exemplar is needed", fix="pass -e EXEMPLAR_DIR")
    out = []
    for i, e in enumerate(exemplars):
        e = e.validate(source=f"exemplar {i + 1}")
        short = min(e.height, e.width)
        if short < crop_size:
            f = crop_size / short
            e = e.resize(max(crop_size, round(e.height * f)), max(crop_size, round(e.width * f)))
        out.append(e.index(0) if e.batch > 1 else e)
    return out


def shrink_perturb(model: SvbrdfUNet, shrink: float, perturb: float, seed: int) -> SvbrdfUNet:
    """Shrink-and-perturb ``model`` in place: W ← shrink·W + perturb·W_fresh.

    Only weights with two or more dimensions (convolutions, linear layers) change; instance-norm
    gains and offsets and biases keep the prior's values. ``W_fresh`` comes from a fresh
    :class:`SvbrdfUNet` of the same config built under ``torch.manual_seed(seed)`` (the global
    RNG is restored afterwards), so a seed gives the same weights.

    Args:
        shrink: factor on the prior's weights, in (0, 1]; 1 with ``perturb`` 0 is a no-op.
        perturb: factor on the fresh weights, in [0, 1].

    Returns:
        ``model``.
    """
    if not (0 < shrink <= 1 and 0 <= perturb <= 1):
        raise ValueError(f"shrink must be in (0, 1] and perturb in [0, 1], got {shrink}, {perturb}")
    if shrink == 1 and perturb == 0:
        return model
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        fresh = dict(SvbrdfUNet(model.config).named_parameters())
    with torch.no_grad():
        for name, w in model.named_parameters():
            if w.ndim >= 2:
                w.mul_(shrink).add_(fresh[name].to(w.device, w.dtype), alpha=perturb)
    return model


def finetune_learning_rate(cfg: FinetuneConfig, step: int) -> float:
    """Learning rate of 1-based ``step``: cosine from ``lr`` to ``lr·lr_final_ratio``, times
    a linear ramp ``step / warmup_steps`` over the first ``warmup_steps`` steps and a boost
    falling linearly from ``boost`` to 1 over the first ``boost_steps`` steps."""
    ramp = min(1.0, step / cfg.warmup_steps) if cfg.warmup_steps > 0 else 1.0
    if cfg.boost_steps > 0 and step < cfg.boost_steps:
        ramp *= cfg.boost + (1.0 - cfg.boost) * (step - 1) / (cfg.boost_steps - 1)
    if cfg.lr_final_ratio == 1.0 or cfg.iterations <= 1:
        return cfg.lr * ramp
    t = (step - 1) / (cfg.iterations - 1)
    low = cfg.lr * cfg.lr_final_ratio
    return ramp * (low + 0.5 * (cfg.lr - low) * (1 + math.cos(math.pi * t)))


class _DivergenceGuard:
    """Snapshots of a healthy run and the test that it has collapsed (see FinetuneConfig)."""

    WINDOW = 50  # losses the healthy median is taken over

    def __init__(self, cfg: FinetuneConfig, model: torch.nn.Module, opt: torch.optim.Optimizer):
        self.cfg, self.model, self.opt = cfg, model, opt
        self.healthy: list[float] = []
        self.bad = 0
        self.snapshot = None
        self.lr_scale = 1.0
        if cfg.collapse_factor > 0:
            self._take_snapshot()  # the starting point is healthy by definition

    def _take_snapshot(self) -> None:
        self.snapshot = (
            copy.deepcopy(self.model.state_dict()),
            copy.deepcopy(self.opt.state_dict()),
        )

    def after_step(self, step: int, loss: float) -> bool:
        """Record ``loss``; True if the run was rolled back to its last snapshot."""
        if self.cfg.collapse_factor == 0:
            return False
        reference = statistics.median(self.healthy) if len(self.healthy) >= 10 else None
        if reference is not None and not loss <= self.cfg.collapse_factor * reference:
            self.bad += 1
            if self.bad >= self.cfg.collapse_patience:
                model_state, opt_state = self.snapshot
                self.model.load_state_dict(model_state)
                self.opt.load_state_dict(opt_state)
                self.lr_scale *= 0.5
                self.bad = 0
                return True
            return False
        self.bad = 0
        self.healthy = (self.healthy + [loss])[-self.WINDOW :]
        if step % self.cfg.snapshot_every == 0:
            self._take_snapshot()
        return False


def _guard_gradients(opt: torch.optim.Optimizer, max_norm: float, history) -> bool:
    """Clip the gradient norm to ``max_norm`` (0: no ceiling); False if it is not finite."""
    params = [p for group in opt.param_groups for p in group["params"] if p.grad is not None]
    if max_norm > 0:
        norm = torch.nn.utils.clip_grad_norm_(params, max_norm)
    else:
        norm = torch.linalg.vector_norm(torch.stack([p.grad.norm() for p in params]))
    if not torch.isfinite(norm):
        history.skipped_steps += 1
        opt.zero_grad(set_to_none=True)
        return False
    if max_norm > 0 and float(norm) > max_norm:
        history.clipped_steps += 1
    return True


class _ReadoutBoost:
    """Per-element learning rate for Adam on the read-out rows: after each step, the update of
    the diffuse, roughness and specular rows (channels 2–8) of the last convolution and of the
    global injection into it is scaled by ``scale``. Adam's update is element-wise, so this is
    exactly a rate ``scale × lr`` on those rows; the normal rows keep ``lr``."""

    def __init__(self, model: torch.nn.Module, cfg: FinetuneConfig):
        self.weights = []
        if cfg.head_lr_scale != 1.0 and hasattr(model, "out_up") and hasattr(model, "out_inject"):
            self.weights = [model.out_up.conv2.weight, model.out_inject.weight]
        self.cfg = cfg
        self.before: list[torch.Tensor] = []

    def scale(self, step: int) -> float:
        """The read-out's rate multiplier at 1-based ``step``."""
        s, k = self.cfg.head_lr_scale, self.cfg.head_boost_steps
        return s if k == 0 else 1.0 + (s - 1.0) * max(0.0, 1.0 - (step - 1) / k)

    def remember(self) -> None:
        self.before = [w.detach()[2:].clone() for w in self.weights]

    def apply(self, step: int) -> None:
        scale = self.scale(step)
        with torch.no_grad():
            for w, old in zip(self.weights, self.before, strict=True):
                w[2:] = old + scale * (w[2:] - old)


def finetune(
    model: SvbrdfUNet,
    exemplars: list[Svbrdf],
    cfg: FinetuneConfig,
    on_step: Callable[[int, float], None] | None = None,
    checkpoints: tuple[int, ...] = (),
    on_checkpoint: Callable[[int, SvbrdfUNet], None] | None = None,
    photo_shape: tuple[int, int] | None = None,
    photo: torch.Tensor | None = None,
) -> FinetuneHistory:
    """Fine-tune ``model`` in place; returns the loss of every step.

    Args:
        photo_shape: ``(height, width)`` of the photo the net will be run on; with
            ``cfg.match_photo_footprint`` each crop is rendered as a random window of it.
        photo: the linear, exposure-corrected ``[1, 3, H, W]`` photo, for ``cfg.photo_weight``
            (ignored when the weight is 0 or the photo is smaller than the crop).
        on_step: progress callback ``(step, loss)``.
        checkpoints: steps after which ``on_checkpoint(step, model)`` is called (convergence
            curves; the model is in eval mode during the call).
    """
    cfg.check()
    exemplars = prepare_exemplars(exemplars, cfg.crop_size)
    lo, hi = cfg.scale_range
    scale_range = (lo * cfg.exemplar_scale, hi * cfg.exemplar_scale)
    history = FinetuneHistory()
    footprint = (
        photo_shape
        if cfg.match_photo_footprint
        and photo_shape is not None
        and max(photo_shape) > cfg.crop_size
        else None
    )
    if cfg.iterations == 0:
        return history
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, betas=(cfg.beta1, 0.999))
    readout = _ReadoutBoost(model, cfg)
    use_photo = cfg.photo_weight > 0 and photo is not None
    if use_photo:
        if photo.ndim != 4 or photo.shape[:2] != (1, 3):
            raise ValueError(f"photo must be [1, 3, H, W], got {list(photo.shape)}")
        use_photo = min(photo.shape[2], photo.shape[3]) >= cfg.crop_size
    if use_photo:
        # Start overhead at the scene's light distance; only the position is fitted, so the
        # exposure keeps fixing the albedo scale.
        light_position = torch.nn.Parameter(torch.tensor([[[0.0, 0.0, INPUT_LIGHT_DISTANCE]]]))
        light_intensity = torch.full((1, 1, 1), INPUT_LIGHT_INTENSITY)
        opt.add_param_group({"params": [light_position], "lr": cfg.photo_light_lr})
    loss_fn = make_loss(cfg.compile_loss)
    g = torch.Generator().manual_seed(cfg.seed)
    guard = _DivergenceGuard(cfg, model, opt)
    averaged = None
    if cfg.weight_average > 0:
        averaged = AveragedModel(
            model, multi_avg_fn=get_ema_multi_avg_fn(cfg.weight_average), use_buffers=True
        )
    dropout = getattr(model, "dropout", None)  # SvbrdfUNet's shared nn.Dropout
    pretrained_dropout = dropout.p if dropout is not None else None
    if cfg.dropout is not None and dropout is not None:
        dropout.p = cfg.dropout
    t0 = time.perf_counter()
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(cfg.seed)
        model.train()
        for step in range(1, cfg.iterations + 1):
            opt.param_groups[0]["lr"] = finetune_learning_rate(cfg, step) * guard.lr_scale
            target = exemplar_sample(
                exemplars,
                cfg.crop_size,
                g,
                cfg.augment,
                scale_range,
                cfg.rotate,
                cfg.single_probability,
            )
            if cfg.augment and cfg.albedo_jitter > 0:
                target = jitter_albedo(target, g, cfg.albedo_jitter)
            window = None
            if footprint is not None:
                window = sample_plane_window(cfg.crop_size, cfg.crop_size, *footprint, g)
            inputs = log_encode(render_input(target, g, window=window))
            if use_photo:
                c = cfg.crop_size
                top = int(torch.randint(photo.shape[2] - c + 1, (), generator=g))
                left = int(torch.randint(photo.shape[3] - c + 1, (), generator=g))
                crop = photo[:, :, top : top + c, left : left + c]
                both = Svbrdf.from_network(model(torch.cat([inputs, log_encode(crop)])))
                pred, pred_photo = both.index(0), both.index(1)
            else:
                pred = Svbrdf.from_network(model(inputs))
            views = sample_loss_views(1, g, cfg.n_diffuse, cfg.n_specular)
            terms = loss_fn(pred, target, views, True, cfg.ssim_views, cfg.map_weight)
            total = terms.total
            if use_photo:
                light = PointLight(light_position, light_intensity)
                window = crop_window(top, left, c, c, photo.shape[2], photo.shape[3])
                rerender = render_input(
                    pred_photo, light=light, noise=False, bits=None, window=window
                )
                photo_term = (
                    (torch.log(rerender + RENDER_EPS) - torch.log(crop + RENDER_EPS)).abs().mean()
                )
                total = total + cfg.photo_weight * photo_term
                history.photo_losses.append(float(photo_term.detach()))
            opt.zero_grad(set_to_none=True)
            total.backward()
            if _guard_gradients(opt, cfg.max_grad_norm, history):
                readout.remember()
                opt.step()
                readout.apply(step)
            if averaged is not None:
                averaged.update_parameters(model)
            value = float(terms.total.detach())
            history.losses.append(value)
            if guard.after_step(step, value):
                history.rollbacks.append(step)
            if on_step is not None:
                on_step(step, value)
            if step in checkpoints and on_checkpoint is not None:
                scored = model if averaged is None else averaged.module
                scored.eval()
                on_checkpoint(step, scored)
                model.train()
    if averaged is not None:
        model.load_state_dict(averaged.module.state_dict())
    model.eval()
    if dropout is not None:
        dropout.p = pretrained_dropout
    history.seconds = time.perf_counter() - t0
    if use_photo:
        history.photo_light = [round(float(v), 4) for v in light_position.detach().flatten()]
    return history
