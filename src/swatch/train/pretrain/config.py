"""The settings of a pre-training run: one :class:`PretrainConfig`, read from YAML and saved
as ``config.yaml`` beside the run."""

from __future__ import annotations

from dataclasses import MISSING, asdict, dataclass, field, fields
from pathlib import Path

import yaml

from swatch.errors import ParameterError, SwatchError
from swatch.net.unet import PRESETS, NetConfig


@dataclass(frozen=True)
class PretrainConfig:
    """Everything that defines a pre-training run; saved as ``config.yaml`` beside it.

    Checked when made: a bad value raises :class:`~swatch.errors.ParameterError` naming the
    field (:meth:`from_yaml` names the file too).
    """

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
        try:
            return cls(**data)
        except ParameterError as e:
            raise SwatchError(f"{e.parameter} {e.problem}", path=path, fix=e.fix) from None

    def __post_init__(self) -> None:
        self._check_training()
        self._check_data()

    def _check_training(self) -> None:
        """The network, the steps and the loss."""
        if self.scene not in ("ambient", "flash"):
            _bad("scene", f"must be ambient or flash, got {self.scene!r}")
        if self.preset not in PRESETS:
            _bad("preset", f"must be one of {sorted(PRESETS)}, got {self.preset!r}")
        for name in ("steps", "batch_size"):
            if getattr(self, name) < 1:
                _bad(name, f"must be ≥ 1, got {getattr(self, name)}")
        if self.crop_size % 256:
            _bad("crop_size", f"must be a multiple of 256, got {self.crop_size}")
        for name in ("map_weight", "normal_weight", "normal_l2_weight", "output_relief_gain"):
            if not getattr(self, name) >= 0:
                _bad(name, f"must be ≥ 0, got {getattr(self, name)}")
        if self.device not in ("cpu", "cuda", "auto"):
            _bad("device", f"must be cpu, cuda or auto, got {self.device!r}")

    def _check_data(self) -> None:
        """Where the training materials come from."""
        if not 0 <= self.real_fraction <= 1:
            _bad("real_fraction", f"must lie in [0, 1], got {self.real_fraction}")
        if self.data_workers < 0:
            _bad("data_workers", f"must be ≥ 0, got {self.data_workers}")
        for d in self.material_dirs if self.real_fraction > 0 else []:
            if not Path(d).is_dir():
                _bad("material_dirs", f"entry {d} is not a folder", fix="fix the path")

    def to_yaml(self) -> str:
        return yaml.safe_dump(asdict(self), sort_keys=False)

    @property
    def net(self) -> NetConfig:
        return PRESETS[self.preset]


def _bad(field: str, problem: str, fix: str = "edit that value in the config") -> None:
    raise ParameterError(field, problem, fix=fix)


def _default(f):
    return f.default_factory() if f.default is MISSING else f.default


def _same_kind(value, default) -> bool:
    """YAML types that fit a config field: bools only for bools, ints also for floats."""
    if isinstance(default, bool) or isinstance(value, bool):
        return isinstance(value, bool) and isinstance(default, bool)
    if isinstance(default, float):
        return isinstance(value, int | float)
    return isinstance(value, type(default))
