"""The settings of ``swatch evaluate``: one :class:`EvalConfig` (saved in ``metrics.json``)."""

from __future__ import annotations

from dataclasses import dataclass, field

from swatch.defaults import DEFAULT_ITERATIONS
from swatch.errors import ParameterError
from swatch.eval.protocol import CONDITIONS, LIGHTINGS

CONVERGENCE_STEPS = (0, 50, 100, 250, 500, 1000)


@dataclass(frozen=True)
class EvalConfig:
    """The protocol of one ``swatch evaluate`` run, checked when made (a bad value raises
    :class:`~swatch.errors.ParameterError` naming the field).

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

    def __post_init__(self) -> None:
        if self.lighting not in LIGHTINGS:
            raise ParameterError(
                "lighting",
                f"must be one of {', '.join(LIGHTINGS)}, got {self.lighting!r}",
                fix="use lighting='ambient'",
            )
        if self.exemplar_source not in ("gt", "capture"):
            raise ParameterError(
                "exemplar_source",
                f"must be gt or capture, got {self.exemplar_source!r}",
                fix="use exemplar_source='gt'",
            )
        bad = [c for c in self.conditions if c not in CONDITIONS]
        if bad:
            raise ParameterError(
                "conditions",
                f"holds unknown condition(s) {bad}",
                fix=f"choose from {','.join(CONDITIONS)}",
            )
        for name, least in (("photo_size", 8), ("exemplar_size", 8), ("k", 1), ("jobs", 1)):
            if getattr(self, name) < least:
                raise ParameterError(name, f"must be ≥ {least}, got {getattr(self, name)}")
        from swatch.tiling import check_tiling

        check_tiling(self.tile, self.overlap)
        if self.iterations < 0:
            raise ParameterError("iterations", f"must be ≥ 0, got {self.iterations}")
        if not self.seeds:
            raise ParameterError("seeds", "holds no seed", fix="use seeds=[0]")
        if not self.convergence_steps or min(self.convergence_steps) < 0:
            raise ParameterError(
                "convergence_steps",
                f"must be steps ≥ 0, at least one, got {self.convergence_steps}",
                fix="use convergence_steps=[0]",
            )
