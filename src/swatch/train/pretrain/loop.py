"""The pre-training loop: one process or many under ``torchrun``; rank 0 validates, logs and
checkpoints (docs/design.md §5.5)."""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import torch
import torch.distributed as dist

from swatch.errors import SwatchError
from swatch.maps import Svbrdf
from swatch.net.unet import SvbrdfUNet
from swatch.net.weights import save_weights
from swatch.render.scenes import LossViews, sample_loss_views
from swatch.train.losses import make_loss, rmse, svbrdf_loss
from swatch.train.pretrain.checkpoint import load_checkpoint, save_checkpoint
from swatch.train.pretrain.config import PretrainConfig
from swatch.train.pretrain.data import StepData, validation_set
from swatch.train.pretrain.logs import append_csv, plot_curves, truncate_csv


def learning_rate(cfg: PretrainConfig, step: int) -> float:
    """Linear warm-up (0 → lr over `warmup_steps`), then cosine decay to lr_final (docs/design.md
    §5.4)."""
    if step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    span = max(1, cfg.steps - cfg.warmup_steps)
    t = min(1.0, (step - cfg.warmup_steps) / span)
    return cfg.lr_final + 0.5 * (cfg.lr - cfg.lr_final) * (1 + math.cos(math.pi * t))


@torch.no_grad()
def evaluate_prior(
    model: SvbrdfUNet, mats: Svbrdf, inputs: torch.Tensor, seed: int = 1
) -> dict[str, float]:
    """Validation loss and per-map RMSE (in [0, 1] encodings, normals as (n+1)/2)."""
    was_training = model.training
    model.eval()
    g = torch.Generator().manual_seed(seed)
    totals: dict[str, float] = {}
    for i in range(mats.batch):
        pred = model.predict(inputs[i : i + 1])
        gt = mats.index(i)
        terms = svbrdf_loss(pred, gt, sample_loss_views(1, g)).as_floats()
        terms["rmse_normal"] = rmse((pred.normal + 1) / 2, (gt.normal + 1) / 2)
        terms["rmse_diffuse"] = rmse(pred.diffuse, gt.diffuse)
        terms["rmse_roughness"] = rmse(pred.roughness, gt.roughness)
        terms["rmse_specular"] = rmse(pred.specular, gt.specular)
        for k, v in terms.items():
            totals[k] = totals.get(k, 0.0) + v / mats.batch
    model.train(was_training)
    return totals


def _dist_info() -> tuple[int, int]:
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world > 1 and not dist.is_initialized():
        backend = "nccl" if torch.cuda.is_available() else "gloo"
        dist.init_process_group(backend)
    return (dist.get_rank(), dist.get_world_size()) if world > 1 else (0, 1)


def train_device(cfg: PretrainConfig) -> torch.device:
    """The device of ``cfg.device`` (``auto``: cuda when visible); one GPU per local rank."""
    if cfg.device == "cuda" and not torch.cuda.is_available():
        raise SwatchError(
            "the config asks for device cuda but PyTorch sees no CUDA GPU",
            fix="use device: cpu (or auto), or run on a machine with a GPU",
        )
    use_cuda = cfg.device == "cuda" or (cfg.device == "auto" and torch.cuda.is_available())
    if not use_cuda:
        return torch.device("cpu")
    local = int(os.environ.get("LOCAL_RANK", "0"))
    torch.cuda.set_device(local)
    return torch.device("cuda", local)


@dataclass
class PretrainResult:
    run: Path
    model: SvbrdfUNet
    step: int


@dataclass
class _Run:
    """What the loop works with, fixed for the run."""

    cfg: PretrainConfig
    folder: Path
    rank: int
    world: int
    device: torch.device
    model: SvbrdfUNet
    train_model: torch.nn.Module  # ``model``, or its DistributedDataParallel wrapper
    opt: torch.optim.Optimizer
    loss_fn: Callable
    val: tuple[Svbrdf, torch.Tensor] | None


@dataclass
class _Progress:
    """What the loop updates: the last step to run, the loss EMA and the best validation loss."""

    start: int
    end: int
    ema: float | None = None
    best_val: float = float("inf")


def _prepare_folder(cfg: PretrainConfig, resume: bool, rank: int) -> Path:
    """The run folder with the config as run; a folder with a checkpoint needs ``resume``."""
    run = Path(cfg.output_dir)
    if rank == 0:
        if run.exists() and not resume and (run / "checkpoint.json").exists():
            raise SwatchError(
                "run folder already has a checkpoint",
                path=run,
                fix="pass --resume or choose another output_dir",
            )
        run.mkdir(parents=True, exist_ok=True)
        (run / "config.yaml").write_text(cfg.to_yaml())
    return run


def _initial_model(cfg: PretrainConfig, resume: bool, device: torch.device, world: int):
    """The network: random, or ``init_weights`` for a new run; the same on every replica."""
    model = SvbrdfUNet(cfg.net)
    if cfg.init_weights and not resume:
        from swatch.net.weights import load_weights

        start_from, _ = load_weights(cfg.init_weights, expect=cfg.net)
        model.load_state_dict(start_from.state_dict())
    model.to(device)
    if world > 1:
        # Same initial weights on every replica (DDP also broadcasts from rank 0).
        for p in model.parameters():
            dist.broadcast(p.data, 0)
    return model


def _resume(run: Path, model: SvbrdfUNet, opt: torch.optim.Optimizer, rank: int) -> _Progress:
    """Restore the checkpoint; the CSVs lose the rows logged after it (they are logged again)."""
    info = load_checkpoint(run, model, opt)
    start = info["step"]
    progress = _Progress(start, start, info.get("loss_ema"), info.get("best_val", float("inf")))
    if rank == 0:
        truncate_csv(run / "train.csv", start)
        truncate_csv(run / "val.csv", start)
        print(f"resumed {run} at step {start}", flush=True)
    return progress


def _setup(cfg: PretrainConfig, resume: bool, max_steps: int | None) -> tuple[_Run, _Progress]:
    """Processes, folder, model, optimiser and validation set; the steps this call runs."""
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    rank, world = _dist_info()
    run = _prepare_folder(cfg, resume, rank)
    torch.manual_seed(cfg.seed * 7919 + rank)
    device = train_device(cfg)
    model = _initial_model(cfg, resume, device, world)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, betas=(cfg.beta1, 0.999))
    progress = _resume(run, model, opt, rank) if resume else _Progress(0, 0)
    train_model = model
    if world > 1:
        ids = [device.index] if device.type == "cuda" else None
        train_model = torch.nn.parallel.DistributedDataParallel(model, device_ids=ids)
    model.train()
    loss_fn = make_loss(cfg.compile_loss)
    val = None
    if rank == 0 and cfg.val_count > 0:
        val_mats, val_inputs = validation_set(cfg)
        val = (val_mats.to(device), val_inputs.to(device))
    start = progress.start
    progress.end = cfg.steps if max_steps is None else min(cfg.steps, start + max_steps)
    r = _Run(cfg, run, rank, world, device, model, train_model, opt, loss_fn, val)
    return r, progress


def _train_step(r: _Run, data: StepData, step: int):
    """One optimiser step; returns the loss value and its terms."""
    cfg = r.cfg
    for group in r.opt.param_groups:
        group["lr"] = learning_rate(cfg, step)
    target, inputs, views = data.get(step)
    target, inputs = target.to(r.device), inputs.to(r.device)
    views = LossViews(*(t.to(r.device) for t in (views.light, views.view, views.is_point)))
    pred = Svbrdf.from_network(r.train_model(inputs))
    terms = r.loss_fn(
        pred,
        target,
        views,
        True,
        cfg.ssim_views,
        cfg.map_weight,
        cfg.normal_weight,
        cfg.normal_l2_weight,
    )
    r.opt.zero_grad(set_to_none=True)
    terms.total.backward()
    r.opt.step()
    return float(terms.total.detach()), terms


def _log_step(r: _Run, p: _Progress, done: int, value: float, terms, rate: float, on_step) -> None:
    """The progress callback, and a ``train.csv`` row every ``log_every`` steps."""
    cfg = r.cfg
    if on_step is not None:
        on_step(done, cfg.steps, p.ema, rate)
    if done % cfg.log_every != 0:
        return
    row = {
        "step": done,
        "loss": value,
        "loss_ema": p.ema,
        "lr": r.opt.param_groups[0]["lr"],
        "steps_per_s": rate,
    }
    row.update({f"term_{k}": v for k, v in terms.as_floats().items() if k != "total"})
    append_csv(r.folder / "train.csv", row)
    if on_step is None:
        print(f"step {done} loss_ema {p.ema:.4f} {rate:.2f} step/s", flush=True)


def _validate(r: _Run, p: _Progress, done: int) -> None:
    """A ``val.csv`` row every ``val_every`` steps (and at the last), keeping the best weights."""
    cfg = r.cfg
    if r.val is None or not (done % cfg.val_every == 0 or done == cfg.steps):
        return
    scores = evaluate_prior(r.model, *r.val)
    append_csv(r.folder / "val.csv", {"step": done, **scores})
    plot_curves(r.folder)
    # Training spikes happen (loss_curve.png); keep the best validated weights.
    if scores["total"] < p.best_val:
        p.best_val = scores["total"]
        save_weights(
            r.model,
            r.folder / "best.safetensors",
            metadata={
                "scene": cfg.scene,
                "preset": cfg.preset,
                "steps": done,
                "val_total": p.best_val,
                "pretrain_config": asdict(cfg),
            },
        )


def _checkpoint(r: _Run, p: _Progress, done: int) -> None:
    """A checkpoint every ``checkpoint_every`` steps and at the last step of this call."""
    if done % r.cfg.checkpoint_every == 0 or done == p.end:
        save_checkpoint(
            r.folder,
            r.model,
            r.opt,
            done,
            {"loss_ema": p.ema, "world_size": r.world, "best_val": p.best_val},
        )


def _save_final(r: _Run, p: _Progress) -> None:
    """``weights.safetensors`` (relief damped by ``output_relief_gain``) and the loss curve."""
    cfg = r.cfg
    meta = {
        "scene": cfg.scene,
        "preset": cfg.preset,
        "steps": p.end,
        "pretrain_config": asdict(cfg),
        "loss_ema": p.ema,
    }
    if cfg.output_relief_gain != 1.0:
        r.model.scale_relief_(cfg.output_relief_gain)
        meta["relief_gain"] = cfg.output_relief_gain
    save_weights(r.model, r.folder / "weights.safetensors", metadata=meta)
    plot_curves(r.folder)


def _loop(r: _Run, p: _Progress, data: StepData, on_step, max_seconds: float | None) -> None:
    """Steps ``p.start`` to ``p.end``; a time limit moves ``p.end`` to the step that passed it."""
    t0 = time.time()
    step = p.start
    try:
        for step in range(p.start, p.end):
            value, terms = _train_step(r, data, step)
            p.ema = value if p.ema is None else 0.98 * p.ema + 0.02 * value
            done = step + 1
            rate = (done - p.start) / max(1e-6, time.time() - t0)
            if max_seconds is not None and time.time() - t0 > max_seconds:
                p.end = done  # checkpoint this step below, then stop
            if r.rank == 0:
                _log_step(r, p, done, value, terms, rate, on_step)
                _validate(r, p, done)
                _checkpoint(r, p, done)
            if r.world > 1 and done % r.cfg.checkpoint_every == 0:
                dist.barrier()
            if done == p.end:
                break
    except KeyboardInterrupt:
        if r.rank == 0:
            print(f"interrupted at step {step}; last checkpoint kept", flush=True)
        raise


def pretrain(
    cfg: PretrainConfig,
    resume: bool = False,
    on_step: Callable[[int, int, float, float], None] | None = None,
    max_steps: int | None = None,
    max_seconds: float | None = None,
) -> PretrainResult:
    """Run (or resume) pre-training; returns the run folder, the trained model and its step.

    Args:
        on_step: progress callback ``(step, total steps, loss EMA, steps per second)``, called
            after every step on rank 0; without one, a log line every ``log_every`` steps.
        max_steps: stop after this many steps *in this call* (checkpointing first), e.g. to
            split a long run into parts; the run can be resumed later.
        max_seconds: likewise, stop (with a checkpoint) after the first step that ends past
            this many seconds of training in this call (e.g. a time limit on a GPU machine).
            Each process measures its own time, so under ``torchrun`` prefer ``max_steps``.
    """
    r, p = _setup(cfg, resume, max_steps)
    data = StepData(cfg, r.rank, p.start, p.end)
    try:
        _loop(r, p, data, on_step, max_seconds)
    finally:
        data.close()
    if r.rank == 0:
        _save_final(r, p)
    if r.world > 1:
        dist.barrier()
    return PretrainResult(r.folder, r.model, p.end)
