"""Settings of the patch method (:class:`PatchConfig`), checked when made."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from swatch.errors import ParameterError

LIGHT_MODES = ("fit", "guess")
INDEXES = ("auto", "faiss", "kdtree")
SHRINK_MAPS = ("normal", "diffuse", "roughness", "specular")
# Exemplar scales tried when ``exemplar_scale`` is None: an exemplar pixel may be 4× finer
# than a photo pixel (a close-up) or 2× coarser, in steps of a third of an octave.
AUTO_SCALES = tuple(round(2 ** (k / 3), 4) for k in range(-6, 4))


@dataclass(frozen=True)
class PatchConfig:
    """Settings of :func:`~swatch.methods.patch.patch_transfer` (defaults chosen on materials
    outside the quality bar; docs/methods.md).

    Raises:
        ParameterError: (a ``ValueError``) naming the first bad field, when made.
    """

    patch_size: int = 7
    """Side of the compared neighbourhoods in pixels (odd, ≥ 3)."""
    pca_dims: int = 16
    """Texture dimensions kept by PCA (≤ 3·patch_size²)."""
    level_weight: float = 1.0
    """Weight of the neighbourhood's mean log luminance relative to the exposure (0: ignore)."""
    lights: str = "fit"
    """``fit`` (a point light, a fill, the exposure, a gradient and the light's colour fitted to
    the photo) or ``guess`` (a fixed set of lights)."""
    windows: int = 3
    """``fit``: the exemplars are rendered at ``windows × windows`` places on the photo's plane."""
    exposure_prior: float = 1.0
    """``fit``: weight pulling the fitted exposure towards 1 (the pipeline has matched the photo's
    exposure to the exemplars' already, unless ``exposure="none"``)."""
    fit_ambient: bool = True
    """``fit``: fit a uniform fill (sky, light bounced off the room) besides the point light."""
    fit_gradient: bool = True
    """``fit``: fit a linear gradient of the light across the photo (a fall-off the point light
    does not explain); the photo's features are taken with it divided out."""
    fit_white_balance: bool = True
    """``fit``: fit the light's colour (per-channel gains); the photo's features are taken with
    it divided out."""
    position_weight: float = 0.5
    """``fit``: weight of the place on the plane (plane units, the photo spans [−1, 1])."""
    guess_lights: int = 4
    """``guess``: input-scene point lights on a ring, besides the frontal one."""
    guess_polar_deg: float = 30.0
    """``guess``: polar angle of the ring of lights, in degrees."""
    coherence: float = 0.25
    """A match taken over from a neighbour wins unless its distance is (1 + this) × worse."""
    query_stride: int = 4
    """The index is searched for every ``query_stride``-th pixel in each direction; the others
    start from those matches and propagation refines them (1: search every pixel)."""
    candidates: int = 8
    """Nearest indexed matches kept per searched pixel (each pixel starts from the best of its
    four surrounding searched pixels' candidates)."""
    propagation_passes: int = 2
    """Scan-order PatchMatch passes, alternately forward and backward (0: none)."""
    vote_size: int = 7
    """Side of the voting window (odd, ≤ patch_size): overlapping matches averaged per pixel."""
    library_size: int = 150_000
    """Most exemplar neighbourhoods in the nearest-neighbour index (seeded subsample)."""
    index: str = "auto"
    """``faiss`` (inverted file), ``kdtree`` (SciPy) or ``auto`` (faiss when installed)."""
    lists: float = 2.0
    """``faiss``: inverted lists, as a multiple of √(indexed entries) (more lists, each shorter:
    a probe scans fewer entries but finds the nearest less often)."""
    probes: int = 4
    """``faiss``: inverted lists visited per query (more: slower and closer to exact)."""
    kdtree_eps: float = 2.0
    """``kdtree``: a match may be (1 + this) × farther than the nearest (0: exact, very slow)."""
    exemplar_scale: float | None = 1.0
    """Photo pixels per exemplar pixel (0.5: the exemplars are 2× close-ups), the same for every
    exemplar; ``None`` chooses each exemplar's among :data:`AUTO_SCALES` by matching (on tuning
    materials it ties 1 on same-scale exemplars and finds most 2× and 3× close-ups, at the cost
    of a second library and search, docs/methods.md)."""
    shrink: tuple[str, ...] = ("normal", "roughness", "specular")
    """``fit``: maps (of ``normal`` — its tilt —, ``diffuse``, ``roughness``, ``specular``)
    whose copied variation is scaled by how well it predicts a held-out part of each exemplar
    (:mod:`~swatch.methods.patch.shrinkage`; empty: copied as they are)."""
    seed: int = 0
    """Seed of the library subsample, PCA sample and index training."""

    def __post_init__(self) -> None:
        if isinstance(self.shrink, list):  # from JSON
            object.__setattr__(self, "shrink", tuple(self.shrink))
        self._check_features()
        self._check_lights()
        self._check_search()

    def _check_features(self) -> None:
        """The patches, their PCA and the weights of the distance."""
        if self.patch_size < 3 or self.patch_size % 2 == 0:
            _bad("patch_size", f"must be odd and ≥ 3, got {self.patch_size}")
        if not 1 <= self.pca_dims <= 3 * self.patch_size**2:
            _bad(
                "pca_dims",
                f"must be in [1, 3·patch_size²] = [1, {3 * self.patch_size**2}], "
                f"got {self.pca_dims}",
            )
        for name in ("level_weight", "position_weight", "coherence", "exposure_prior"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                _bad(name, f"must be a finite number ≥ 0, got {v}")
        bad = [m for m in self.shrink if m not in SHRINK_MAPS]
        if isinstance(self.shrink, str) or bad:
            _bad("shrink", f"must be a tuple of {SHRINK_MAPS}, got {self.shrink!r}")
        s = self.exemplar_scale
        if s is not None and not (math.isfinite(s) and 0.05 <= s <= 20):
            _bad("exemplar_scale", f"must be None or in [0.05, 20], got {s}")

    def _check_lights(self) -> None:
        """How the photo's light is found."""
        if self.lights not in LIGHT_MODES:
            _bad("lights", f"must be one of {LIGHT_MODES}, got {self.lights!r}")
        if self.windows < 1:
            _bad("windows", f"must be ≥ 1, got {self.windows}")
        if self.guess_lights < 0:
            _bad("guess_lights", f"must be ≥ 0, got {self.guess_lights}")
        if not 0 <= self.guess_polar_deg < 90:
            _bad("guess_polar_deg", f"must be in [0, 90), got {self.guess_polar_deg}")

    def _check_search(self) -> None:
        """The nearest-neighbour search and the vote."""
        if self.query_stride < 1:
            _bad("query_stride", f"must be ≥ 1, got {self.query_stride}")
        if self.candidates < 1:
            _bad("candidates", f"must be ≥ 1, got {self.candidates}")
        if self.propagation_passes < 0:
            _bad("propagation_passes", f"must be ≥ 0, got {self.propagation_passes}")
        if self.vote_size < 1 or self.vote_size % 2 == 0 or self.vote_size > self.patch_size:
            _bad(
                "vote_size",
                f"must be odd and in [1, patch_size={self.patch_size}], got {self.vote_size}",
            )
        if self.library_size < 1:
            _bad("library_size", f"must be ≥ 1, got {self.library_size}")
        if self.index not in INDEXES:
            _bad("index", f"must be one of {INDEXES}, got {self.index!r}")
        if not (math.isfinite(self.lists) and 0 < self.lists <= 64):
            _bad("lists", f"must be in (0, 64], got {self.lists}")
        if self.probes < 1:
            _bad("probes", f"must be ≥ 1, got {self.probes}")
        if not (math.isfinite(self.kdtree_eps) and self.kdtree_eps >= 0):
            _bad("kdtree_eps", f"must be a finite number ≥ 0, got {self.kdtree_eps}")

    def to_dict(self) -> dict:
        return asdict(self)


def _bad(field: str, problem: str) -> None:
    raise ParameterError(field, problem, fix=f"see PatchConfig.{field}")
