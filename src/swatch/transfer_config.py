"""The options of a transfer: one frozen :class:`TransferConfig`, checked when it is made.

The command line (``swatch transfer``), job files (:mod:`swatch.jobs`), the Python API
(:func:`swatch.transfer`, :func:`swatch.pipeline.iter_transfer`) and the evaluation protocol
each build one and hand it to the pipeline; every result records it in ``material.json``
(``metadata.transfer_config``), and :meth:`TransferConfig.from_dict` rebuilds it from there.

A bad value raises :class:`~swatch.errors.ParameterError` naming the Python field
(``tile_batch``); the command line names the flag instead (``--tile-batch``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

from swatch.errors import ParameterError
from swatch.methods.patch.config import PatchConfig
from swatch.regions import RegionConfig
from swatch.train.finetune import FinetuneConfig

# How each string option may be spelt (lower case).
KEEP_PRETRAINED_NORMALS = ("auto", "on", "off")
NORMAL_CONVENTIONS = ("auto", "gl", "dx")
EXPOSURE_MODES = ("auto", "none")
MAX_EXPOSURE_EV = 16.0  # an explicit exposure EV beyond this is a typo, not a photo

# The sub-configs, by field name.
_SUBCONFIGS = {"finetune": FinetuneConfig, "patch": PatchConfig, "regions": RegionConfig}


@dataclass(frozen=True)
class TransferConfig:
    """Every option of a transfer, but its inputs (photos, exemplars, regions) and callbacks.

    Build it with fields (``TransferConfig(method="net", tile=256)``) or change single
    settings by name with :meth:`updated` (``TransferConfig().updated(iterations=50)``).
    """

    method: str = "patch"
    """``patch`` (patch-based image analogy, the default), ``net`` (fine-tune and run the
    network, the paper's method) or ``lookup`` (nearest-colour preview); :mod:`swatch.methods`."""
    finetune: FinetuneConfig = field(default_factory=FinetuneConfig)
    """``net``: the fine-tune's settings (iterations, seed, crops, loss, ...)."""
    do_finetune: bool = True
    """``net``: fine-tune at all (False: run the network as loaded)."""
    patch: PatchConfig = field(default_factory=PatchConfig)
    """``patch``: the patch method's settings."""
    regions: RegionConfig = field(default_factory=RegionConfig)
    """How the user's regions constrain the result (:mod:`swatch.regions`)."""
    weights: str | None = None
    """``net``: network weights (``.safetensors``); None: the shipped ambient prior."""
    init: str = "prior"
    """``net``: start from the ``prior`` (the weights) or ``random`` (an ablation)."""
    keep_pretrained_normals: str | bool = "auto"
    """``net``: take the normals from the pre-trained network: ``on``, ``off`` or ``auto``
    (when every exemplar's normals are flat)."""
    tile: int = 512
    """``net``: tile side in pixels, a multiple of 256."""
    overlap: int = 256
    """``net``: overlap of neighbouring tiles in pixels, below ``tile``."""
    tile_batch: int = 1
    """``net``: tiles per forward pass."""
    device: str = "cpu"
    """``cpu`` or ``cuda`` (``cuda:N``): where the network runs."""
    runtime: str = "auto"
    """``net``: run the tiles in ``torch``, ``onnx`` (ONNX Runtime) or ``auto`` (ONNX Runtime
    when installed and ``device="cpu"``; :mod:`swatch.net.runtime`)."""
    normal_convention: str = "auto"
    """How the exemplars' normal maps are read: ``auto``, ``gl`` or ``dx``."""
    exposure: str | float = "auto"
    """The photo's exposure correction: ``auto`` (match the exemplars), ``none`` or a number
    of EV."""
    gamma: float | None = None
    """Decode the photo with ``x**gamma`` instead of sRGB (None: sRGB)."""
    stream_pixels: int | None = None
    """A photo file of more pixels than this is read as stored samples and its maps are made
    band by band while they are written (``net`` and ``patch``; not with regions); None never
    streams. ``swatch transfer`` passes :data:`swatch.pipeline.STREAM_PIXELS`."""

    def __post_init__(self) -> None:
        for name in ("method", "init", "device", "runtime", "normal_convention"):
            _check_text(name, getattr(self, name))
            object.__setattr__(self, name, str(getattr(self, name)))
        self._check_method()
        self._check_inference()
        self._check_inputs()
        for name, cls in _SUBCONFIGS.items():
            if not isinstance(getattr(self, name), cls):
                raise ParameterError(
                    name,
                    f"must be a {cls.__name__}, got {type(getattr(self, name)).__name__}",
                    fix=f"pass {name}={cls.__name__}(...)",
                )

    def _check_method(self) -> None:
        """The method and the network it starts from."""
        from swatch.methods import method_class
        from swatch.methods.net import check_init

        method_class(self.method)
        check_init(self.init)
        if not isinstance(self.do_finetune, bool):
            raise ParameterError("do_finetune", f"must be True or False, got {self.do_finetune!r}")
        if self.weights is not None:
            if not isinstance(self.weights, str | Path):
                raise ParameterError("weights", f"must be a path, got {self.weights!r}")
            object.__setattr__(self, "weights", str(self.weights))
        mode = self.keep_pretrained_normals
        if isinstance(mode, str):
            mode = str(mode).lower()  # a StrEnum member becomes its plain text
            object.__setattr__(self, "keep_pretrained_normals", mode)
        if not (isinstance(mode, bool) or mode in KEEP_PRETRAINED_NORMALS):
            raise ParameterError(
                "keep_pretrained_normals",
                f"must be True, False, 'auto', 'on' or 'off', got {mode!r}",
                fix="use keep_pretrained_normals='auto'",
            )

    def _check_inference(self) -> None:
        """Where and how the network runs over the photo."""
        from swatch.net.runtime import RUNTIMES
        from swatch.tiling import check_tiling

        for name in ("tile", "overlap", "tile_batch"):
            if not _whole(getattr(self, name)):
                raise ParameterError(name, f"must be a whole number, got {getattr(self, name)!r}")
        check_tiling(self.tile, self.overlap)
        if self.tile_batch < 1:
            raise ParameterError(
                "tile_batch", f"must be ≥ 1, got {self.tile_batch}", fix="use tile_batch=1"
            )
        device = self.device
        if device != "cpu" and not (device == "cuda" or device.startswith("cuda:")):
            # torch would accept "meta" or "mps" here and fail later with a traceback.
            raise ParameterError(
                "device", f"must be cpu or cuda, got {device!r}", fix="use device='cpu'"
            )
        if self.runtime not in RUNTIMES:
            raise ParameterError(
                "runtime",
                f"must be auto, torch or onnx, got {self.runtime!r}",
                fix="use runtime='auto'",
            )

    def _check_inputs(self) -> None:
        """How the photo and the exemplars are read."""
        if self.normal_convention not in NORMAL_CONVENTIONS:
            raise ParameterError(
                "normal_convention",
                f"must be auto, gl or dx, got {self.normal_convention!r}",
                fix="use normal_convention='auto'",
            )
        object.__setattr__(self, "exposure", checked_exposure(self.exposure))
        gamma = self.gamma
        if gamma is not None and not (
            isinstance(gamma, int | float) and not isinstance(gamma, bool) and gamma > 0
        ):
            raise ParameterError(
                "gamma",
                f"must be a positive number, got {gamma}",
                fix="use gamma=2.2 or leave it out",
            )
        if self.stream_pixels is not None and not (
            _whole(self.stream_pixels) and self.stream_pixels >= 1
        ):
            raise ParameterError(
                "stream_pixels",
                f"must be None or a whole number ≥ 1, got {self.stream_pixels!r}",
                fix="use stream_pixels=None to hold every photo whole",
            )

    @classmethod
    def settings(cls) -> dict[str, tuple[str, ...]]:
        """Every name :meth:`updated` takes → the fields it sets: ``{"tile": ("tile",),
        "lr": ("finetune.optim.lr",), "seed": ("finetune.seed", "patch.seed"), ...}`` (each
        path leads from the config to one field).

        A name with the sub-config's field in front (``"patch.seed"``, ``"finetune.optim.lr"``)
        sets that one field only; the fine-tune's dotted paths (``"optim.lr"``) are names too.
        """
        out: dict[str, list[str]] = {f.name: [f.name] for f in dataclasses.fields(cls)}
        for group, sub in _SUBCONFIGS.items():
            if sub is FinetuneConfig:
                names = FinetuneConfig.settings()  # {"lr": "optim.lr", "optim.lr": ...}
            else:
                names = {f.name: f.name for f in dataclasses.fields(sub)}
            for name, field_path in names.items():
                path = f"{group}.{field_path}"
                out[f"{group}.{name}"] = [path]
                if all("." in p for p in out.get(name, [])):  # not a field of TransferConfig
                    out.setdefault(name, []).append(path)
        return {k: tuple(v) for k, v in out.items()}

    def updated(self, **changes) -> TransferConfig:
        """A copy with ``changes`` applied (and checked).

        Args:
            changes: fields by name (``tile=256``, ``finetune=FinetuneConfig(...)``); then a
                setting of a sub-config by its own name (``iterations=50``, ``lr=1e-3``,
                ``patch_size=9``, ``feather=0.01``) or dotted path (``**{"patch.seed": 3}``).
                ``seed`` and ``exemplar_scale`` set both the fine-tune's and the patch
                method's; ``exemplar_scale=None`` lets the patch method choose each
                exemplar's scale by matching and leaves the fine-tune's as it is.

        Raises:
            TypeError: a key is not a setting.
            ParameterError: a value is out of range.
        """
        paths = self.settings()
        top: dict = {}
        nested: dict[str, dict] = {}
        for key, value in changes.items():
            if key not in paths:
                names = ", ".join(k for k in paths if "." not in k)
                raise TypeError(f"TransferConfig has no setting {key!r}; settings: {names}")
            for path in paths[key]:
                group, _, name = path.partition(".")
                if not name:
                    top[group] = value
                elif not (key == "exemplar_scale" and value is None and group == "finetune"):
                    nested.setdefault(group, {})[name] = value
        for group, values in nested.items():
            sub = top.get(group, getattr(self, group))
            if isinstance(sub, FinetuneConfig):
                top[group] = sub.updated(**values)
            elif isinstance(sub, _SUBCONFIGS[group]):
                top[group] = dataclasses.replace(sub, **values)
            # else: __post_init__ below names the field of the wrong type
        return dataclasses.replace(self, **top)

    def to_dict(self) -> dict:
        """The options as nested plain JSON values (dicts, lists, strings, numbers, None)."""
        return _plain(dataclasses.asdict(self))

    @classmethod
    def from_dict(cls, doc: dict) -> TransferConfig:
        """The config :meth:`to_dict` gave (e.g. read back from ``material.json``); keys left
        out take their defaults.

        Raises:
            ParameterError: an unknown key, or a bad value.
        """
        return _build(cls, doc, "")


def _whole(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _check_text(name: str, value: object) -> None:
    if not isinstance(value, str):
        raise ParameterError(name, f"must be a string, got {value!r}")


def checked_exposure(mode: object) -> str | float:
    """``"auto"``, ``"none"`` or a number of EV (text like ``"-1"`` becomes ``-1.0``)."""
    fix = "use exposure='auto', or e.g. exposure=-1"
    if isinstance(mode, str) and mode.strip().lower() in EXPOSURE_MODES:
        return mode.strip().lower()
    if isinstance(mode, bool) or not isinstance(mode, str | int | float):
        raise ParameterError("exposure", f"must be auto, none or a number of EV, got {mode!r}")
    try:
        ev = float(mode)
    except ValueError:
        raise ParameterError(
            "exposure", f"must be auto, none or a number of EV, got {mode!r}", fix=fix
        ) from None
    # NaN would reach the network and surface as a confusing "NaN in the normal map" error;
    # beyond ±16 EV 2**ev overflows or turns the photo black or white.
    if not abs(ev) <= MAX_EXPOSURE_EV:
        raise ParameterError(
            "exposure",
            f"must be auto, none or a number of EV within ±{MAX_EXPOSURE_EV:g}, got {mode!r}",
            fix=fix,
        )
    return ev


def _plain(value: object) -> object:
    """``value`` with every tuple a list (what JSON holds)."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


def _build(cls: type, doc: object, where: str):
    """An instance of the config dataclass ``cls`` from a mapping of its fields; nested configs
    and tuples are rebuilt from the types of the defaults."""
    if not isinstance(doc, dict):
        raise ParameterError(where or "config", f"must be a mapping, got {type(doc).__name__}")
    defaults = cls()
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(doc) - names, key=str)
    if unknown:
        raise ParameterError(
            f"{where}{unknown[0]}", f"is not a field of {cls.__name__}", fix="leave it out"
        )
    values = {}
    for key, value in doc.items():
        default = getattr(defaults, key)
        if dataclasses.is_dataclass(default):
            value = _build(type(default), value, f"{where}{key}.")
        elif isinstance(default, tuple) and isinstance(value, list):
            value = tuple(value)
        values[key] = value
    return cls(**values)
