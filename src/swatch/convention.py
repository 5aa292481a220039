"""Which way a normal map's green channel points: OpenGL (+Y up) or DirectX (+Y down), measured.

A tangent-space normal map baked from a surface is the gradient of a height field h: reading it
with the right green sign, the slopes ``(p, r) = (∂h/∂col, ∂h/∂row)`` with ``p = −n_x/n_z`` and
``r = +n_y/n_z`` (OpenGL: +Y is up, rows grow downwards) form a curl-free field. Reading it with
the wrong sign gives ``(p, −r)``, whose curl ``∂(−r)/∂col − ∂p/∂row = −2 ∂p/∂row`` is large
wherever the relief varies along both axes.

The test splits the slope field into its integrable and curl parts in the Fourier domain (the
Frankot–Chellappa projection): at frequency ``k = (u, v)`` the curl part of ``(P, R)`` is
``(u·R − v·P)/|k|``. :func:`curl_fractions` gives the share of the field's energy that is curl
under each reading, and :func:`normal_convention_score` their contrast

    score = (curl_dx − curl_gl) / (curl_dx + curl_gl + 0.001)  ∈ (−1, 1)

(> 0: the map reads as OpenGL; < 0: DirectX). Flipping the file's green channel swaps the two
readings, so it negates the score exactly.

Only periods of at least ``min_period_px`` (8) pixels of the file count: JPEG's 8×8 blocks and
sensor noise live above that frequency, carry no relief and, measured on the real maps of the
test data, dilute the contrast (the smallest margin on the 16 real maps rises from 0.08 to 0.21
with the cut). Relief that varies along one axis only (``h = f(col) + g(row)``: straight
grooves, a plain tile grid) is integrable under both readings and gives a score near 0: that
is weak evidence, not a wrong answer. Non-integrable white noise scores |score| < 0.02 (20 draws
of 512² maps; standard deviation 0.006), hence the ``weak_below`` default of 0.1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from swatch.errors import SwatchError
from swatch.shapes import check_shape

CONVENTIONS = ("auto", "gl", "dx")
_NAMES = {"gl": "OpenGL", "dx": "DirectX"}
# Steeper normals than this (n_z below) give unbounded slopes; clamp them.
_MIN_NZ = 0.05
# Curl shares below about this are rounding and 8-bit quantisation, not evidence: it is added
# to the score's denominator, so relief that is integrable both ways (or flat) scores near 0.
CURL_FLOOR = 1e-3


@dataclass
class ConventionConfig:
    """Settings of the normal-convention test.

    Attributes:
        min_period_px: ignore periods shorter than this many pixels of the file (JPEG blocks,
            noise).
        max_side: area-average larger maps down to about this many pixels on their long side
            first (speed: a 4K map costs what a 1K map does).
        weak_below: a score with ``|score|`` below this is weak evidence.
        disagree_above: a convention stated by a file name or document that the map contradicts
            with ``|score|`` above this is warned about.
    """

    min_period_px: float = 8.0
    max_side: int = 1024
    weak_below: float = 0.10
    disagree_above: float = 0.30

    def check(self) -> None:
        if not (self.min_period_px >= 2 and math.isfinite(self.min_period_px)):
            raise SwatchError(f"min_period_px must be >= 2, got {self.min_period_px}")
        if self.max_side < 16:
            raise SwatchError(f"max_side must be >= 16, got {self.max_side}")
        if not 0 <= self.weak_below <= self.disagree_above <= 1:
            raise SwatchError(
                "need 0 <= weak_below <= disagree_above <= 1, got "
                f"{self.weak_below} and {self.disagree_above}"
            )


def check_convention(normal_convention: str) -> str:
    """``normal_convention`` lower-cased, or a :class:`SwatchError` naming the choices."""
    value = str(normal_convention).lower()
    if value not in CONVENTIONS:
        raise SwatchError(
            f"normal_convention must be 'auto', 'gl' or 'dx', got {normal_convention!r}"
        )
    return value


def _check_encoded(encoded: torch.Tensor) -> None:
    check_shape(encoded, "B,3,H,W", name="encoded", tensor=True)
    if min(encoded.shape[-2:]) < 4:
        raise SwatchError(f"encoded must be at least 4x4 px, got {list(encoded.shape[-2:])}")


def curl_fractions(
    encoded: torch.Tensor, min_period_px: float = 8.0, max_side: int = 1024
) -> tuple[torch.Tensor, torch.Tensor]:
    """Share of a normal map's slope energy that is curl, read as OpenGL and as DirectX.

    Args:
        encoded: ``[B, 3, H, W]`` stored values (n+1)/2 in [0, 1], green as in the file.
        min_period_px: shortest period (in pixels of ``encoded``) that counts.
        max_side: area-average by an integer factor down to at most this long side first.

    Returns:
        ``(curl_gl, curl_dx)``, each ``[B]`` float64 in [0, 1] (0 where the map is flat).
    """
    _check_encoded(encoded)
    x = encoded.detach().to("cpu", torch.float64)
    factor = max(1, math.ceil(max(x.shape[-2:]) / max_side))
    if factor > 1:
        x = F.avg_pool2d(x, factor)  # averaging (n+1)/2 is averaging the vectors
    n = x * 2 - 1
    nz = n[:, 2].clamp_min(_MIN_NZ)
    p = -n[:, 0] / nz  # ∂h/∂col
    r = n[:, 1] / nz  # ∂h/∂row when +Y is up (OpenGL)
    p = p - p.mean((-2, -1), keepdim=True)
    r = r - r.mean((-2, -1), keepdim=True)
    h, w = p.shape[-2:]
    pf, rf = torch.fft.rfft2(p), torch.fft.rfft2(r)
    u = torch.fft.rfftfreq(w, dtype=torch.float64).view(1, -1)
    v = torch.fft.fftfreq(h, dtype=torch.float64).view(-1, 1)
    k2 = u * u + v * v
    cut = min(0.5, factor / min_period_px)  # cycles per pixel of the averaged map
    band = (k2 <= cut * cut) & (k2 > 0)
    # rfft2 keeps half the spectrum: count the mirrored columns twice.
    weight = torch.full_like(u, 2.0)
    weight[0, 0] = 1.0
    if w % 2 == 0:
        weight[0, -1] = 1.0
    weight = weight * band / k2.clamp_min(1e-12)
    curl_gl = ((u * rf - v * pf).abs() ** 2 * weight).sum((-2, -1))
    curl_dx = ((u * rf + v * pf).abs() ** 2 * weight).sum((-2, -1))
    total = ((pf.abs() ** 2 + rf.abs() ** 2) * weight * k2).sum((-2, -1))
    total = total.clamp_min(1e-30)
    return (curl_gl / total).clamp(0, 1), (curl_dx / total).clamp(0, 1)


def normal_convention_score(
    encoded: torch.Tensor, min_period_px: float = 8.0, max_side: int = 1024
) -> torch.Tensor:
    """How much better a normal map integrates read as OpenGL than as DirectX.

    Args:
        encoded: ``[B, 3, H, W]`` stored values (n+1)/2 in [0, 1], green as in the file.
        min_period_px: shortest period (in pixels of ``encoded``) that counts.
        max_side: area-average down to at most this long side first.

    Returns:
        ``[B]`` float64 scores in (−1, 1): > 0 favours OpenGL, < 0 DirectX, 0 for a flat map.

    Example:
        >>> y, x = torch.meshgrid(torch.arange(64.0), torch.arange(64.0), indexing="ij")
        >>> gr, gc = torch.gradient(3 * torch.sin(x / 4) * torch.sin(y / 6))
        >>> n = torch.stack([-gc, gr, torch.ones_like(gc)])[None]  # OpenGL: +Y up
        >>> enc = (n / n.norm(dim=1, keepdim=True) + 1) / 2
        >>> round(float(normal_convention_score(enc)), 2)
        0.94
    """
    gl, dx = curl_fractions(encoded, min_period_px, max_side)
    return (dx - gl) / (dx + gl + CURL_FLOOR)


class NormalConventionScore(nn.Module):
    """Module form of :func:`normal_convention_score` (``[B, 3, H, W]`` → ``[B]``)."""

    def __init__(self, min_period_px: float = 8.0, max_side: int = 1024) -> None:
        super().__init__()
        self.min_period_px = min_period_px
        self.max_side = max_side

    def forward(self, encoded: torch.Tensor) -> torch.Tensor:
        return normal_convention_score(encoded, self.min_period_px, self.max_side)


@dataclass
class ConventionEvidence:
    """What the map itself says about its green channel.

    Attributes:
        score: :func:`normal_convention_score` of the file as stored (> 0: OpenGL).
        curl_gl: share of the slope energy that is curl when read as OpenGL.
        curl_dx: the same when read as DirectX.
        weak: ``|score|`` is below :attr:`ConventionConfig.weak_below`.
    """

    score: float
    curl_gl: float
    curl_dx: float
    weak: bool

    @property
    def convention(self) -> str:
        """``"gl"`` or ``"dx"``: the reading with less curl (``"gl"`` on a tie)."""
        return "dx" if self.score < 0 else "gl"

    def describe(self) -> str:
        """e.g. ``score +0.87, curl 0.021 as OpenGL vs 0.290 as DirectX``."""
        return (
            f"score {self.score:+.2f}, curl {self.curl_gl:.3f} as OpenGL vs "
            f"{self.curl_dx:.3f} as DirectX"
        )


def detect_normal_convention(
    encoded: torch.Tensor, config: ConventionConfig | None = None
) -> ConventionEvidence:
    """Measure the convention of one stored normal map (batch 1); see the module docstring.

    Args:
        encoded: ``[1, 3, H, W]`` stored values (n+1)/2, green as in the file.
        config: test settings (defaults: :class:`ConventionConfig`).
    """
    cfg = config or ConventionConfig()
    cfg.check()
    _check_encoded(encoded)
    if encoded.shape[0] != 1:
        raise SwatchError(f"encoded must hold one map, got a batch of {encoded.shape[0]}")
    gl, dx = curl_fractions(encoded, cfg.min_period_px, cfg.max_side)
    gl_f, dx_f = float(gl[0]), float(dx[0])
    score = (dx_f - gl_f) / (dx_f + gl_f + CURL_FLOOR)
    return ConventionEvidence(score, gl_f, dx_f, abs(score) < cfg.weak_below)


@dataclass
class ConventionChoice:
    """The convention a loader uses for one normal map, and why.

    Attributes:
        directx: flip green when decoding.
        text: for the report's convention column, e.g. ``OpenGL (detected, score +0.87)``.
        evidence: the measurement (None when the map was too small to measure).
        warnings: messages for the report.
    """

    directx: bool
    text: str
    evidence: ConventionEvidence | None
    warnings: list[str]


def choose_convention(
    encoded: torch.Tensor,
    name: str,
    *,
    requested: str = "auto",
    stated: str | None = None,
    stated_by: str = "file name",
    config: ConventionConfig | None = None,
) -> ConventionChoice:
    """Decide how to read one normal map: ``requested`` > ``stated`` > measured > OpenGL.

    Args:
        encoded: ``[1, 3, H, W]`` stored values of the file (before any resampling).
        name: the file's name, for messages.
        requested: ``auto``, ``gl`` or ``dx`` (the loaders' ``normal_convention``).
        stated: ``gl``/``dx`` when a file name, sidecar or document says so, else None.
        stated_by: what stated it (``file name``, ``material.json``, ``glTF spec`` ...).
        config: test settings.

    Returns:
        The choice; a weak measurement falls back to OpenGL, with a warning.
    """
    requested = check_convention(requested)
    cfg = config or ConventionConfig()
    evidence = None
    if min(encoded.shape[-2:]) >= 4:
        evidence = detect_normal_convention(encoded, cfg)
    measured = "" if evidence is None else f"score {evidence.score:+.2f}"
    warnings: list[str] = []

    def text(conv: str, why: str) -> str:
        label = "DirectX (green flipped" if conv == "dx" else "OpenGL ("
        sep = "; " if conv == "dx" else ""
        return f"{label}{sep}{why}{', ' + measured if measured else ''})"

    def contradicted(conv: str) -> bool:
        return (
            evidence is not None
            and abs(evidence.score) >= cfg.disagree_above
            and evidence.convention != conv
        )

    if requested != "auto":
        if contradicted(requested):
            warnings.append(
                f"{name}: read as {_NAMES[requested]} as asked, but the map measures "
                f"{_NAMES[evidence.convention]} ({evidence.describe()})"
            )
        return ConventionChoice(requested == "dx", text(requested, "as asked"), evidence, warnings)
    if stated is not None:
        if contradicted(stated):
            warnings.append(
                f"{name}: the {stated_by} says {_NAMES[stated]} but the map measures "
                f"{_NAMES[evidence.convention]} ({evidence.describe()}); read as "
                f"{_NAMES[stated]} — override with normal_convention="
                f"{'dx' if stated == 'gl' else 'gl'!r} if it looks inverted"
            )
        return ConventionChoice(stated == "dx", text(stated, stated_by), evidence, warnings)
    if evidence is None or evidence.weak:
        why = "map too small to measure" if evidence is None else evidence.describe()
        warnings.append(
            f"{name}: normal convention unclear ({why}): read as OpenGL; texture sets from "
            "Substance, Megascans or Unreal are often DirectX — override with "
            "normal_convention='dx' if the relief looks inverted"
        )
        return ConventionChoice(False, text("gl", "weak evidence, default"), evidence, warnings)
    conv = evidence.convention
    return ConventionChoice(conv == "dx", text(conv, "detected"), evidence, warnings)
