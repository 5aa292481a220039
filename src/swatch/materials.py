"""Reading and writing material folders: vendor PBR layouts, Deschaintre strips, the swatch layout.

Everything here turns files into an :class:`~swatch.maps.Svbrdf` (batch 1, float32, linear,
unit OpenGL normals, validated) and back. What was read from where is recorded in a
:class:`MaterialReport` (and logged on the ``swatch.materials`` logger), which is what
``swatch info`` prints.

**Which file is which map.** A file name's stem is lower-cased and split into tokens at every
character that is not a letter or digit (``Bricks102_1K-JPG_NormalGL`` → ``bricks102 1k jpg
normalgl``). Known tokens name a map:

=============  ==============================================================================
map            tokens (layout)
=============  ==============================================================================
base colour    ``color`` (ambientCG), ``diff``, ``col`` (Poly Haven), ``albedo``, ``basecolor``,
               ``base color``, ``diffuse`` (generic)
normal         ``normalgl`` / ``normaldx`` (ambientCG), ``nor gl`` / ``nor dx`` (Poly Haven),
               ``normal``, ``nor``, ``nrm`` (generic: the convention is measured, see below)
roughness      ``roughness``, ``rough``; ``gloss``/``glossiness``/``smoothness`` give 1 − gloss
metalness      ``metalness``, ``metallic``, ``metal``
specular       ``specular``, ``spec``
packed         ``arm``, ``orm`` (R = AO, G = roughness, B = metal), ``metallicroughness``
               (glTF: G = roughness, B = metal), ``metallicsmoothness`` (Unity: R = metal,
               A = smoothness = 1 − roughness), ``maskmap`` (Unity HDRP: R = metal, G = AO,
               B = detail mask, A = smoothness)
not maps       ``ao``, ``ambientocclusion``, ``displacement``, ``disp``, ``height``, ``bump``,
               ``preview``, ``opacity``, ``emission`` ... (ignored)
=============  ==============================================================================

When a name holds several such tokens the **last one wins**: vendors put the map type after
the material's name, so ``rusty_metal_05_diff_1k`` is a colour map, not a metal map. Files
whose name has no map token (e.g. ambientCG's preview render ``Bricks102.png``) and files that
are not images are ignored and listed in the report.

**Normal convention.** A file name with a GL/DX token, a ``material.json`` sidecar, or the
loaders' ``normal_convention="gl"|"dx"`` decides. Otherwise the map itself does:
:mod:`swatch.convention` measures how curl-free its slope field is read each way and
reports the score; weak evidence falls back to OpenGL with a warning, and a name contradicted
by strong evidence is warned about.

**Other inputs.** ``.glb``/``.gltf``, ``.mtlx``, ``.usd*``, ``.zip`` archives and folders
written by ``swatch export`` (with ``export.json``) are read by :mod:`swatch.readers` and give
the same :class:`MaterialReport`.

**Model.** When the folder has a specular map, the colour map is the diffuse albedo ρd and the
two are used directly (this is the swatch layout, whose ``basecolor.png`` / ``metallic.png``
are derived copies and are then ignored). Otherwise the colour map is a base colour and
:func:`swatch.maps.metal_rough_to_diffuse_specular` converts it with the metalness (0 when
there is none).

**Colour spaces.** Colour maps (base colour, albedo, diffuse, specular) are sRGB-decoded; data
maps (normal, roughness, metalness, packed) are linear and any ICC profile on them is ignored.
Float files (EXR, float TIFF) are linear. A swatch ``material.json`` may override both per file.

**Ambiguity rules** (each choice is logged and listed in the report):

* NormalGL and NormalDX both present → the OpenGL map is used.
* An explicit roughness (or metalness) map beats the G (or B) channel of a packed map.
* With a specular map, a ``diffuse``-named colour map beats a base-colour-named one.
* Any other two candidates for one map (``albedo.jpg`` and ``albedo.png``, two ``_diff_``
  resolutions, two packed maps) is an error naming both files: remove one.
* A roughness file with R and B constant near 255 and a different G is a vendor-repacked
  glTF metal-rough texture (e.g. ``rosewood_veneer1_rough_1k.png``): G is read, with a
  warning. Other non-gray roughness files use the mean of RGB, with a warning.

**Defaults.** No roughness → 0.5, no normal → flat (both with a warning), no metalness → 0.
No colour map is an error naming the folder and the file names expected.

**Sizes.** Maps whose size differs from the colour map's are resampled to it (with a warning);
``size`` then resamples the material to ``size`` px on its long side.

**Deschaintre strips** (:func:`load_strip`): one image of K rows of four square tiles
``[normal | diffuse | roughness | specular]``, all values linear (no sRGB decode), normals
(n+1)/2 in the OpenGL frame (``crane1_example.png``: 1024×512 = 2 rows of 256 px tiles). The
Deschaintre-2019 test layout (14 tiles in one row: 10 renderings, then the four maps) is read too.

**Writing** (:func:`save_material`): the swatch layout, written into a temporary folder beside
the target and renamed into place, so no half-written folder is ever left behind.
"""

from __future__ import annotations

import contextlib
import contextvars
import functools
import json
import logging
import os
import re
import threading
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_EXCEPTION, ThreadPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from swatch.color import linear_to_srgb, srgb_to_linear
from swatch.convention import ConventionChoice, check_convention, choose_convention
from swatch.errors import SwatchError
from swatch.images import (
    IMAGE_SUFFIXES,
    ImageInfo,
    encode_image,
    image_format,
    read_image_with_info,
)
from swatch.maps import (
    Svbrdf,
    diffuse_specular_to_metal_rough,
    encode_normal,
    metal_rough_to_diffuse_specular,
)
from swatch.outputs import check_output_path, staged_folder

logger = logging.getLogger(__name__)

FORMAT_NAME = "swatch-material"
FORMAT_VERSION = 1
SIDECAR = "material.json"
DEFAULT_ROUGHNESS = 0.5
# A channel counts as constant when its standard deviation is below two 8-bit levels.
_CONSTANT_STD = 2.0 / 255.0
# Fraction of normals pointing into the surface above which we warn (JPEG noise gives a few).
_BACKFACING_WARN = 1e-3

# ---------------------------------------------------------------------- file-name rules
# token -> (role, layout family)
_TOKENS: dict[str, tuple[str, str]] = {
    "color": ("basecolor", "ambientCG"),
    "normalgl": ("normal_gl", "ambientCG"),
    "normaldx": ("normal_dx", "ambientCG"),
    "metalness": ("metallic", "ambientCG"),
    "diff": ("diffuse", "Poly Haven"),
    "col": ("basecolor", "Poly Haven"),
    "nor": ("normal", "Poly Haven"),
    "rough": ("roughness", "Poly Haven"),
    "metal": ("metallic", "Poly Haven"),
    "spec": ("specular", "Poly Haven"),
    "arm": ("arm", "Poly Haven"),
    "albedo": ("basecolor", "generic"),
    "basecolor": ("basecolor", "generic"),
    "basecolour": ("basecolor", "generic"),
    "colour": ("basecolor", "generic"),
    "diffuse": ("diffuse", "generic"),
    "normal": ("normal", "generic"),
    "normals": ("normal", "generic"),
    "nrm": ("normal", "generic"),
    "roughness": ("roughness", "generic"),
    "gloss": ("gloss", "generic"),
    "glossiness": ("gloss", "generic"),
    "smoothness": ("gloss", "Unity"),
    "metallicsmoothness": ("metal_smooth", "Unity"),
    "maskmap": ("hdrp_mask", "Unity HDRP"),
    "metallic": ("metallic", "generic"),
    "specular": ("specular", "generic"),
    "metallicroughness": ("metal_rough", "glTF"),
    "metalroughness": ("metal_rough", "glTF"),
    "roughnessmetallic": ("metal_rough", "glTF"),
    "orm": ("arm", "glTF"),
    "occlusionroughnessmetallic": ("arm", "glTF"),
}
_IGNORE_TOKENS = {
    "ao": "ambient occlusion is not used",
    "ambientocclusion": "ambient occlusion is not used",
    "occlusion": "ambient occlusion is not used",
    "displacement": "displacement is not used",
    "disp": "displacement is not used",
    "height": "height is not used",
    "heightmap": "height is not used",
    "bump": "bump maps are not used",
    "preview": "preview render",
    "thumb": "preview render",
    "thumbnail": "preview render",
    "opacity": "opacity is not used",
    "alpha": "opacity is not used",
    "mask": "masks are not used",
    "emission": "emission is not used",
    "emissive": "emission is not used",
    "cavity": "cavity is not used",
    "curvature": "curvature is not used",
    "translucency": "translucency is not used",
    "transmission": "transmission is not used",
    "subsurface": "subsurface scattering is not used",
    "sss": "subsurface scattering is not used",
    "idmap": "ID maps are not used",
}
# Two-token names: (first, second) -> role; the role sits at the second token's position.
_PAIRS: dict[tuple[str, str], tuple[str, str]] = {
    ("nor", "gl"): ("normal_gl", "Poly Haven"),
    ("nor", "dx"): ("normal_dx", "Poly Haven"),
    ("normal", "gl"): ("normal_gl", "generic"),
    ("normal", "dx"): ("normal_dx", "generic"),
    ("normal", "opengl"): ("normal_gl", "generic"),
    ("normal", "directx"): ("normal_dx", "generic"),
    ("base", "color"): ("basecolor", "generic"),
    ("base", "colour"): ("basecolor", "generic"),
    ("ambient", "occlusion"): ("ignore:ambient occlusion is not used", "generic"),
}
_COLOUR_ROLES = ("basecolor", "diffuse", "specular")
_EXPECTED = (
    "albedo/basecolor/diffuse.*, *_Color.* (ambientCG), *_diff_*/*_col_* (Poly Haven) "
    "or *_baseColor.* (glTF)"
)


def _tokens(stem: str) -> list[str]:
    return [t for t in re.split(r"[^a-z0-9]+", stem.lower()) if t]


def classify(name: str) -> tuple[str | None, str | None, str]:
    """The role a file name gives a map: ``(role, family, reason)``.

    ``role`` is one of ``basecolor, diffuse, specular, normal, normal_gl, normal_dx, roughness,
    gloss, metallic, arm, metal_rough, metal_smooth, hdrp_mask`` or None (not a map; ``reason`` says why). The last
    map token in the name wins.

    Example:
        >>> classify("rusty_metal_05_diff_1k.jpg")[:2]
        ('diffuse', 'Poly Haven')
        >>> classify("Bricks102_1K-JPG_AmbientOcclusion.jpg")[0] is None
        True
    """
    toks = _tokens(Path(name).stem)
    found: tuple[str, str] | None = None
    i = 0
    while i < len(toks):
        pair = _PAIRS.get((toks[i], toks[i + 1])) if i + 1 < len(toks) else None
        if pair is not None:
            found = pair
            i += 2
            continue
        if toks[i] in _TOKENS:
            found = _TOKENS[toks[i]]
        elif toks[i] in _IGNORE_TOKENS:
            found = (f"ignore:{_IGNORE_TOKENS[toks[i]]}", "")
        i += 1
    if found is None:
        return None, None, "file name names no map"
    role, family = found
    if role.startswith("ignore:"):
        return None, None, role[len("ignore:") :]
    return role, family, ""


# Files the loader does not read but an export ships as they are: token -> what they hold.
_EXTRA_TOKENS = {
    "ao": "ao",
    "ambientocclusion": "ao",
    "occlusion": "ao",
    "displacement": "height",
    "disp": "height",
    "height": "height",
    "heightmap": "height",
    "opacity": "opacity",
    "alpha": "opacity",
}


def classify_extra(name: str) -> str | None:
    """``ao``, ``height`` or ``opacity`` for a map file the loader ignores, else None.

    The same token rules as :func:`classify` (the last map-like token wins), applied to the
    maps a material folder may hold besides the four the model uses; ``swatch export`` passes
    them through.

    Example:
        >>> classify_extra("Bricks102_1K-JPG_AmbientOcclusion.jpg")
        'ao'
        >>> classify_extra("Bricks102_1K-JPG_Color.jpg") is None
        True
    """
    if classify(name)[0] is not None:
        return None
    toks = _tokens(Path(name).stem)
    role: str | None = None
    for i, tok in enumerate(toks):
        if tok == "occlusion" and i > 0 and toks[i - 1] == "ambient":
            role = "ao"
        elif tok in _EXTRA_TOKENS:
            role = _EXTRA_TOKENS[tok]
        elif tok in _IGNORE_TOKENS or tok in _TOKENS:
            role = None
    return role


# ---------------------------------------------------------------------- report
@dataclass
class MapSource:
    """Where one map of a material came from.

    Attributes:
        name: ``normal``, ``basecolor``, ``diffuse``, ``specular``, ``roughness`` or ``metallic``.
        file: the source file, or None when a default was used.
        channels: which channel(s) were used (``"RGB"``, ``"gray"``, ``"G"``, ``"mean of RGB"`` ...).
        colorspace: ``"sRGB"`` (decoded) or ``"linear"``; ``"-"`` for defaults.
        size: ``(width, height)`` of the file, None for defaults.
        bits: bits per channel in the file.
        convention: for normals, ``"OpenGL (...)"`` or ``"DirectX (green flipped; ...)"``
            with what decided it and the measured score.
        note: defaults used, channels ignored, ICC profiles ignored ...
        convention_score: for normals, :func:`swatch.convention.normal_convention_score`
            of the file as stored (> 0: OpenGL), None when not measured.
    """

    name: str
    file: Path | None
    channels: str
    colorspace: str
    size: tuple[int, int] | None = None
    bits: int | None = None
    convention: str | None = None
    note: str = ""
    convention_score: float | None = None

    @classmethod
    def of_file(
        cls,
        name: str,
        file: Path,
        channels: str,
        colorspace: str,
        info: ImageInfo,
        note: str = "",
        convention: str | None = None,
    ) -> MapSource:
        """The source of a map read from ``file``, with its size and bits from ``info``."""
        return cls(
            name, file, channels, colorspace, (info.width, info.height), info.bits, convention, note
        )


@dataclass
class MaterialReport:
    """What :func:`load_material_with_report` read, decided and warned about.

    Attributes:
        path: the material folder (or strip file).
        layout: ``ambientCG``, ``Poly Haven``, ``generic``, ``glTF``, ``swatch`` or
            ``Deschaintre strip`` / ``Deschaintre 2019``.
        model: ``metal-rough`` (converted) or ``diffuse-specular`` (used directly).
        size: ``(width, height)`` of the loaded maps.
        count: number of materials (K for a strip).
        maps: one :class:`MapSource` per map used.
        ignored: ``(file name, reason)`` for every file not used.
        choices: the ambiguity rules applied.
        warnings: everything that may not be what the user expects (also logged).
    """

    path: Path
    layout: str
    model: str
    size: tuple[int, int] = (0, 0)
    count: int = 1
    maps: list[MapSource] = field(default_factory=list)
    ignored: list[tuple[str, str]] = field(default_factory=list)
    choices: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    def map(self, name: str) -> MapSource | None:
        """The :class:`MapSource` called ``name``, or None."""
        return next((m for m in self.maps if m.name == name), None)

    def warn(self, message: str) -> None:
        self.warnings.append(message)
        logger.warning("%s: %s", self.path, message)

    def choose(self, message: str) -> None:
        self.choices.append(message)
        logger.info("%s: %s", self.path, message)

    def format(self) -> str:
        """A plain-text table for ``swatch info``."""
        what = f"{self.count} exemplars of " if self.count > 1 else ""
        lines = [
            f"{self.path}",
            f"  layout: {self.layout}   model: {self.model}   size: {what}{self.size[0]}x{self.size[1]}",
            f"  {'map':<10} {'file':<44} {'channels':<22} {'colour':<7} {'size':<10} {'bits':<5} notes",
        ]
        for m in self.maps:
            size = f"{m.size[0]}x{m.size[1]}" if m.size else "-"
            bits = str(m.bits) if m.bits else "-"
            fname = m.file.name if m.file is not None else "(none)"
            notes = "; ".join(x for x in (m.convention, m.note) if x)
            lines.append(
                f"  {m.name:<10} {fname:<44} {m.channels:<22} {m.colorspace:<7} {size:<10} {bits:<5} {notes}".rstrip()
            )
        if self.ignored:
            lines.append("  ignored:")
            lines.extend(f"    {name}: {reason}" for name, reason in self.ignored)
        if self.choices:
            lines.append("  choices:")
            lines.extend(f"    {c}" for c in self.choices)
        if self.warnings:
            lines.append("  warnings:")
            lines.extend(f"    {w}" for w in self.warnings)
        else:
            lines.append("  warnings: none")
        return "\n".join(lines)


# ---------------------------------------------------------------------- small pure helpers
def _to_tensor(arr: np.ndarray) -> torch.Tensor:
    """``H×W×C`` numpy → ``[1, C, H, W]`` float32 tensor."""
    return (
        torch.from_numpy(np.ascontiguousarray(arr, dtype=np.float32))
        .permute(2, 0, 1)
        .unsqueeze(0)
        .contiguous()
    )


def resample(t: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """Area-average when shrinking both sides, bilinear otherwise (``[B, C, H, W]``)."""
    if t.shape[-2:] == (height, width):
        return t
    if height <= t.shape[-2] and width <= t.shape[-1]:
        return F.interpolate(t, size=(height, width), mode="area")
    return F.interpolate(t, size=(height, width), mode="bilinear", align_corners=False)


def long_side_size(height: int, width: int, size: int) -> tuple[int, int]:
    """``(h, w)`` with the long side ``size`` and the aspect ratio kept (at least 1 px)."""
    if size < 1:
        raise SwatchError(f"size must be a positive number of pixels, got {size}")
    scale = size / max(height, width)
    return max(1, round(height * scale)), max(1, round(width * scale))


def _normalize(n: torch.Tensor) -> torch.Tensor:
    """Unit vectors along dim 1; zero-length ones become (0, 0, 1).

    Written out because ``Tensor.norm(dim=1)`` (and so ``F.normalize``) is tens of times
    slower than this on CPU for ``[B, 3, H, W]`` maps.
    """
    length = (n * n).sum(1, keepdim=True).sqrt()
    flat = torch.zeros_like(n)
    flat[:, 2] = 1
    return torch.where(length > 1e-6, n / length.clamp_min(1e-6), flat)


def normal_from_encoded(encoded: torch.Tensor, directx: bool = False) -> tuple[torch.Tensor, float]:
    """Stored (n+1)/2 ``[B,3,H,W]`` → unit OpenGL normals, and the fraction that pointed inwards.

    Same decoding as :func:`swatch.maps.decode_normal`. Normals with n_z < 0 (compression
    noise, bad exports) are folded onto the surface plane before renormalising, because the
    renderer and :meth:`Svbrdf.validate` need n_z ≥ 0.
    """
    if encoded.ndim != 4 or encoded.shape[1] != 3:
        raise SwatchError(f"normal map must have shape [B, 3, H, W], got {list(encoded.shape)}")
    n = encoded * 2 - 1
    if directx:
        n = n * torch.tensor([1.0, -1.0, 1.0], dtype=n.dtype).view(1, 3, 1, 1)
    frac = float((n[:, 2] < 0).float().mean())
    if frac > 0:
        n = torch.cat([n[:, :2], n[:, 2:3].clamp_min(0)], 1)
    return _normalize(n), frac


def normal_source(
    file: Path, info: ImageInfo, choice: ConventionChoice, note: str = ""
) -> MapSource:
    """The report line of a normal map: RGB, linear, the convention chosen and its score."""
    src = MapSource.of_file("normal", file, "RGB", "linear", info, note, choice.text)
    if choice.evidence is not None:
        src.convention_score = round(choice.evidence.score, 4)
    return src


def decode_normals(
    encoded: torch.Tensor, directx: bool, label: str, report: MaterialReport
) -> torch.Tensor:
    """:func:`normal_from_encoded`, warning in ``report`` when normals had to be folded."""
    n, inward = normal_from_encoded(encoded, directx=directx)
    if inward > _BACKFACING_WARN:
        report.warn(f"{label}: {inward:.1%} of the normals point into the surface; folded onto it")
    return n


def roughness_channel(arr: np.ndarray) -> tuple[np.ndarray, str, str | None]:
    """Pick the roughness samples of a gray or RGB roughness file.

    Returns:
        ``(H×W×1 array, channels description, warning or None)``.
    """
    if arr.shape[2] == 1:
        return arr, "gray", None
    r, g, b = arr[..., 0], arr[..., 1], arr[..., 2]
    spread = float(max(np.abs(r - g).mean(), np.abs(g - b).mean()))
    if spread < 1.0 / 255.0:
        return arr.mean(2, keepdims=True), "mean of RGB (gray)", None
    r_const, b_const = float(r.std()) < _CONSTANT_STD, float(b.std()) < _CONSTANT_STD
    if r_const and b_const and float(r.mean()) > 0.9 and float(b.mean()) > 0.9:
        return (
            g[..., None],
            "G",
            "R and B are constant near 255 while G differs: a repacked glTF metal-rough file, "
            "roughness read from G",
        )
    return (
        arr.mean(2, keepdims=True),
        "mean of RGB",
        f"roughness channels differ (mean |R−G|, |G−B| up to {spread * 255:.1f} levels); "
        "using the mean of RGB",
    )


def _gray(arr: np.ndarray) -> tuple[np.ndarray, str]:
    if arr.shape[2] == 1:
        return arr, "gray"
    return arr.mean(2, keepdims=True), "mean of RGB"


# ---------------------------------------------------------------------- folder scan
@dataclass
class _Candidate:
    path: Path
    role: str
    family: str


def _read_sidecar(folder: Path) -> dict:
    path = folder / SIDECAR
    if not path.is_file():
        return {}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise SwatchError(
            f"is not valid JSON ({e})", path=path, fix="fix or delete the file"
        ) from None
    if not isinstance(data, dict):
        raise SwatchError("must hold a JSON object", path=path, fix="fix or delete the file")
    version = data.get("format_version")
    if isinstance(version, int) and version > FORMAT_VERSION:
        logger.warning(
            "%s: format_version %s is newer than this swatch reads (%s)",
            path,
            version,
            FORMAT_VERSION,
        )
    return data


def _scan(folder: Path, report: MaterialReport) -> dict[str, list[_Candidate]]:
    roles: dict[str, list[_Candidate]] = {}
    for path in sorted(folder.iterdir(), key=lambda p: p.name.lower()):
        if path.name.startswith("."):
            continue
        if path.is_dir():
            continue
        if path.suffix.lower() not in IMAGE_SUFFIXES:
            if path.name != SIDECAR:
                report.ignored.append((path.name, "not an image"))
            continue
        role, family, reason = classify(path.name)
        if role is None:
            report.ignored.append((path.name, reason))
            continue
        roles.setdefault(role, []).append(_Candidate(path, role, family or ""))
    return roles


def _two_candidates(folder: Path, what: str, cands: list[_Candidate]) -> SwatchError:
    names = " and ".join(c.path.name for c in cands[:3])
    more = f" (and {len(cands) - 3} more)" if len(cands) > 3 else ""
    count = "two" if len(cands) == 2 else "several"
    return SwatchError(
        f"{count} candidate files for the {what} map: {names}{more}",
        path=folder,
        fix="remove or rename all but one of them",
    )


def _one(folder: Path, what: str, cands: list[_Candidate]) -> _Candidate | None:
    if not cands:
        return None
    if len(cands) > 1:
        raise _two_candidates(folder, what, cands)
    return cands[0]


def _ignore(report: MaterialReport, cands: list[_Candidate], reason: str) -> None:
    for c in cands:
        report.ignored.append((c.path.name, reason))


# ---------------------------------------------------------------------- map readers
def _colorspace(sidecar: dict, path: Path, default: str, info: ImageInfo) -> str:
    if info.is_float:
        return "linear"
    entry = (
        sidecar.get("files", {}).get(path.name, {})
        if isinstance(sidecar.get("files"), dict)
        else {}
    )
    cs = str(entry.get("colorspace", default)).lower() if isinstance(entry, dict) else default
    return "sRGB" if cs in ("srgb", "s-rgb") else "linear"


# Maps of more pixels than this, read for a smaller ``size``, are box-filtered while decoding,
# so a 16k² material is never held as float32 whole (what `swatch view` and `export --size` do).
SHRINK_ON_READ_PIXELS = 4096 * 4096
# The ``size`` of the load in progress (None: full resolution).
_READ_SIZE: contextvars.ContextVar[int | None] = contextvars.ContextVar("read_size", default=None)


def _read(path: Path) -> tuple[np.ndarray, ImageInfo]:
    size = _READ_SIZE.get()
    if size is None:
        return read_image_with_info(path)
    from swatch.images import read_samples
    from swatch.tiling import BoxDownsampler

    samples, info = read_samples(path, memmap=True)
    h, w = samples.shape[:2]
    factor = max(h, w) // (2 * size)
    if h * w <= SHRINK_ON_READ_PIXELS or factor < 2 or samples.dtype.kind != "u":
        del samples
        return read_image_with_info(path)
    scale = np.float32(2 ** (samples.dtype.itemsize * 8) - 1)
    box = BoxDownsampler(samples.shape[2], h, w, factor)
    band = factor * max(1, (1 << 22) // (w * factor))
    for y in range(0, h, band):
        strip = np.divide(samples[y : y + band], scale, dtype=np.float32)
        box.add(y, strip.transpose(2, 0, 1))
    arr = np.ascontiguousarray(box.result().transpose(1, 2, 0))
    info.notes.append(f"box-filtered by {factor} while reading (read for {size} px)")
    info.height, info.width = arr.shape[:2]
    return arr, info


def _data_note(info: ImageInfo, report: MaterialReport, what: str) -> str:
    notes = []
    if info.had_alpha:
        report.warn(f"{info.path.name}: alpha channel dropped from the {what} map")
        notes.append("alpha dropped")
    if info.had_icc:
        notes.append("ICC ignored")
    return ", ".join(notes)


def _clip01(t: torch.Tensor, report: MaterialReport, name: str, path: Path) -> torch.Tensor:
    lo, hi = float(t.min()), float(t.max())
    if lo < 0 or hi > 1:
        report.warn(f"{path.name}: {name} values in [{lo:.3g}, {hi:.3g}] clipped to [0, 1]")
        t = t.clamp(0, 1)
    return t


def _colour_map(
    cand: _Candidate, name: str, sidecar: dict, report: MaterialReport
) -> tuple[torch.Tensor, MapSource]:
    arr, info = _read(cand.path)
    cs = _colorspace(sidecar, cand.path, "srgb", info)
    note = ""
    if info.had_alpha:
        report.warn(f"{cand.path.name}: alpha channel dropped from the {name} map")
        note = "alpha dropped"
    if info.had_icc:
        note = ", ".join(x for x in (note, "ICC ignored (read as sRGB)") if x)
    t = _to_tensor(arr)
    channels = "RGB"
    if t.shape[1] == 1:
        t = t.expand(1, 3, -1, -1)
        channels = "gray"
    t = srgb_to_linear(t) if cs == "sRGB" else _clip01(t, report, name, cand.path)
    src = MapSource.of_file(name, cand.path, channels, cs, info, note)
    return t.contiguous(), src


def _normal_map(
    cand: _Candidate,
    sidecar: dict,
    report: MaterialReport,
    fit: _Fit,
    normal_convention: str = "auto",
) -> tuple[torch.Tensor, MapSource]:
    arr, info = _read(cand.path)
    if arr.shape[2] != 3:
        raise SwatchError(
            "normal map has a single channel (is it a height or bump map?)",
            path=cand.path,
            fix="use the RGB normal map, or rename this file",
        )
    stated, stated_by = {"normal_gl": "gl", "normal_dx": "dx"}.get(cand.role), "file name"
    convention = str(sidecar.get("normal_convention", "")).lower()
    if stated is None and convention in ("directx", "dx", "opengl", "gl"):
        stated, stated_by = ("dx" if convention in ("directx", "dx") else "gl"), SIDECAR
    encoded = _to_tensor(arr)
    choice = choose_convention(
        encoded, cand.path.name, requested=normal_convention, stated=stated, stated_by=stated_by
    )
    for w in choice.warnings:
        report.warn(w)
    src = normal_source(cand.path, info, choice, _data_note(info, report, "normal"))
    # Averaging the stored (n+1)/2 is averaging the vectors; decoding renormalises afterwards.
    return decode_normals(fit(encoded, src), choice.directx, cand.path.name, report), src


# role -> (roughness channel, metalness channel, roughness = 1 - channel, report label)
_PACKED = {
    "arm": (1, 2, False, "ARM/ORM"),
    "metal_rough": (1, 2, False, "glTF metallicRoughness"),
    "metal_smooth": (3, 0, True, "Unity MetallicSmoothness"),
    "hdrp_mask": (3, 0, True, "HDRP mask"),
}


def _packed(cand: _Candidate, report: MaterialReport) -> tuple[np.ndarray, ImageInfo]:
    arr, info = _read(cand.path)
    if arr.shape[2] != 3:
        raise SwatchError(
            "packed metal-rough map must be RGB (G = roughness, B = metal)",
            path=cand.path,
            fix="export it as RGB",
        )
    if cand.role in ("metal_smooth", "hdrp_mask"):
        if not info.had_alpha:
            raise SwatchError(
                f"a {_PACKED[cand.role][3]} map holds smoothness in its alpha channel, and this file "
                "has none",
                path=cand.path,
                fix="export it as RGBA, or add a roughness map",
            )
        from swatch.export.textures import read_texture  # keeps alpha, 8/16-bit exact

        alpha = read_texture(cand.path)[0, -1].numpy()
        if alpha.shape != arr.shape[:2]:  # an EXIF-rotated file: alpha as displayed
            raise SwatchError(
                "alpha channel and colour channels differ in size",
                path=cand.path,
                fix="re-export the file without an orientation tag",
            )
        arr = np.concatenate([arr, alpha[..., None]], axis=2)
    return arr, info


@dataclass
class _Fit:
    """Bring every map to the output size: warn when a file's size differs from the colour map's.

    Each map is resampled once, straight from its own size to the output size, right after it
    is decoded to linear values, so big sources cost one pass at full resolution and the
    conversions run at the output size (as texture mip-mapping does).
    """

    ref: tuple[int, int]  # the colour map's (height, width)
    target: tuple[int, int]  # the output's (height, width)
    report: MaterialReport

    def __call__(self, t: torch.Tensor, src: MapSource) -> torch.Tensor:
        h, w = self.ref
        if tuple(t.shape[-2:]) != (h, w):
            self.report.warn(
                f"{src.file.name if src.file else src.name}: {src.name} is "
                f"{t.shape[-1]}x{t.shape[-2]}, resampled to the colour map's {w}x{h}"
            )
        return resample(t, *self.target).contiguous()


_Roles = dict[str, list[_Candidate]]


@dataclass
class _PackedMap:
    """The packed metal-rough file, and its pixels when a map is read from it."""

    cand: _Candidate | None = None
    arr: np.ndarray | None = None
    info: ImageInfo | None = None

    @property
    def read(self) -> bool:
        return self.arr is not None and self.info is not None


def _pick_colour(
    folder: Path, roles: _Roles, report: MaterialReport
) -> tuple[_Candidate, _Candidate | None]:
    """The colour map and the specular map (None: metal-rough); sets ``report.model``."""
    get = roles.get
    spec = _one(folder, "specular", get("specular", []))
    diffuse_named, base_named = get("diffuse", []), get("basecolor", [])
    if spec is not None:
        report.model = "diffuse-specular"
        if diffuse_named:
            colour = _one(folder, "diffuse", diffuse_named)
            if base_named:
                report.choose(
                    f"specular map present: using {colour.path.name} as diffuse, base colour ignored"
                )
                _ignore(report, base_named, "base colour not used: diffuse + specular present")
        else:
            colour = _one(folder, "diffuse", base_named)
        _ignore(report, get("metallic", []), "metalness not used: diffuse + specular present")
    else:
        colour = _one(folder, "colour", diffuse_named + base_named)
    if colour is None:
        images = [n for n, r in report.ignored if r != "not an image"]
        seen = f" (found: {', '.join(images[:6])})" if images else " (no image files found)"
        raise SwatchError(
            f"no colour map{seen}",
            path=folder,
            fix=f"add a colour map named like {_EXPECTED}",
        )
    return colour, spec


def _pick_normal(
    folder: Path,
    roles: _Roles,
    sidecar: dict,
    report: MaterialReport,
    fit: _Fit,
    normal_convention: str,
) -> tuple[torch.Tensor, MapSource]:
    """The normal map (an OpenGL one before a DirectX one), or flat normals."""
    gl_like = roles.get("normal_gl", []) + roles.get("normal", [])
    dx = roles.get("normal_dx", [])
    if gl_like and dx:
        report.choose(f"both OpenGL and DirectX normal maps: using {gl_like[0].path.name}")
        _ignore(report, dx, "DirectX normal map not used: an OpenGL one is present")
        dx = []
    ncand = _one(folder, "normal", gl_like) or _one(folder, "normal", dx)
    if ncand is not None:
        return _normal_map(ncand, sidecar, report, fit, normal_convention)
    report.warn("no normal map: using a flat normal")
    return Svbrdf.constant(1, *fit.target).normal, MapSource(
        "normal", None, "-", "-", note="flat (0, 0, 1)"
    )


def _pick_packed(folder: Path, roles: _Roles, report: MaterialReport) -> _PackedMap:
    """The packed metal-rough map, read only when an explicit map is missing."""
    get = roles.get
    packed_cands = (
        get("arm", []) + get("metal_rough", []) + get("metal_smooth", []) + get("hdrp_mask", [])
    )
    packed = _PackedMap(_one(folder, "packed metal-rough", packed_cands))
    if packed.cand is None:
        return packed
    needs_rough = not get("roughness", []) and not get("gloss", [])
    needs_metal = report.model == "metal-rough" and not get("metallic", [])
    if needs_rough or needs_metal:
        packed.arr, packed.info = _packed(packed.cand, report)
        if packed.cand.family in ("glTF", "Unity", "Unity HDRP") and report.layout == "generic":
            report.layout = packed.cand.family
    else:
        report.choose(f"explicit maps used; packed {packed.cand.path.name} ignored")
        report.ignored.append((packed.cand.path.name, "packed map not used: explicit maps present"))
    return packed


def _roughness_file(
    rcand: _Candidate, sidecar: dict, report: MaterialReport, packed: _PackedMap
) -> tuple[torch.Tensor, MapSource]:
    arr, info = _read(rcand.path)
    r_arr, channels, warning = roughness_channel(arr)
    if warning:
        report.warn(f"{rcand.path.name}: {warning}")
    rough = _to_tensor(r_arr)
    rough_cs = _colorspace(sidecar, rcand.path, "linear", info)
    if rough_cs == "sRGB":
        rough = srgb_to_linear(rough)
    rough = _clip01(rough, report, "roughness", rcand.path)
    note = _data_note(info, report, "roughness")
    rsrc = MapSource.of_file("roughness", rcand.path, channels, rough_cs, info, note)
    if packed.arr is not None:
        report.choose(f"roughness from {rcand.path.name}; G of {packed.cand.path.name} ignored")
    return rough, rsrc


def _roughness_gloss(gcand: _Candidate, report: MaterialReport) -> tuple[torch.Tensor, MapSource]:
    arr, info = _read(gcand.path)
    g_arr, channels = _gray(arr)
    rough = 1 - _clip01(_to_tensor(g_arr), report, "gloss", gcand.path)
    rsrc = MapSource.of_file(
        "roughness", gcand.path, f"1 − {channels}", "linear", info, "from glossiness"
    )
    return rough, rsrc


def _roughness_packed(packed: _PackedMap) -> tuple[torch.Tensor, MapSource]:
    cand, info = packed.cand, packed.info
    r_ch, _, invert, role = _PACKED[cand.role]
    rough = _to_tensor(packed.arr[..., r_ch : r_ch + 1])
    rough = 1 - rough if invert else rough
    channel = f"1 − {'RGBA'[r_ch]}" if invert else "RGBA"[r_ch]
    if invert:
        note = f"{role}: smoothness = 1 − roughness"
    else:
        note = f"{role}: R = {'AO' if cand.role == 'arm' else 'unused'} ignored"
    rsrc = MapSource.of_file("roughness", cand.path, channel, "linear", info, note)
    return rough, rsrc


def _pick_roughness(
    folder: Path,
    roles: _Roles,
    sidecar: dict,
    report: MaterialReport,
    fit: _Fit,
    packed: _PackedMap,
) -> tuple[torch.Tensor, MapSource]:
    """Roughness from its own map, else from gloss, else from the packed map, else constant."""
    rough_cands, gloss_cands = roles.get("roughness", []), roles.get("gloss", [])
    rcand = _one(folder, "roughness", rough_cands)
    gcand = _one(folder, "gloss", gloss_cands) if rcand is None else None
    if rcand is not None and gloss_cands:
        _ignore(report, gloss_cands, "gloss not used: a roughness map is present")
    if rcand is not None:
        rough, rsrc = _roughness_file(rcand, sidecar, report, packed)
    elif gcand is not None:
        rough, rsrc = _roughness_gloss(gcand, report)
    elif packed.read:
        rough, rsrc = _roughness_packed(packed)
    else:
        rough = torch.full((1, 1, *fit.target), DEFAULT_ROUGHNESS)
        rsrc = MapSource("roughness", None, "-", "-", note=f"constant {DEFAULT_ROUGHNESS}")
        report.warn(f"no roughness map: using a constant {DEFAULT_ROUGHNESS}")
    if rsrc.file is not None:
        rough = fit(rough, rsrc)
    return rough, rsrc


def _metalness_file(
    mcand: _Candidate, report: MaterialReport, packed: _PackedMap
) -> tuple[torch.Tensor, MapSource]:
    arr, info = _read(mcand.path)
    m_arr, channels = _gray(arr)
    metal = _clip01(_to_tensor(m_arr), report, "metalness", mcand.path)
    note = _data_note(info, report, "metalness")
    msrc = MapSource.of_file("metallic", mcand.path, channels, "linear", info, note)
    if packed.arr is not None:
        report.choose(f"metalness from {mcand.path.name}; B of {packed.cand.path.name} ignored")
    return metal, msrc


def _pick_metalness(
    folder: Path, roles: _Roles, report: MaterialReport, fit: _Fit, packed: _PackedMap
) -> tuple[torch.Tensor, MapSource]:
    """Metalness from its own map, else from the packed map, else 0 (a dielectric)."""
    mcand = _one(folder, "metalness", roles.get("metallic", []))
    if mcand is not None:
        metal, msrc = _metalness_file(mcand, report, packed)
    elif packed.read:
        m_ch = _PACKED[packed.cand.role][1]
        metal = _to_tensor(packed.arr[..., m_ch : m_ch + 1])
        msrc = MapSource.of_file("metallic", packed.cand.path, "RGBA"[m_ch], "linear", packed.info)
    else:
        metal = torch.zeros(1, 1, *fit.target)
        msrc = MapSource("metallic", None, "-", "-", note="constant 0 (dielectric)")
        report.choose("no metalness map: metallic = 0 (dielectric)")
    if msrc.file is not None:
        metal = fit(metal, msrc)
    return metal, msrc


# ---------------------------------------------------------------------- public loaders
def load_material_with_report(
    path: str | os.PathLike, size: int | None = None, normal_convention: str = "auto"
) -> tuple[Svbrdf, MaterialReport]:
    """Read a material folder (ambientCG, Poly Haven, generic, glTF-packed or swatch layout).

    ``.glb``/``.gltf``/``.mtlx``/``.usd*``/``.zip`` files and ``swatch export`` folders are
    handed to :func:`swatch.readers.read_material`.

    Args:
        path: the folder holding the maps (or one of the files above).
        size: resample to this many pixels on the long side (aspect kept); None keeps the
            colour map's size.
        normal_convention: ``"auto"`` (file name, sidecar, else measured from the map),
            ``"gl"`` or ``"dx"`` to override.

    Returns:
        ``(svbrdf, report)``: a validated batch-1 float32 :class:`Svbrdf` and what was read.

    Raises:
        SwatchError: missing folder, no colour map, two candidate files for one map, unreadable
            image files, bad values.

    Example:
        >>> m, r = load_material_with_report("Bricks102_1K-JPG", size=256)  # doctest: +SKIP
        >>> r.map("normal").file.name  # doctest: +SKIP
        'Bricks102_1K-JPG_NormalGL.jpg'
    """
    token = _READ_SIZE.set(size)
    try:
        return _load_material_with_report(path, size, normal_convention)
    finally:
        _READ_SIZE.reset(token)


def _load_material_with_report(
    path: str | os.PathLike, size: int | None, normal_convention: str
) -> tuple[Svbrdf, MaterialReport]:
    folder = Path(path)
    normal_convention = check_convention(normal_convention)
    if not folder.exists():
        raise SwatchError("no such material folder", path=folder, fix="check the path")
    from swatch import readers

    if readers.handles(folder):
        return readers.read_material(folder, size=size, normal_convention=normal_convention)
    if not folder.is_dir():
        raise SwatchError(
            "is a file, not a material folder",
            path=folder,
            fix="pass the folder that holds the maps (Deschaintre strip files are read as exemplars)",
        )
    sidecar = _read_sidecar(folder)
    report = MaterialReport(folder, layout="generic", model="metal-rough")
    roles = _scan(folder, report)

    colour, spec = _pick_colour(folder, roles, report)
    report.layout = "swatch" if sidecar.get("format") == FORMAT_NAME else colour.family
    colour_name = "diffuse" if report.model == "diffuse-specular" else "basecolor"
    colour_t, colour_src = _colour_map(colour, colour_name, sidecar, report)
    ref = (int(colour_t.shape[-2]), int(colour_t.shape[-1]))
    target = long_side_size(*ref, size) if size is not None else ref
    fit = _Fit(ref, target, report)
    colour_t = resample(colour_t, *target)
    report.maps.append(colour_src)

    normal, nsrc = _pick_normal(folder, roles, sidecar, report, fit, normal_convention)
    report.maps.append(nsrc)
    packed = _pick_packed(folder, roles, report)
    rough, rsrc = _pick_roughness(folder, roles, sidecar, report, fit, packed)
    if spec is not None:  # diffuse-specular
        spec_t, ssrc = _colour_map(spec, "specular", sidecar, report)
        specular = fit(spec_t, ssrc)
        diffuse = colour_t
        report.maps.extend([rsrc, ssrc])
    else:
        metal, msrc = _pick_metalness(folder, roles, report, fit, packed)
        diffuse, specular = metal_rough_to_diffuse_specular(colour_t, metal)
        report.maps.extend([rsrc, msrc])

    svbrdf = Svbrdf(
        normal.contiguous(), diffuse.contiguous(), rough.contiguous(), specular.contiguous()
    )
    svbrdf = svbrdf.map(lambda t: t.to(torch.float32).contiguous())
    svbrdf.validate(source=str(folder))
    report.size = (svbrdf.width, svbrdf.height)
    return svbrdf, report


def load_material(
    path: str | os.PathLike, size: int | None = None, normal_convention: str = "auto"
) -> Svbrdf:
    """Read a material folder into a validated batch-1 :class:`Svbrdf`.

    See :func:`load_material_with_report` (and the module docstring for the file-name rules).

    Example:
        >>> load_material("Bricks102_1K-JPG", size=256).normal.shape  # doctest: +SKIP
        torch.Size([1, 3, 128, 256])
    """
    return load_material_with_report(path, size=size, normal_convention=normal_convention)[0]


# ---------------------------------------------------------------------- Deschaintre strips
STRIP_MAPS = ("normal", "diffuse", "roughness", "specular")
_STRIP_2019_TILES = 14  # 10 renderings, then normal, diffuse, roughness, specular
# More inward-pointing normals than this in a strip's first tile means it is no normal map.
_STRIP_MAX_INWARD = 0.05


def strip_layout(width: int, height: int) -> tuple[str, int, int, int] | None:
    """``(layout, tile, rows, first map tile)`` for a strip image's size, or None.

    Example:
        >>> strip_layout(1024, 512)
        ('Deschaintre strip', 256, 2, 0)
        >>> strip_layout(3584, 256)
        ('Deschaintre 2019', 256, 1, 10)
    """
    if height > 0 and width == _STRIP_2019_TILES * height:
        return "Deschaintre 2019", height, 1, 10
    if width % 4 == 0 and width > 0:
        tile = width // 4
        if height % tile == 0 and height > 0:
            return "Deschaintre strip", tile, height // tile, 0
    return None


def load_strip_with_report(
    path: str | os.PathLike, size: int | None = None
) -> tuple[list[Svbrdf], MaterialReport]:
    """Read a Deschaintre strip: K rows of square tiles ``[normal | diffuse | roughness | specular]``.

    All values are linear (the authors' code reads value/255 with no decoding); normals are
    (n+1)/2 in the OpenGL frame; roughness is the mean of the tile's RGB.

    Args:
        path: the strip image (e.g. ``crane1_example.png``).
        size: resample each material to this many pixels on a side.

    Returns:
        ``(materials, report)``: K validated batch-1 materials.
    """
    path = Path(path)
    arr, info = read_image_with_info(path)
    h, w = arr.shape[:2]
    layout = strip_layout(w, h)
    if layout is None:
        raise SwatchError(
            f"is {w}x{h}, not a Deschaintre strip (K rows of four square tiles "
            "[normal | diffuse | roughness | specular]: width = 4 x tile, height = K x tile)",
            path=path,
            fix="pass a material folder or a strip of that shape",
        )
    name, tile, rows, first = layout
    if arr.shape[2] != 3:
        raise SwatchError("a strip must be an RGB image", path=path, fix="export it as RGB")
    report = MaterialReport(path, layout=name, model="diffuse-specular", count=rows)
    if info.had_alpha:
        report.warn("alpha channel dropped")
    if first:
        report.choose(f"the first {first} tiles are input renderings and are skipped")
    t = _to_tensor(arr)
    materials = []
    inward_max = 0.0
    for k in range(rows):
        tiles = [
            t[:, :, k * tile : (k + 1) * tile, (first + j) * tile : (first + j + 1) * tile]
            for j in range(4)
        ]
        normal, inward = normal_from_encoded(tiles[0])
        if inward > _STRIP_MAX_INWARD:
            # A photo of the right shape would otherwise be "read" as nonsense materials.
            raise SwatchError(
                f"tile 1 of row {k + 1} does not look like a normal map ({inward:.0%} of its "
                "normals point into the surface); is this a photo rather than a Deschaintre strip?",
                path=path,
                fix="pass a material folder, or a strip of rows [normal | diffuse | roughness | specular]",
            )
        inward_max = max(inward_max, inward)
        m = Svbrdf(normal, tiles[1].clone(), tiles[2].mean(1, keepdim=True), tiles[3].clone())
        if size is not None:
            m = m.resize(*long_side_size(tile, tile, size))
        materials.append(m.map(lambda x: x.contiguous()).validate(source=f"{path} (row {k + 1})"))
    if inward_max > _BACKFACING_WARN:
        report.warn(
            f"up to {inward_max:.1%} of a tile's normals point into the surface; folded onto it"
        )
    for j, mname in enumerate(STRIP_MAPS):
        report.maps.append(
            MapSource(
                mname,
                path,
                "mean of RGB" if mname == "roughness" else "RGB",
                "linear",
                (tile, tile),
                info.bits,
                "OpenGL" if mname == "normal" else None,
                note=f"tile column {first + j + 1} of each row",
            )
        )
    report.size = (materials[0].width, materials[0].height)
    return materials, report


def load_strip(path: str | os.PathLike, size: int | None = None) -> list[Svbrdf]:
    """Read a Deschaintre strip into K materials; see :func:`load_strip_with_report`."""
    return load_strip_with_report(path, size=size)[0]


def load_exemplars_with_report(
    path: str | os.PathLike, size: int | None = None, normal_convention: str = "auto"
) -> tuple[list[Svbrdf], MaterialReport]:
    """A material (folder, document or archive: → one material) or a strip file (→ K).

    ``normal_convention`` (``"auto"``, ``"gl"``, ``"dx"``) applies to materials; a strip's
    normals are OpenGL by its format.
    """
    from swatch import readers

    p = Path(path)
    normal_convention = check_convention(normal_convention)
    if not p.exists():
        raise SwatchError("no such exemplar folder or file", path=p, fix="check the path")
    if p.is_dir() or readers.handles(p):
        m, report = load_material_with_report(p, size=size, normal_convention=normal_convention)
        return [m], report
    return load_strip_with_report(p, size=size)


def load_exemplars(
    path: str | os.PathLike, size: int | None = None, normal_convention: str = "auto"
) -> list[Svbrdf]:
    """A material (folder, document, archive: → one) or a Deschaintre strip file (→ K).

    Example:
        >>> len(load_exemplars("crane1_example.png"))  # doctest: +SKIP
        2
    """
    return load_exemplars_with_report(path, size=size, normal_convention=normal_convention)[0]


# ---------------------------------------------------------------------- writing
def _sidecar_json(svbrdf: Svbrdf | tuple[int, int], bits: int, metadata: dict | None) -> dict:
    height, width = svbrdf if isinstance(svbrdf, tuple) else (svbrdf.height, svbrdf.width)
    files = {
        "normal.png": {
            "map": "normal",
            "colorspace": "linear",
            "encoding": "(n+1)/2",
            "convention": "opengl",
        },
        "diffuse.png": {"map": "diffuse", "colorspace": "srgb"},
        "specular.png": {"map": "specular", "colorspace": "srgb"},
        "roughness.png": {
            "map": "roughness",
            "colorspace": "linear",
            "meaning": "perceptual r, GGX alpha = r^2",
        },
        "basecolor.png": {
            "map": "basecolor",
            "colorspace": "srgb",
            "derived": "diffuse_specular_to_metal_rough",
        },
        "metallic.png": {
            "map": "metallic",
            "colorspace": "linear",
            "derived": "diffuse_specular_to_metal_rough",
        },
    }
    return {
        "format": FORMAT_NAME,
        "format_version": FORMAT_VERSION,
        "width": width,
        "height": height,
        "bits": bits,
        "normal_convention": "opengl",
        "model": "diffuse-specular: f_d = rho_d (1 - rho_s) / pi, Cook-Torrance GGX specular",
        "files": files,
        "metadata": dict(metadata or {}),
    }


def save_material(
    svbrdf: Svbrdf,
    path: str | os.PathLike,
    force: bool = False,
    bits: int = 8,
    metadata: dict | None = None,
) -> Path:
    """Write a material in the swatch layout, atomically.

    Files: ``normal.png`` ((n+1)/2, OpenGL), ``diffuse.png`` and ``specular.png`` (sRGB),
    ``roughness.png`` (linear gray), ``basecolor.png`` (sRGB) and ``metallic.png`` (linear gray)
    from :func:`swatch.maps.diffuse_specular_to_metal_rough`, and ``material.json``.
    Everything is written into a temporary folder beside ``path`` and renamed into place; with
    ``force`` an existing folder is moved aside, replaced, then deleted.

    Args:
        svbrdf: a batch-1 material.
        path: the output folder.
        force: replace an existing folder.
        bits: 8 or 16 bits per channel.
        metadata: JSON-serialisable provenance (command, seed, weights hash ...) stored under
            ``"metadata"`` in ``material.json``.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Example:
        >>> save_material(Svbrdf.constant(1, 8, 8), "out_material")  # doctest: +SKIP
    """
    path = Path(path)
    if not isinstance(svbrdf, Svbrdf):
        raise SwatchError(f"save_material needs an Svbrdf, got {type(svbrdf).__name__}")
    if svbrdf.batch != 1:
        raise SwatchError(
            f"save_material writes one material, got a batch of {svbrdf.batch}",
            path=path,
            fix="save each one with svbrdf.index(i)",
        )
    if metadata is not None and not isinstance(metadata, dict):
        raise SwatchError(f"metadata must be a dict, got {type(metadata).__name__}", path=path)
    image_format(path / "normal.png", bits)  # checks bits
    check_output_path(path, force, what="folder", replaces=SIDECAR)
    sv = svbrdf.detach().to("cpu", torch.float32).validate(source=str(path))
    sidecar = json.dumps(_sidecar_json(sv, bits, metadata), indent=2, default=str)
    images = _map_images(sv)
    with staged_folder(path, force, what="the material") as tmp:
        tmp.mkdir()

        def write(name: str) -> None:
            with open(tmp / name, "wb") as fh:
                encode_image(images[name], fh, "PNG", bits)

        with _map_encoders() as pool:
            _all_done(pool, [functools.partial(write, name) for name in images])
        (tmp / SIDECAR).write_text(sidecar + "\n", encoding="utf-8")
    logger.info("wrote %s (%dx%d, %d-bit)", path, sv.width, sv.height, bits)
    return path


def _map_encoders() -> ThreadPoolExecutor:
    """Threads that encode the six maps side by side, as many as torch may use.

    zlib and Pillow's PNG encoder release the GIL, so on 2 cores a 2048² material is written
    1.6× faster than one map after another (docs/benchmarks.md).
    """
    return ThreadPoolExecutor(max(1, min(len(_MAP_CHANNELS), torch.get_num_threads())))


def _all_done(pool: ThreadPoolExecutor, calls: list[Callable[[], None]]) -> None:
    """Run ``calls`` on ``pool`` and wait for them; the first failure (or Ctrl-C) stops the rest.

    Each call first checks a shared stop flag, and a failing call sets it before its thread
    can take the next one: so once one write fails, no further write begins — however late
    the waiting thread learns of it (on a loaded machine that can be after every queued job has
    started). A Ctrl-C in the waiting thread sets the flag and cancels what has not started.
    Calls already running finish (the pool's exit waits for them); then the error is re-raised.
    """
    stop = threading.Event()

    def guarded(call: Callable[[], None]) -> None:
        if stop.is_set():
            return
        try:
            call()
        except BaseException:
            stop.set()
            raise

    jobs = [pool.submit(guarded, call) for call in calls]
    try:
        wait(jobs, return_when=FIRST_EXCEPTION)
        for job in jobs:
            if job.done() and job.exception() is not None:
                raise job.exception()
        for job in jobs:
            job.result()
    except BaseException:
        stop.set()
        for job in jobs:
            job.cancel()
        raise


def _write_levels(writer, image: torch.Tensor, bits: int) -> None:
    from swatch.images import image_levels

    writer.write(image_levels(image, bits))


def _map_images(sv: Svbrdf) -> dict[str, torch.Tensor]:
    """The six stored images ``[C, H, W]`` (encoded, in [0, 1]) of a batch-1 material."""
    base, metal = diffuse_specular_to_metal_rough(sv.diffuse, sv.specular)
    return {
        "normal.png": encode_normal(sv.normal)[0],
        "diffuse.png": linear_to_srgb(sv.diffuse)[0],
        "specular.png": linear_to_srgb(sv.specular)[0],
        "roughness.png": sv.roughness[0],
        "basecolor.png": linear_to_srgb(base)[0],
        "metallic.png": metal[0],
    }


# A streamed material keeps a box-downsampled copy of at most this many pixels on a side, for
# previews and renders.
STREAM_PREVIEW_SIDE = 1024
_MAP_CHANNELS = {"normal.png": 3, "diffuse.png": 3, "specular.png": 3, "roughness.png": 1}
_MAP_CHANNELS |= {"basecolor.png": 3, "metallic.png": 1}


def save_material_rows(
    rows: Iterator[tuple[int, np.ndarray]],
    path: str | os.PathLike,
    height: int,
    width: int,
    force: bool = False,
    bits: int = 8,
    metadata: dict | Callable[[], dict] | None = None,
    preview_side: int = STREAM_PREVIEW_SIDE,
) -> Svbrdf:
    """Write a material that arrives in row strips (:func:`swatch.tiling.blend_rows`), atomically.

    The same files as :func:`save_material` (maps decode to the same levels), written strip by
    strip through :class:`swatch.images.PngStripWriter`, so memory is one strip of each map
    whatever the size: a 16k² material never exists whole, in memory or on disk as floats.

    Args:
        rows: ``(y0, block)`` pairs, top to bottom without gaps; ``block`` is a float32
            ``[10, h, width]`` array (normal, diffuse, roughness, specular).
        path: the output folder.
        height: the material's height.
        width: the material's width.
        force: replace an existing folder.
        bits: 8 or 16 bits per channel.
        metadata: provenance for ``material.json``, or a function giving it once every row is
            written (so it can hold the inference time).
        preview_side: the long side of the returned copy.

    Returns:
        A box-downsampled copy of the material (long side at most ``preview_side``) for
        previews.
    """
    from swatch.images import PngStripWriter
    from swatch.tiling import BoxDownsampler

    path = Path(path)
    image_format(path / "normal.png", bits)  # checks bits
    check_output_path(path, force, what="folder", replaces=SIDECAR)
    factor = max(1, -(-max(height, width) // preview_side))
    small = BoxDownsampler(10, height, width, factor)
    with staged_folder(path, force, what="the material") as tmp:
        tmp.mkdir()
        with contextlib.ExitStack() as stack:
            pool = stack.enter_context(_map_encoders())
            writers = {
                name: PngStripWriter(
                    stack.enter_context(open(tmp / name, "wb")), width, height, c, bits
                )
                for name, c in _MAP_CHANNELS.items()
            }
            expected = 0
            for y0, block in rows:
                if y0 != expected or block.shape[0] != 10 or block.shape[2] != width:
                    raise ValueError(
                        f"rows must come top to bottom as [10, h, {width}] blocks; got rows from "
                        f"{y0} (expected {expected}), shape {list(block.shape)}"
                    )
                t = torch.from_numpy(block).unsqueeze(0)
                sv = Svbrdf(t[:, 0:3], t[:, 3:6], t[:, 6:7], t[:, 7:10])
                sv.validate(source=str(path))
                # Each writer appends to its own file, so the six may run side by side.
                _all_done(
                    pool,
                    [
                        functools.partial(_write_levels, writers[name], img, bits)
                        for name, img in _map_images(sv).items()
                    ],
                )
                small.add(y0, block)
                expected = y0 + block.shape[1]
            for w in writers.values():
                w.close()
        meta = metadata() if callable(metadata) else metadata
        sidecar = json.dumps(_sidecar_json((height, width), bits, meta), indent=2, default=str)
        (tmp / SIDECAR).write_text(sidecar + "\n", encoding="utf-8")
    logger.info("wrote %s (%dx%d, %d-bit, streamed)", path, width, height, bits)
    t = torch.from_numpy(small.result()).unsqueeze(0)
    out = Svbrdf(t[:, 0:3], t[:, 3:6], t[:, 6:7], t[:, 7:10])
    out.normal = F.normalize(out.normal, dim=1)
    return out
