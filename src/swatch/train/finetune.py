"""Guided fine-tuning on the user's exemplars (paper §3.3–3.4).

Each step draws a training SVBRDF from the exemplars (:func:`swatch.augment.exemplar_sample`:
random pair, scale, crop, rotation/flip, Perlin-mask composition), renders it under the ambient
input scene, and takes one Adam step on the pre-training loss. Everything random comes from one
``torch.Generator`` seeded by ``seed`` and the global RNG (dropout) is forked and seeded too, so
the same seed gives bit-identical weights.

The settings are small frozen dataclasses grouped by concern and validated when built, so a
:class:`FinetuneConfig` that exists is a valid one; a bad value raises
:class:`~swatch.errors.ParameterError` naming the field.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import statistics
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import torch

from swatch.augment import exemplar_sample
from swatch.color import log_encode
from swatch.defaults import DEFAULT_ITERATIONS
from swatch.errors import ParameterError
from swatch.maps import Svbrdf
from swatch.net.unet import SvbrdfUNet
from swatch.render.photo_lighting import PhotoLightingConfig, render_photo_lighting
from swatch.render.scenes import render_input, sample_loss_views
from swatch.train.losses import make_loss


def _finite(value: float) -> bool:
    return isinstance(value, int | float) and math.isfinite(value)


def _whole(value: int) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


@dataclass(frozen=True)
class OptimConfig:
    """Adam's settings for the fine-tune."""

    lr: float = 3e-4  # learning rate, constant over the run
    beta1: float = 0.5  # Adam's first-moment decay (the second is 0.999)

    def __post_init__(self) -> None:
        if not (_finite(self.lr) and self.lr > 0):
            raise ParameterError(
                "lr", f"must be a positive finite number, got {self.lr}", fix="use lr=3e-4"
            )
        if not (_finite(self.beta1) and 0 <= self.beta1 < 1):
            raise ParameterError(
                "beta1", f"must lie in [0, 1), got {self.beta1}", fix="use beta1=0.5"
            )


@dataclass(frozen=True)
class SamplingConfig:
    """How each step's training SVBRDF is drawn from the exemplars
    (:func:`swatch.augment.exemplar_sample`)."""

    crop_size: int = 256  # side of the training crop in pixels, a multiple of 256
    augment: bool = True  # mix pairs of exemplars, rotate and flip; False: plain random crops
    scale_range: tuple[float, float] = (0.5, 2.0)  # random rescale of the exemplars, log-uniform
    exemplar_scale: float = 1.0  # known photo/exemplar pixel-scale ratio; centres scale_range
    rotate: bool = True  # random quarter turns and flips of the exemplars
    single_probability: float = 0.1  # chance that a step uses one exemplar without a mask

    def __post_init__(self) -> None:
        if not (_whole(self.crop_size) and self.crop_size > 0 and self.crop_size % 256 == 0):
            raise ParameterError(
                "crop_size",
                f"must be a positive multiple of 256, got {self.crop_size}",
                fix="use crop_size=256 (the default) or 512",
            )
        scale_range = tuple(self.scale_range)
        if not (
            len(scale_range) == 2
            and all(_finite(v) for v in scale_range)
            and 0 < scale_range[0] <= scale_range[1]
        ):
            raise ParameterError(
                "scale_range",
                f"must be two finite numbers 0 < low ≤ high, got {self.scale_range}",
                fix="use scale_range=(0.5, 2.0)",
            )
        object.__setattr__(self, "scale_range", scale_range)
        if not (_finite(self.exemplar_scale) and self.exemplar_scale > 0):
            raise ParameterError(
                "exemplar_scale",
                f"must be a positive finite number, got {self.exemplar_scale}",
                fix="use 1 when the photo and the exemplars have the same pixel scale",
            )
        if not (_finite(self.single_probability) and 0 <= self.single_probability <= 1):
            raise ParameterError(
                "single_probability",
                f"must lie in [0, 1], got {self.single_probability}",
                fix="use single_probability=0.1",
            )

    @property
    def scale_bounds(self) -> tuple[float, float]:
        """``scale_range`` centred on ``exemplar_scale``."""
        lo, hi = self.scale_range
        return (lo * self.exemplar_scale, hi * self.exemplar_scale)


@dataclass(frozen=True)
class LossConfig:
    """The rendering loss of each step (:func:`swatch.train.losses.make_loss`)."""

    map_weight: float = 1.0  # weight of the direct L1 term on the exemplar maps
    n_diffuse: int = 3  # render views with a random light and view direction
    n_specular: int = 6  # render views in a mirror configuration (light and view reflected)
    ssim_views: int = 3  # how many of those views also enter MS-SSIM (0: none)
    compile_render: bool = True  # torch.compile the renders (same loss, faster; eager fallback)

    def __post_init__(self) -> None:
        if not (_finite(self.map_weight) and self.map_weight >= 0):
            raise ParameterError(
                "map_weight",
                f"must be a finite number ≥ 0, got {self.map_weight}",
                fix="use map_weight=1.0",
            )
        for name in ("n_diffuse", "n_specular", "ssim_views"):
            value = getattr(self, name)
            if not (_whole(value) and value >= 0):
                raise ParameterError(name, f"must be a whole number ≥ 0, got {value!r}")
        if self.n_diffuse + self.n_specular < 1:
            raise ParameterError(
                "n_diffuse",
                f"and n_specular must add up to at least 1, got {self.n_diffuse} and "
                f"{self.n_specular}",
                fix="use n_diffuse=3 and n_specular=6",
            )


@dataclass(frozen=True)
class GuardConfig:
    """Divergence guard: a run that collapses is rolled back to its last healthy snapshot.

    Three signs of a collapse, each counted over consecutive steps:

    * a *spike*: the loss above ``collapse_factor`` × the median of the last healthy losses for
      ``collapse_patience`` steps;
    * a *plateau*: the loss above ``plateau_factor`` × that median for ``plateau_patience``
      steps (a net whose outputs have saturated sits at a few times its healthy loss, not
      always above ``collapse_factor`` ×);
    * *saturated outputs*: at least ``saturation_share`` of the network's tanh outputs within
      1e-3 of ±1 for ``collapse_patience`` steps (a state Adam never leaves: no gradient).

    Then the last healthy snapshot is restored and the learning rate halved. A snapshot only
    counts as healthy once ``plateau_patience`` healthy steps have followed it, so a snapshot
    taken as a collapse begins is not the one restored. A collapsed net would otherwise return
    grey maps.
    """

    collapse_factor: float = 5.0  # loss / healthy median that counts as collapsed; 0: guard off
    collapse_patience: int = 3  # collapsed steps in a row before the rollback
    snapshot_every: int = 50  # steps between snapshots of a healthy run
    plateau_factor: float = 2.5  # loss / healthy median that counts as a plateau; 0: not tested
    plateau_patience: int = 10  # plateau steps in a row before the rollback
    saturation_share: float = 0.9  # share of saturated outputs that counts as collapsed; 0: off

    def __post_init__(self) -> None:
        if not (_finite(self.collapse_factor) and self.collapse_factor >= 0):
            raise ParameterError(
                "collapse_factor",
                f"must be a finite number ≥ 0, got {self.collapse_factor}",
                fix="use collapse_factor=0 to turn the guard off",
            )
        if not (
            _finite(self.plateau_factor) and (self.plateau_factor == 0 or self.plateau_factor > 1)
        ):
            raise ParameterError(
                "plateau_factor",
                f"must be 0 or a finite number > 1, got {self.plateau_factor}",
                fix="use plateau_factor=2.5, or 0 to leave plateaus untested",
            )
        if not (_finite(self.saturation_share) and 0 <= self.saturation_share <= 1):
            raise ParameterError(
                "saturation_share",
                f"must lie in [0, 1], got {self.saturation_share}",
                fix="use saturation_share=0.9, or 0 to leave saturation untested",
            )
        for name in ("collapse_patience", "snapshot_every", "plateau_patience"):
            value = getattr(self, name)
            if not (_whole(value) and value >= 1):
                raise ParameterError(name, f"must be a whole number ≥ 1, got {value!r}")


@dataclass(frozen=True)
class LightingConfig:
    """The light each training crop is rendered under."""

    photo_lighting: float = 0.0  # share of steps under a random photo lighting, not the input scene
    photo_range: PhotoLightingConfig = field(default_factory=PhotoLightingConfig)  # its range

    def __post_init__(self) -> None:
        if not (_finite(self.photo_lighting) and 0 <= self.photo_lighting <= 1):
            raise ParameterError(
                "photo_lighting",
                f"must lie in [0, 1], got {self.photo_lighting}",
                fix="use photo_lighting=0 to render every crop under the input scene",
            )
        if not isinstance(self.photo_range, PhotoLightingConfig):
            raise ParameterError(
                "photo_range",
                f"must be a PhotoLightingConfig, got {type(self.photo_range).__name__}",
            )


_GROUPS = {
    "optim": OptimConfig,
    "sampling": SamplingConfig,
    "lighting": LightingConfig,
    "loss": LossConfig,
    "guard": GuardConfig,
}


@dataclass(frozen=True)
class FinetuneConfig:
    """Fine-tuning settings (saved, nested by group, in material.json with every result).

    Build it with groups (``FinetuneConfig(optim=OptimConfig(lr=1e-3))``) or change single
    settings by name with :meth:`updated` (``FinetuneConfig().updated(lr=1e-3)``).
    """

    iterations: int = DEFAULT_ITERATIONS  # Adam steps; 0: the network as loaded
    seed: int = 0  # seed of every random draw of the fine-tune (same seed, same weights)
    optim: OptimConfig = field(default_factory=OptimConfig)  # the optimiser
    sampling: SamplingConfig = field(default_factory=SamplingConfig)  # the training crops
    loss: LossConfig = field(default_factory=LossConfig)  # the loss of each step
    guard: GuardConfig = field(default_factory=GuardConfig)  # the divergence guard
    lighting: LightingConfig = field(default_factory=LightingConfig)  # the training renders' light

    def __post_init__(self) -> None:
        if not (_whole(self.iterations) and self.iterations >= 0):
            raise ParameterError(
                "iterations",
                f"must be ≥ 0, got {self.iterations}",
                fix="use iterations=0 to skip fine-tuning, or a positive number of steps",
            )
        if not _whole(self.seed):
            raise ParameterError("seed", f"must be a whole number, got {self.seed!r}")
        for name, cls in _GROUPS.items():
            if not isinstance(getattr(self, name), cls):
                raise ParameterError(
                    name,
                    f"must be an instance of {cls.__name__}, got {type(getattr(self, name)).__name__}",
                )

    @classmethod
    def settings(cls) -> dict[str, str]:
        """Every setting's name and dotted path: ``{"lr": "optim.lr", "optim.lr": "optim.lr",
        "iterations": "iterations", ...}`` (names are unique across the groups)."""
        out = {name: name for name in ("iterations", "seed", *_GROUPS)}
        for group, group_cls in _GROUPS.items():
            for f in dataclasses.fields(group_cls):
                path = f"{group}.{f.name}"
                out[f.name] = out[path] = path
        return out

    def updated(self, **changes) -> FinetuneConfig:
        """A copy with ``changes`` applied (and validated).

        Args:
            changes: settings by name (``lr=1e-3``, ``augment=False``) or dotted path
                (``**{"optim.lr": 1e-3}``); top-level fields and whole groups too.

        Raises:
            TypeError: a key is not a setting.
            ParameterError: a value is out of range.
        """
        paths = self.settings()
        top: dict = {}
        grouped: dict[str, dict] = {}
        for key, value in changes.items():
            if key not in paths:
                names = ", ".join(k for k in paths if "." not in k)
                raise TypeError(f"FinetuneConfig has no setting {key!r}; settings: {names}")
            group, _, name = paths[key].rpartition(".")
            if group:
                grouped.setdefault(group, {})[name] = value
            else:
                top[name] = value
        for group, values in grouped.items():
            top[group] = dataclasses.replace(top.get(group, getattr(self, group)), **values)
        return dataclasses.replace(self, **top)

    def to_dict(self) -> dict:
        """The settings as nested JSON-ready values (tuples become lists when dumped)."""
        return asdict(self)


@dataclass
class FinetuneHistory:
    losses: list[float] = field(default_factory=list)
    seconds: float = 0.0
    skipped_steps: int = 0  # steps with a non-finite gradient, not applied
    rollbacks: list[int] = field(default_factory=list)  # steps at which a collapse was undone


def prepare_exemplars(exemplars: list[Svbrdf], crop_size: int) -> list[Svbrdf]:
    """Validate and make every exemplar at least ``crop_size`` on its short side."""
    if not exemplars:
        raise ParameterError("exemplars", "must hold at least one exemplar")
    out = []
    for i, e in enumerate(exemplars):
        e = e.validate(source=f"exemplar {i + 1}")
        short = min(e.height, e.width)
        if short < crop_size:
            f = crop_size / short
            e = e.resize(max(crop_size, round(e.height * f)), max(crop_size, round(e.width * f)))
        out.append(e.index(0) if e.batch > 1 else e)
    return out


SATURATION_MARGIN = 1e-3  # a tanh output within this of ±1 counts as saturated


def saturated_share(out: torch.Tensor) -> float:
    """Share of the network's tanh outputs within :data:`SATURATION_MARGIN` of ±1."""
    return float((out.detach().abs() > 1 - SATURATION_MARGIN).float().mean())


class _DivergenceGuard:
    """Snapshots of a healthy run and the test that it has collapsed (see :class:`GuardConfig`)."""

    WINDOW = 50  # losses the healthy median is taken over

    def __init__(self, cfg: GuardConfig, model: torch.nn.Module, opt: torch.optim.Optimizer):
        self.cfg, self.model, self.opt = cfg, model, opt
        self.healthy: list[float] = []
        self.spike = self.plateau = 0  # bad steps in a row, by kind
        self.snapshot = None  # the state restored on a rollback
        self.pending: tuple[int, tuple] | None = None  # (step, state) not yet followed long enough
        self.lr_scale = 1.0
        if cfg.collapse_factor > 0:
            self.snapshot = self._state()  # the starting point is healthy by definition

    def _state(self) -> tuple:
        return copy.deepcopy(self.model.state_dict()), copy.deepcopy(self.opt.state_dict())

    def _rollback(self) -> None:
        model_state, opt_state = self.snapshot
        self.model.load_state_dict(model_state)
        self.opt.load_state_dict(opt_state)
        self.lr_scale *= 0.5
        self.spike = self.plateau = 0
        self.pending = None

    def after_step(self, step: int, loss: float, saturated: float = 0.0) -> bool:
        """Record a step's ``loss`` and the share of its outputs that were ``saturated``; True if
        the run was rolled back to its last healthy snapshot."""
        cfg = self.cfg
        if cfg.collapse_factor == 0:
            return False
        reference = statistics.median(self.healthy) if len(self.healthy) >= 10 else None
        spiked = reference is not None and not loss <= cfg.collapse_factor * reference
        high = reference is not None and cfg.plateau_factor > 0
        high = high and not loss <= cfg.plateau_factor * reference
        dead = cfg.saturation_share > 0 and saturated >= cfg.saturation_share
        if spiked or high or dead:
            self.pending = None  # the steps before a collapse are suspect
            self.spike = self.spike + 1 if spiked or dead else 0
            self.plateau = self.plateau + 1 if high or spiked else 0
            if self.spike >= cfg.collapse_patience or self.plateau >= cfg.plateau_patience:
                self._rollback()
                return True
            return False
        self.spike = self.plateau = 0
        self.healthy = (self.healthy + [loss])[-self.WINDOW :]
        if self.pending is not None and step - self.pending[0] >= cfg.plateau_patience:
            self.snapshot, self.pending = self.pending[1], None
        if step % cfg.snapshot_every == 0:
            self.pending = (step, self._state())
        return False


def _finite_gradients(opt: torch.optim.Optimizer, history: FinetuneHistory) -> bool:
    """False (and the gradients dropped, the step counted as skipped) if the gradient norm is
    not finite: one NaN step would poison Adam's moments for the rest of the run."""
    params = [p for group in opt.param_groups for p in group["params"] if p.grad is not None]
    norm = torch.linalg.vector_norm(torch.stack([p.grad.norm() for p in params]))
    if not torch.isfinite(norm):
        history.skipped_steps += 1
        opt.zero_grad(set_to_none=True)
        return False
    return True


def make_optimizer(model: torch.nn.Module, cfg: OptimConfig) -> torch.optim.Adam:
    """The fine-tune's Adam. ``fused``: one kernel updates every parameter, instead of a dozen
    operations per tensor (5 % of a step on 2 cores, docs/benchmarks.md)."""
    return torch.optim.Adam(model.parameters(), lr=cfg.lr, betas=(cfg.beta1, 0.999), fused=True)


def render_training_input(
    target: Svbrdf, cfg: LightingConfig, generator: torch.Generator
) -> torch.Tensor:
    """The "photo" of a training crop: the input scene, or with probability
    ``cfg.photo_lighting`` a random photo lighting (:mod:`swatch.render.photo_lighting`).

    With ``photo_lighting`` 0 no extra random number is drawn, so runs match those made before
    the option existed bit for bit.
    """
    if cfg.photo_lighting > 0 and float(torch.rand((), generator=generator)) < cfg.photo_lighting:
        return render_photo_lighting(target, generator, cfg.photo_range)
    return render_input(target, generator)


def _train_step(
    model: torch.nn.Module,
    opt: torch.optim.Optimizer,
    loss_fn,
    exemplars: list[Svbrdf],
    cfg: FinetuneConfig,
    generator: torch.Generator,
    history: FinetuneHistory,
) -> tuple[float, float]:
    """Draw a target, render it, take one Adam step; returns the step's loss and the share of
    the network's outputs that were saturated (:func:`saturated_share`)."""
    s, lc = cfg.sampling, cfg.loss
    target = exemplar_sample(
        exemplars, s.crop_size, generator, s.augment, s.scale_bounds, s.rotate, s.single_probability
    )
    inputs = log_encode(render_training_input(target, cfg.lighting, generator))
    out = model(inputs)
    pred = Svbrdf.from_network(out)
    views = sample_loss_views(1, generator, lc.n_diffuse, lc.n_specular)
    terms = loss_fn(pred, target, views, True, lc.ssim_views, lc.map_weight)
    opt.zero_grad(set_to_none=True)
    terms.total.backward()
    if _finite_gradients(opt, history):
        opt.step()
    return float(terms.total.detach()), saturated_share(out)


def finetune(
    model: SvbrdfUNet,
    exemplars: list[Svbrdf],
    cfg: FinetuneConfig,
    on_step: Callable[[int, float], None] | None = None,
    checkpoints: tuple[int, ...] = (),
    on_checkpoint: Callable[[int, SvbrdfUNet], None] | None = None,
) -> FinetuneHistory:
    """Fine-tune ``model`` in place; returns the loss of every step.

    Args:
        on_step: progress callback ``(step, loss)``.
        checkpoints: steps after which ``on_checkpoint(step, model)`` is called (convergence
            curves; the model is in eval mode during the call).
    """
    exemplars = prepare_exemplars(exemplars, cfg.sampling.crop_size)
    history = FinetuneHistory()
    if cfg.iterations == 0:
        return history
    opt = make_optimizer(model, cfg.optim)
    loss_fn = make_loss(compile_render=cfg.loss.compile_render)
    g = torch.Generator().manual_seed(cfg.seed)
    guard = _DivergenceGuard(cfg.guard, model, opt)
    t0 = time.perf_counter()
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(cfg.seed)
        model.train()
        for step in range(1, cfg.iterations + 1):
            opt.param_groups[0]["lr"] = cfg.optim.lr * guard.lr_scale
            value, saturated = _train_step(model, opt, loss_fn, exemplars, cfg, g, history)
            history.losses.append(value)
            if guard.after_step(step, value, saturated):
                history.rollbacks.append(step)
            if on_step is not None:
                on_step(step, value)
            if step in checkpoints and on_checkpoint is not None:
                model.eval()
                on_checkpoint(step, model)
                model.train()
    model.eval()
    history.seconds = time.perf_counter() - t0
    return history
