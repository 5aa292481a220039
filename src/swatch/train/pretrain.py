"""Pre-training of the ambient (transfer) and flash (capture) priors on procedural SVBRDFs.

``swatch pretrain CONFIG.yaml [--resume]``. Data are generated on the fly from seeds that are a
pure function of (run seed, step, rank), so a resumed run sees exactly the materials it would
have seen; model, Adam state, RNG state and step are checkpointed together (safetensors + JSON,
never pickle). Validation uses procedural materials whose seeds lie in a range training never
draws. Runs on one process or many with ``torchrun`` (gloo on CPU, NCCL on GPU).
"""

from __future__ import annotations

import collections
import csv
import json
import math
import multiprocessing as mp
import os
import time
from collections.abc import Callable
from dataclasses import MISSING, asdict, dataclass, field, fields
from pathlib import Path

import torch
import torch.distributed as dist
import yaml
from safetensors.torch import load_file, save_file

from swatch.color import log_encode
from swatch.errors import SwatchError
from swatch.maps import Svbrdf, mix
from swatch.net.unet import PRESETS, NetConfig, SvbrdfUNet
from swatch.net.weights import save_weights
from swatch.outputs import staged_file
from swatch.render.scenes import (
    LossViews,
    render_flash_input,
    render_input,
    sample_loss_views,
)
from swatch.train.losses import make_loss, rmse, svbrdf_loss

# Training seeds are drawn below this bound, validation seeds at or above it.
VALIDATION_SEED_BASE = 10**12


@dataclass
class PretrainConfig:
    """Everything that defines a pre-training run; saved as ``config.yaml`` beside it."""

    output_dir: str = "runs/pretrain"
    scene: str = "ambient"  # ambient (transfer prior) | flash (capture prior)
    preset: str = "compact"
    steps: int = 20000
    batch_size: int = 1
    crop_size: int = 256
    lr: float = 2e-4
    lr_final: float = 2e-5  # cosine decay from lr to lr_final over `steps`, after warm-up
    warmup_steps: int = 500
    beta1: float = 0.5
    n_diffuse: int = 3
    n_specular: int = 6
    ssim_views: int = 3  # views that also enter MS-SSIM (9 = paper; see losses.ssim_view_indices)
    mix_probability: float = 0.5  # pair mixing α ~ U[0.1, 0.9] (docs/design.md §5.2)
    roughness_remap: bool = True  # r' = 0.9 r + 0.1 (docs/design.md §5.2)
    material_dirs: list[str] = field(default_factory=list)  # optional real materials
    real_fraction: float = 0.0  # share of samples drawn from material_dirs
    seed: int = 0
    val_count: int = 16
    val_every: int = 500
    checkpoint_every: int = 250
    log_every: int = 25
    compile_loss: bool = False  # eager is faster on the Intel Xeon CI machine (benchmarks.md)
    threads: int = 0  # 0: leave torch's default
    map_weight: float = 0.1  # direct L1 map term of the loss (docs/design.md §5.3: 0.1)
    normal_weight: float = 1.0  # extra factor on the normal part of the map term
    normal_l2_weight: float = 0.0  # weight of a squared normal error in the map term (losses.py)
    init_weights: str = ""  # start a new run from these weights (staged training), not random
    # Damp the relief of the written weights.safetensors by this factor (SvbrdfUNet.scale_relief_):
    # where one photo leaves relief ambiguous, a damped reading has the lower RMSE.
    output_relief_gain: float = 1.0
    # Where the net and the loss run: cpu, cuda, or auto (cuda when one is visible). Materials
    # and input renders are always made on the CPU, then moved.
    device: str = "cpu"
    # Processes that build the next steps' batches ahead of the loop (0: built in the loop).
    # Each batch depends only on (seed, step, rank) and the thread count (see _worker_init).
    data_workers: int = 0

    @classmethod
    def from_yaml(cls, path: str | Path) -> PretrainConfig:
        path = Path(path)
        if not path.exists():
            raise SwatchError(
                "config file not found", path=path, fix="check the path (examples in configs/)"
            )
        try:
            data = yaml.safe_load(path.read_text()) or {}
        except yaml.YAMLError as e:
            raise SwatchError(
                f"config is not valid YAML ({str(e).splitlines()[0]})", path=path
            ) from None
        if not isinstance(data, dict):
            raise SwatchError(
                f"config must be a mapping of keys to values, got a YAML {type(data).__name__}",
                path=path,
                fix="write one 'key: value' per line (see configs/)",
            )
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise SwatchError(
                f"unknown config keys {unknown}", path=path, fix=f"valid keys: {sorted(known)}"
            )
        for f in fields(cls):
            if f.name in data and not _same_kind(data[f.name], _default(f)):
                raise SwatchError(
                    f"config key {f.name!r} must be a {type(_default(f)).__name__}, got {data[f.name]!r}",
                    path=path,
                    fix=f"e.g. {f.name}: {_default(f)!r}",
                )
        cfg = cls(**data)
        cfg.check(path)
        return cfg

    def check(self, where: str | Path | None = None) -> None:
        def bad(msg: str) -> None:
            raise SwatchError(msg, path=where, fix="edit that value in the config")

        if self.scene not in ("ambient", "flash"):
            bad(f"scene must be ambient or flash, got {self.scene!r}")
        if self.preset not in PRESETS:
            bad(f"preset must be one of {sorted(PRESETS)}, got {self.preset!r}")
        if self.steps < 1 or self.batch_size < 1:
            bad("steps and batch_size must be ≥ 1")
        if self.crop_size % 256:
            bad(f"crop_size must be a multiple of 256, got {self.crop_size}")
        if not (self.map_weight >= 0 and self.normal_weight >= 0 and self.normal_l2_weight >= 0):
            bad("map_weight, normal_weight and normal_l2_weight must be ≥ 0")
        if not self.output_relief_gain >= 0:
            bad(f"output_relief_gain must be ≥ 0, got {self.output_relief_gain}")
        if not 0 <= self.real_fraction <= 1:
            bad(f"real_fraction must lie in [0, 1], got {self.real_fraction}")
        if self.device not in ("cpu", "cuda", "auto"):
            bad(f"device must be cpu, cuda or auto, got {self.device!r}")
        if self.data_workers < 0:
            bad(f"data_workers must be ≥ 0, got {self.data_workers}")
        for d in self.material_dirs if self.real_fraction > 0 else []:
            if not Path(d).is_dir():
                raise SwatchError(
                    "material_dirs entry is not a folder",
                    path=d,
                    fix="fix the path in the config",
                )

    def to_yaml(self) -> str:
        return yaml.safe_dump(asdict(self), sort_keys=False)

    @property
    def net(self) -> NetConfig:
        return PRESETS[self.preset]


def _default(f):
    return f.default_factory() if f.default is MISSING else f.default


def _same_kind(value, default) -> bool:
    """YAML types that fit a config field: bools only for bools, ints also for floats."""
    if isinstance(default, bool) or isinstance(value, bool):
        return isinstance(value, bool) and isinstance(default, bool)
    if isinstance(default, float):
        return isinstance(value, int | float)
    return isinstance(value, type(default))


# ---------------------------------------------------------------------- data
def training_seed(cfg: PretrainConfig, step: int, rank: int, index: int) -> int:
    """A unique seed per (run, step, rank, sample) that never reaches the validation range."""
    per_step = 64  # > 2 · batch for any sane batch size
    s = ((cfg.seed * 1_000_003 + rank) * 10_000_019 + step) * per_step + index
    return s % VALIDATION_SEED_BASE


def _procedural(seeds: list[int], size: int) -> Svbrdf:
    from swatch.synth.procedural import generate

    return Svbrdf.cat([generate(s, size=size) for s in seeds])


class MaterialStream:
    """Training materials for a step: procedural pairs, optionally mixed, plus real crops."""

    def __init__(self, cfg: PretrainConfig, rank: int = 0):
        self.cfg = cfg
        self.rank = rank
        self.real: list[Svbrdf] = []
        if cfg.material_dirs and cfg.real_fraction > 0:
            from swatch.materials import load_material

            for d in cfg.material_dirs:
                # A folder is a material itself or a collection of material folders.
                for p in [Path(d), *sorted(Path(d).rglob("*"))]:
                    if p.is_dir() and any(q.is_file() for q in p.iterdir()):
                        try:
                            self.real.append(load_material(p, size=2 * cfg.crop_size))
                        except SwatchError:
                            continue

    def batch(self, step: int) -> Svbrdf:
        cfg = self.cfg
        g = torch.Generator().manual_seed(training_seed(cfg, step, self.rank, 63))
        items = []
        for i in range(cfg.batch_size):
            if self.real and float(torch.rand((), generator=g)) < cfg.real_fraction:
                from swatch.augment import random_transform

                src = self.real[int(torch.randint(len(self.real), (), generator=g))]
                items.append(random_transform(src, cfg.crop_size, g, scale_range=(1.0, 2.0)))
                continue
            seeds = [
                training_seed(cfg, step, self.rank, 2 * i),
                training_seed(cfg, step, self.rank, 2 * i + 1),
            ]
            a = _procedural(seeds[:1], cfg.crop_size)
            if float(torch.rand((), generator=g)) < cfg.mix_probability:
                alpha = float(torch.rand((), generator=g)) * 0.8 + 0.1
                a = mix(a, _procedural(seeds[1:], cfg.crop_size), alpha)
            items.append(a)
        out = Svbrdf.cat(items)
        if cfg.roughness_remap:
            out.roughness = 0.9 * out.roughness + 0.1
        return out


def render_scene(
    scene: str, svbrdf: Svbrdf, generator: torch.Generator, jitter: bool = True
) -> torch.Tensor:
    """The network input for a scene: log-encoded synthetic photo in [−1, 1]."""
    render = render_input if scene == "ambient" else render_flash_input
    return log_encode(render(svbrdf, generator, jitter=jitter))


def step_data(
    stream: MaterialStream, step: int, rank: int = 0
) -> tuple[Svbrdf, torch.Tensor, LossViews]:
    """One step's targets, network inputs and loss views, all drawn from (seed, step, rank)."""
    cfg = stream.cfg
    target = stream.batch(step)
    g = torch.Generator().manual_seed(training_seed(cfg, step, rank, 62))
    inputs = render_scene(cfg.scene, target, g, jitter=True)
    views = sample_loss_views(cfg.batch_size, g, cfg.n_diffuse, cfg.n_specular)
    return target, inputs, views


_WORKER_STREAM: list[MaterialStream] = []


def _worker_init(cfg: PretrainConfig, rank: int) -> None:
    # Some synthesis ops round differently with the thread count: at ``cfg.threads`` (1 when
    # unset) the workers' batches equal the loop's when the loop runs at that count too.
    torch.set_num_threads(cfg.threads or 1)
    _WORKER_STREAM[:] = [MaterialStream(cfg, rank)]


def _worker_step(step: int) -> tuple[Svbrdf, torch.Tensor, LossViews]:
    stream = _WORKER_STREAM[0]
    return step_data(stream, step, stream.rank)


class StepData:
    """The batches of steps ``start, start + 1, ...`` in order, built in the loop or, with
    ``cfg.data_workers`` > 0, by a process pool that keeps ``2 × workers`` steps in flight (a
    bounded window: an unbounded ``imap`` would pile up a whole run's batches in memory)."""

    def __init__(self, cfg: PretrainConfig, rank: int, start: int, end: int):
        self.rank, self.next_step, self.end = rank, start, end
        self.pool = None
        self.pending: collections.deque = collections.deque()
        if cfg.data_workers == 0:
            self.stream = MaterialStream(cfg, rank)
            return
        ctx = mp.get_context("spawn")  # fork after torch threads have started can deadlock
        self.pool = ctx.Pool(cfg.data_workers, initializer=_worker_init, initargs=(cfg, rank))
        self.submitted = start
        for _ in range(2 * cfg.data_workers):
            self._submit()

    def _submit(self) -> None:
        if self.submitted < self.end:
            self.pending.append(self.pool.apply_async(_worker_step, (self.submitted,)))
            self.submitted += 1

    def get(self, step: int) -> tuple[Svbrdf, torch.Tensor, LossViews]:
        if step != self.next_step:
            raise ValueError(f"StepData is sequential: expected step {self.next_step}, got {step}")
        self.next_step += 1
        if self.pool is None:
            return step_data(self.stream, step, self.rank)
        out = self.pending.popleft().get()
        self._submit()
        return out

    def close(self) -> None:
        if self.pool is not None:
            self.pool.terminate()
            self.pool.join()
            self.pool = None


def validation_set(cfg: PretrainConfig) -> tuple[Svbrdf, torch.Tensor]:
    """Fixed validation materials (seeds ≥ VALIDATION_SEED_BASE) and their inputs."""
    mats = _procedural([VALIDATION_SEED_BASE + i for i in range(cfg.val_count)], cfg.crop_size)
    g = torch.Generator().manual_seed(VALIDATION_SEED_BASE)
    inputs = torch.cat(
        [render_scene(cfg.scene, mats.index(i), g, jitter=False) for i in range(mats.batch)]
    )
    return mats, inputs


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


# ---------------------------------------------------------------------- checkpoints
def _checkpoint_paths(run: Path) -> tuple[Path, Path]:
    return run / "checkpoint.safetensors", run / "checkpoint.json"


def save_checkpoint(
    run: Path, model: SvbrdfUNet, opt: torch.optim.Optimizer, step: int, extra: dict
) -> None:
    """Model + Adam moments + RNG state in safetensors, scalars in JSON; both written atomically.

    The JSON is written last and names the step, so a crash between the two writes leaves the
    previous JSON pointing at a file that already holds a newer step — detected on load.
    """
    tensors = {f"model/{k}": v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    params = [p for g in opt.param_groups for p in g["params"]]
    scalars = {}
    for i, p in enumerate(params):
        st = opt.state.get(p, {})
        for key, val in st.items():
            if torch.is_tensor(val) and val.ndim > 0:
                tensors[f"optim/{i}/{key}"] = val.detach().cpu().contiguous()
            else:
                scalars[f"{i}/{key}"] = float(val)
    tensors["rng/torch"] = torch.get_rng_state()
    if next(model.parameters()).is_cuda:  # dropout draws from the GPU's generator there
        tensors["rng/cuda"] = torch.cuda.get_rng_state()
    tensors["meta/step"] = torch.tensor([step], dtype=torch.int64)
    st_path, js_path = _checkpoint_paths(run)
    with staged_file(st_path, force=True, what="the checkpoint") as tmp:
        save_file(tensors, tmp)
    info = {"step": step, "optim_scalars": scalars, "lr": opt.param_groups[0]["lr"], **extra}
    with staged_file(js_path, force=True, what="the checkpoint") as tmp:
        tmp.write_text(json.dumps(info, indent=2))


def load_checkpoint(run: Path, model: SvbrdfUNet, opt: torch.optim.Optimizer) -> dict:
    st_path, js_path = _checkpoint_paths(run)
    if not st_path.exists() or not js_path.exists():
        raise SwatchError(
            "no checkpoint to resume from", path=run, fix="run without --resume to start fresh"
        )
    info = json.loads(js_path.read_text())
    tensors = load_file(str(st_path))
    if int(tensors["meta/step"][0]) != info["step"]:
        raise SwatchError("checkpoint tensors and JSON disagree on the step", path=st_path)
    model.load_state_dict({k[6:]: v for k, v in tensors.items() if k.startswith("model/")})
    params = [p for g in opt.param_groups for p in g["params"]]
    for i, p in enumerate(params):
        st = {}
        for k, v in tensors.items():
            if k.startswith(f"optim/{i}/"):
                st[k.split("/", 2)[2]] = v.to(p.device)
        for k, v in info["optim_scalars"].items():
            idx, key = k.split("/", 1)
            if int(idx) == i:
                st[key] = torch.tensor(v)
        if st:
            opt.state[p] = st
    torch.set_rng_state(tensors["rng/torch"])
    if "rng/cuda" in tensors and next(model.parameters()).is_cuda:
        torch.cuda.set_rng_state(tensors["rng/cuda"])
    return info


def weights_from_checkpoint(
    run: str | Path, out: str | Path, half: bool = False, metadata: dict | None = None
) -> Path:
    """Write the network of a run's latest checkpoint as a weights file (e.g. to ship it)."""
    run = Path(run)
    cfg = PretrainConfig.from_yaml(run / "config.yaml")
    st_path, js_path = _checkpoint_paths(run)
    if not st_path.exists():
        raise SwatchError("run has no checkpoint yet", path=run)
    info = json.loads(js_path.read_text())
    tensors = load_file(str(st_path))
    model = SvbrdfUNet(cfg.net)
    model.load_state_dict({k[6:]: v for k, v in tensors.items() if k.startswith("model/")})
    meta = {
        "scene": cfg.scene,
        "preset": cfg.preset,
        "steps": info["step"],
        "loss_ema": info.get("loss_ema"),
        "pretrain_config": asdict(cfg),
        **(metadata or {}),
    }
    return save_weights(model, out, metadata=meta, half=half)


# ---------------------------------------------------------------------- schedule
def learning_rate(cfg: PretrainConfig, step: int) -> float:
    """Linear warm-up (0 → lr over `warmup_steps`), then cosine decay to lr_final (docs/design.md
    §5.4)."""
    if step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    span = max(1, cfg.steps - cfg.warmup_steps)
    t = min(1.0, (step - cfg.warmup_steps) / span)
    return cfg.lr_final + 0.5 * (cfg.lr - cfg.lr_final) * (1 + math.cos(math.pi * t))


# ---------------------------------------------------------------------- plotting
def plot_curves(run: Path) -> None:
    """Loss-curve PNG from train.csv and val.csv (matplotlib, headless)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for name, col, axis in (("train.csv", "loss_ema", ax[0]), ("val.csv", "total", ax[0])):
        p = run / name
        if p.exists():
            rows = list(csv.DictReader(p.open()))
            if rows:
                axis.plot(
                    [int(r["step"]) for r in rows],
                    [float(r[col]) for r in rows],
                    label=f"{name[:-4]} {col}",
                )
    p = run / "val.csv"
    if p.exists():
        rows = list(csv.DictReader(p.open()))
        for key in ("rmse_normal", "rmse_diffuse", "rmse_roughness", "rmse_specular"):
            if rows and key in rows[0]:
                ax[1].plot([int(r["step"]) for r in rows], [float(r[key]) for r in rows], label=key)
    for a, t in zip(ax, ("loss", "validation RMSE"), strict=True):
        a.set_xlabel("step")
        a.set_title(t)
        if a.get_legend_handles_labels()[0]:  # a run without validation has nothing to label
            a.legend()
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(run / "loss_curve.png", dpi=90)
    plt.close(fig)


def _append_csv(path: Path, row: dict) -> None:
    new = not path.exists()
    with path.open("a", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(row))
        if new:
            w.writeheader()
        w.writerow(row)


def _truncate_csv(path: Path, step: int) -> None:
    """Drop rows logged after the checkpoint we resume from (they will be logged again)."""
    if not path.exists():
        return
    rows = list(csv.DictReader(path.open()))
    keep = [r for r in rows if int(r["step"]) <= step]
    if len(keep) == len(rows):
        return
    with path.open("w", newline="") as f:
        if keep:
            w = csv.DictWriter(f, fieldnames=list(keep[0]))
            w.writeheader()
            w.writerows(keep)


# ---------------------------------------------------------------------- main loop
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
    cfg.check()
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    rank, world = _dist_info()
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
    torch.manual_seed(cfg.seed * 7919 + rank)
    device = train_device(cfg)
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
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, betas=(cfg.beta1, 0.999))
    start = 0
    ema = None
    best_val = float("inf")
    if resume:
        info = load_checkpoint(run, model, opt)
        start = info["step"]
        ema = info.get("loss_ema")
        best_val = info.get("best_val", float("inf"))
        if rank == 0:
            _truncate_csv(run / "train.csv", start)
            _truncate_csv(run / "val.csv", start)
        if rank == 0:
            print(f"resumed {run} at step {start}", flush=True)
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
    end = cfg.steps if max_steps is None else min(cfg.steps, start + max_steps)
    data = StepData(cfg, rank, start, end)

    t0 = time.time()
    step = start
    try:
        for step in range(start, end):
            for group in opt.param_groups:
                group["lr"] = learning_rate(cfg, step)
            target, inputs, views = data.get(step)
            target, inputs = target.to(device), inputs.to(device)
            views = LossViews(*(t.to(device) for t in (views.light, views.view, views.is_point)))
            pred = Svbrdf.from_network(train_model(inputs))
            terms = loss_fn(
                pred,
                target,
                views,
                True,
                cfg.ssim_views,
                cfg.map_weight,
                cfg.normal_weight,
                cfg.normal_l2_weight,
            )
            opt.zero_grad(set_to_none=True)
            terms.total.backward()
            opt.step()
            value = float(terms.total.detach())
            ema = value if ema is None else 0.98 * ema + 0.02 * value
            done = step + 1
            rate = (done - start) / max(1e-6, time.time() - t0)
            if max_seconds is not None and time.time() - t0 > max_seconds:
                end = done  # checkpoint this step below, then stop
            if rank == 0:
                if on_step is not None:
                    on_step(done, cfg.steps, ema, rate)
                if done % cfg.log_every == 0:
                    row = {
                        "step": done,
                        "loss": value,
                        "loss_ema": ema,
                        "lr": opt.param_groups[0]["lr"],
                        "steps_per_s": rate,
                    }
                    row.update(
                        {f"term_{k}": v for k, v in terms.as_floats().items() if k != "total"}
                    )
                    _append_csv(run / "train.csv", row)
                    if on_step is None:
                        print(f"step {done} loss_ema {ema:.4f} {rate:.2f} step/s", flush=True)
                if val is not None and (done % cfg.val_every == 0 or done == cfg.steps):
                    scores = evaluate_prior(model, *val)
                    _append_csv(run / "val.csv", {"step": done, **scores})
                    plot_curves(run)
                    # Training spikes happen (loss_curve.png); keep the best validated weights.
                    if scores["total"] < best_val:
                        best_val = scores["total"]
                        save_weights(
                            model,
                            run / "best.safetensors",
                            metadata={
                                "scene": cfg.scene,
                                "preset": cfg.preset,
                                "steps": done,
                                "val_total": best_val,
                                "pretrain_config": asdict(cfg),
                            },
                        )
                if done % cfg.checkpoint_every == 0 or done == end:
                    save_checkpoint(
                        run,
                        model,
                        opt,
                        done,
                        {"loss_ema": ema, "world_size": world, "best_val": best_val},
                    )
            if world > 1 and done % cfg.checkpoint_every == 0:
                dist.barrier()
            if done == end:
                break
    except KeyboardInterrupt:
        if rank == 0:
            print(f"interrupted at step {step}; last checkpoint kept", flush=True)
        raise
    finally:
        data.close()
    if rank == 0:
        meta = {
            "scene": cfg.scene,
            "preset": cfg.preset,
            "steps": end,
            "pretrain_config": asdict(cfg),
            "loss_ema": ema,
        }
        if cfg.output_relief_gain != 1.0:
            model.scale_relief_(cfg.output_relief_gain)
            meta["relief_gain"] = cfg.output_relief_gain
        save_weights(model, run / "weights.safetensors", metadata=meta)
        plot_curves(run)
    if world > 1:
        dist.barrier()
    return PretrainResult(run, model, end)
