"""What every transfer method is to the pipeline: :class:`TransferMethod`, and the registry.

A method is prepared once on the exemplars (the network fine-tunes there; the others keep
them), then run on each photo: whole (:meth:`TransferMethod.run`) or, for photos too large to
hold, band by band while the maps are written (:meth:`TransferMethod.run_streamed`). Adding a
method is one module with one subclass and one :func:`register` line; the pipeline reaches
methods only through :func:`method_class`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
import torch

from swatch.errors import ParameterError
from swatch.maps import Svbrdf


@dataclass
class MethodOptions:
    """The transfer options a method may read (the pipeline checked them).

    Attributes:
        device: ``cpu`` or ``cuda``.
        settings: the method's own settings (``finetune_config``, ``patch_config``, ``tile``
            …), taken by :func:`swatch.pipeline.iter_transfer` from its
            :class:`~swatch.transfer_config.TransferConfig`.
        on_step: fine-tune step callback ``(step, loss)``.
        on_tile: tile callback ``(done, total)``.
        on_progress: progress callback ``(done, total)`` of matching methods.
    """

    device: str = "cpu"
    settings: dict = field(default_factory=dict)
    on_step: Callable[[int, float], None] | None = None
    on_tile: Callable[[int, int], None] | None = None
    on_progress: Callable[[int, int], None] | None = None


@dataclass
class MethodOutput:
    """One photo's result: the maps, or the rows that make them while they are written.

    Attributes:
        svbrdf: the whole maps, or ``None`` when streamed.
        source: ``[1, 1, H, W]`` int64 exemplar each pixel copied from, where the method knows.
        rows: streamed: ``rows(on_tile=None)`` yields ``(y0, [10, h, W] float32)`` row blocks
            top to bottom (see :func:`swatch.materials.save_material_rows`).
        constrained: the user's regions were honoured by the method itself (no statistics
            correction afterwards).
    """

    svbrdf: Svbrdf | None = None
    source: torch.Tensor | None = None
    rows: Callable[..., Iterator[tuple[int, np.ndarray]]] | None = None
    constrained: bool = False


class TransferMethod:
    """A transfer method: prepared once on the exemplars, then run per photo.

    Subclasses set :attr:`name` and :attr:`streams`, and implement :meth:`run` (and
    :meth:`run_streamed` when :attr:`streams`).
    """

    name: ClassVar[str] = ""
    streams: ClassVar[bool] = False
    """Whether photos above the streaming size are run band by band (else they are read whole)."""
    constrains_regions: ClassVar[bool] = False
    """Whether :meth:`run` honours ``allowed`` itself."""

    def __init__(self, options: MethodOptions):
        self.options = options
        self.exemplars: list[Svbrdf] = []
        self.model = None  # the network, for methods that have one
        self.history = None  # the fine-tune's history, for methods that fine-tune

    def prepare(self, exemplars: list[Svbrdf], info: dict, timings: dict) -> None:
        """Once per job, before any photo: keep the exemplars (and fine-tune, for the net)."""
        self.exemplars = exemplars

    def run(
        self, photo: torch.Tensor, info: dict, timings: dict, allowed: torch.Tensor | None = None
    ) -> MethodOutput:
        """The maps of one linear, exposure-corrected ``[1, 3, H, W]`` photo.

        Args:
            allowed: ``[H, W]`` int8 exemplar each pixel may copy from (−1: any), when the user
                gave regions and :attr:`constrains_regions`.
        """
        raise NotImplementedError

    def run_streamed(
        self, source, gain: float, info: dict, timings: dict, allowed: torch.Tensor | None = None
    ) -> MethodOutput:
        """The streamed maps of a :class:`~swatch.images.photo.PhotoRows` photo times ``gain``
        (``allowed`` as for :meth:`run`, at the photo's size)."""
        raise NotImplementedError(f"{self.name} does not stream")


_REGISTRY: dict[str, type[TransferMethod]] = {}


def register(cls: type[TransferMethod]) -> type[TransferMethod]:
    """Class decorator: make ``cls`` available under ``cls.name``."""
    _REGISTRY[cls.name] = cls
    return cls


# What ``swatch transfer`` runs when no method is named: the best measured (docs/methods.md).
DEFAULT_METHOD = "patch"


def method_names() -> tuple[str, ...]:
    """The registered methods, the default first."""
    return (DEFAULT_METHOD, *sorted(n for n in _REGISTRY if n != DEFAULT_METHOD))


def method_class(name: str) -> type[TransferMethod]:
    """The method registered as ``name``.

    Raises:
        ParameterError: no such method.
    """
    if name not in _REGISTRY:
        names = method_names()
        raise ParameterError(
            "method",
            f"must be {', '.join(names[:-1])} or {names[-1]}, got {name!r}",
            fix=f"use method={names[0]!r}",
        )
    return _REGISTRY[name]
