"""The settings of ``swatch evaluate``: one :class:`EvalConfig` (saved in ``metrics.json``)."""

from __future__ import annotations

from dataclasses import dataclass, field

from swatch.defaults import DEFAULT_ITERATIONS
from swatch.eval.protocol import CONDITIONS

CONVERGENCE_STEPS = (0, 50, 100, 250, 500, 1000)


@dataclass
class EvalConfig:
    """The protocol of one ``swatch evaluate`` run.

    Attributes:
        photo_size: long side of the rendered "photo", in pixels.
        exemplar_size: side of each exemplar crop, in pixels.
        lighting: the photo's lighting, one of :data:`swatch.eval.protocol.LIGHTINGS`.
        exemplar_source: ``gt`` (crops of the ground truth) or ``capture`` (the flash network
            run on a simulated flash photo of each crop).
        k: exemplars per case.
        iterations: fine-tune steps of the table rows.
        seeds: one case per material and seed.
        conditions: the conditions run (:data:`swatch.eval.protocol.CONDITIONS`).
        convergence: record convergence curves of the conditions that have one.
        convergence_steps: the steps a curve records (``iterations`` is added).
        tile: tile size of tiled inference.
        overlap: tile overlap.
        weights: ambient network weights (None: the shipped ones).
        flash_weights: flash network weights of ``exemplar_source="capture"``.
        jobs: worker processes (1: in this process). Only the wall times depend on it.
    """

    photo_size: int = 1024
    exemplar_size: int = 256
    lighting: str = "ambient"  # ambient | mixed | raking | overcast (swatch.eval.protocol)
    exemplar_source: str = "gt"  # gt | capture
    k: int = 1
    iterations: int = DEFAULT_ITERATIONS
    seeds: list[int] = field(default_factory=lambda: [0])
    conditions: list[str] = field(default_factory=lambda: list(CONDITIONS))
    convergence: bool = True
    convergence_steps: list[int] = field(default_factory=lambda: list(CONVERGENCE_STEPS))
    tile: int = 512
    overlap: int = 256
    weights: str | None = None
    flash_weights: str | None = None
    # Worker processes (1: in this process). Only the wall times depend on it.
    jobs: int = 1
