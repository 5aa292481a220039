"""Pre-training data: procedural (and optionally real) materials per step, their synthetic
photos and loss views, all drawn from seeds that are a pure function of (run seed, step, rank);
the fixed validation set; a pool of processes that builds the next steps ahead of the loop."""

from __future__ import annotations

import collections
import multiprocessing as mp
from pathlib import Path

import torch

from swatch.color import log_encode
from swatch.errors import SwatchError
from swatch.maps import Svbrdf, mix
from swatch.render.scenes import (
    LossViews,
    render_flash_input,
    render_input,
    sample_loss_views,
)
from swatch.train.pretrain.config import PretrainConfig

# Training seeds are drawn below this bound, validation seeds at or above it.
VALIDATION_SEED_BASE = 10**12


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
            from swatch.readers import load_material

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
