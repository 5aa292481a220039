"""The plain-folder reader: vendor PBR layouts and the swatch layout, by file-name rules.

Which file is which map is decided by :func:`swatch.readers.names.classify` (the table is in
:mod:`swatch.readers.names`).

**Normal convention.** A file name with a GL/DX token, a ``material.json`` sidecar, or the
loaders' ``normal_convention="gl"|"dx"`` decides. Otherwise the map itself does:
:mod:`swatch.convention` measures how curl-free its slope field is read each way and reports
the score; weak evidence falls back to OpenGL with a warning, and a name contradicted by strong
evidence is warned about.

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
"""

from __future__ import annotations

import contextvars
import json
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from swatch.color import srgb_to_linear
from swatch.convention import choose_convention
from swatch.errors import SwatchError
from swatch.images.decode import IMAGE_SUFFIXES, ImageInfo, read_image_with_info
from swatch.maps import Svbrdf, metal_rough_to_diffuse_specular, resample
from swatch.readers.decode import Fit, decode_normals, to_tensor, with_alpha
from swatch.readers.names import FORMAT_NAME, FORMAT_VERSION, SIDECAR, classify
from swatch.readers.report import MapSource, MaterialReport

logger = logging.getLogger(__name__)

DEFAULT_ROUGHNESS = 0.5
# A channel counts as constant when its standard deviation is below two 8-bit levels.
_CONSTANT_STD = 2.0 / 255.0
_EXPECTED = (
    "albedo/basecolor/diffuse.*, *_Color.* (ambientCG), *_diff_*/*_col_* (Poly Haven) "
    "or *_baseColor.* (glTF)"
)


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


def _read_map(path: Path) -> tuple[np.ndarray, ImageInfo]:
    size = _READ_SIZE.get()
    if size is None:
        return read_image_with_info(path)
    from swatch.images.decode import read_samples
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


def _read_rgb(cand: _Candidate, problem: str, fix: str) -> tuple[np.ndarray, ImageInfo]:
    """A map that must be RGB; ``problem`` and ``fix`` make the error when it is not."""
    arr, info = _read_map(cand.path)
    if arr.shape[2] != 3:
        raise SwatchError(problem, path=cand.path, fix=fix)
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
    arr, info = _read_map(cand.path)
    cs = _colorspace(sidecar, cand.path, "srgb", info)
    note = ""
    if info.had_alpha:
        report.warn(f"{cand.path.name}: alpha channel dropped from the {name} map")
        note = "alpha dropped"
    if info.had_icc:
        note = ", ".join(x for x in (note, "ICC ignored (read as sRGB)") if x)
    t = to_tensor(arr)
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
    fit: Fit,
    normal_convention: str = "auto",
) -> tuple[torch.Tensor, MapSource]:
    arr, info = _read_rgb(
        cand,
        "normal map has a single channel (is it a height or bump map?)",
        "use the RGB normal map, or rename this file",
    )
    stated, stated_by = {"normal_gl": "gl", "normal_dx": "dx"}.get(cand.role), "file name"
    convention = str(sidecar.get("normal_convention", "")).lower()
    if stated is None and convention in ("directx", "dx", "opengl", "gl"):
        stated, stated_by = ("dx" if convention in ("directx", "dx") else "gl"), SIDECAR
    encoded = to_tensor(arr)
    choice = choose_convention(
        encoded, cand.path.name, requested=normal_convention, stated=stated, stated_by=stated_by
    )
    for w in choice.warnings:
        report.warn(w)
    src = MapSource.of_normal(cand.path, info, choice, _data_note(info, report, "normal"))
    # Averaging the stored (n+1)/2 is averaging the vectors; decoding renormalises afterwards.
    return decode_normals(
        fit(encoded, src.file.name, "normal"), choice.directx, cand.path.name, report
    ), src


# role -> (roughness channel, metalness channel, roughness = 1 - channel, report label)
_PACKED = {
    "arm": (1, 2, False, "ARM/ORM"),
    "metal_rough": (1, 2, False, "glTF metallicRoughness"),
    "metal_smooth": (3, 0, True, "Unity MetallicSmoothness"),
    "hdrp_mask": (3, 0, True, "HDRP mask"),
}


def _packed(cand: _Candidate, report: MaterialReport) -> tuple[np.ndarray, ImageInfo]:
    arr, info = _read_rgb(
        cand, "packed metal-rough map must be RGB (G = roughness, B = metal)", "export it as RGB"
    )
    if cand.role in ("metal_smooth", "hdrp_mask"):
        if not info.had_alpha:
            raise SwatchError(
                f"a {_PACKED[cand.role][3]} map holds smoothness in its alpha channel, and this file "
                "has none",
                path=cand.path,
                fix="export it as RGBA, or add a roughness map",
            )
        arr = with_alpha(arr, cand.path)
    return arr, info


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
    fit: Fit,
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
    arr, info = _read_map(rcand.path)
    r_arr, channels, warning = roughness_channel(arr)
    if warning:
        report.warn(f"{rcand.path.name}: {warning}")
    rough = to_tensor(r_arr)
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
    arr, info = _read_map(gcand.path)
    g_arr, channels = _gray(arr)
    rough = 1 - _clip01(to_tensor(g_arr), report, "gloss", gcand.path)
    rsrc = MapSource.of_file(
        "roughness", gcand.path, f"1 − {channels}", "linear", info, "from glossiness"
    )
    return rough, rsrc


def _roughness_packed(packed: _PackedMap) -> tuple[torch.Tensor, MapSource]:
    cand, info = packed.cand, packed.info
    r_ch, _, invert, role = _PACKED[cand.role]
    rough = to_tensor(packed.arr[..., r_ch : r_ch + 1])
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
    fit: Fit,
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
        rough = fit(rough, rsrc.file.name, "roughness")
    return rough, rsrc


def _metalness_file(
    mcand: _Candidate, report: MaterialReport, packed: _PackedMap
) -> tuple[torch.Tensor, MapSource]:
    arr, info = _read_map(mcand.path)
    m_arr, channels = _gray(arr)
    metal = _clip01(to_tensor(m_arr), report, "metalness", mcand.path)
    note = _data_note(info, report, "metalness")
    msrc = MapSource.of_file("metallic", mcand.path, channels, "linear", info, note)
    if packed.arr is not None:
        report.choose(f"metalness from {mcand.path.name}; B of {packed.cand.path.name} ignored")
    return metal, msrc


def _pick_metalness(
    folder: Path, roles: _Roles, report: MaterialReport, fit: Fit, packed: _PackedMap
) -> tuple[torch.Tensor, MapSource]:
    """Metalness from its own map, else from the packed map, else 0 (a dielectric)."""
    mcand = _one(folder, "metalness", roles.get("metallic", []))
    if mcand is not None:
        metal, msrc = _metalness_file(mcand, report, packed)
    elif packed.read:
        m_ch = _PACKED[packed.cand.role][1]
        metal = to_tensor(packed.arr[..., m_ch : m_ch + 1])
        msrc = MapSource.of_file("metallic", packed.cand.path, "RGBA"[m_ch], "linear", packed.info)
    else:
        metal = torch.zeros(1, 1, *fit.target)
        msrc = MapSource("metallic", None, "-", "-", note="constant 0 (dielectric)")
        report.choose("no metalness map: metallic = 0 (dielectric)")
    if msrc.file is not None:
        metal = fit(metal, msrc.file.name, "metallic")
    return metal, msrc


# ---------------------------------------------------------------------- the reader
def read(folder: Path, size: int | None, normal_convention: str) -> tuple[Svbrdf, MaterialReport]:
    """Read a plain folder of maps (ambientCG, Poly Haven, generic, glTF-packed or swatch layout).

    Args:
        folder: the folder holding the maps.
        size: resample to this many pixels on the long side (aspect kept); None keeps the
            colour map's size.
        normal_convention: ``"auto"``, ``"gl"`` or ``"dx"`` (checked by the caller).

    Returns:
        ``(svbrdf, report)``: a validated batch-1 float32 :class:`Svbrdf` and what was read.

    Raises:
        SwatchError: no colour map, two candidate files for one map, unreadable image files,
            bad values.
    """
    token = _READ_SIZE.set(size)
    try:
        return _read(folder, size, normal_convention)
    finally:
        _READ_SIZE.reset(token)


def _read(folder: Path, size: int | None, normal_convention: str) -> tuple[Svbrdf, MaterialReport]:
    sidecar = _read_sidecar(folder)
    report = MaterialReport(folder, layout="generic", model="metal-rough")
    roles = _scan(folder, report)

    colour, spec = _pick_colour(folder, roles, report)
    report.layout = "swatch" if sidecar.get("format") == FORMAT_NAME else colour.family
    colour_name = "diffuse" if report.model == "diffuse-specular" else "basecolor"
    colour_t, colour_src = _colour_map(colour, colour_name, sidecar, report)
    fit = Fit.to_size((int(colour_t.shape[-2]), int(colour_t.shape[-1])), size, report)
    colour_t = resample(colour_t, *fit.target)
    report.maps.append(colour_src)

    normal, nsrc = _pick_normal(folder, roles, sidecar, report, fit, normal_convention)
    report.maps.append(nsrc)
    packed = _pick_packed(folder, roles, report)
    rough, rsrc = _pick_roughness(folder, roles, sidecar, report, fit, packed)
    if spec is not None:  # diffuse-specular
        spec_t, ssrc = _colour_map(spec, "specular", sidecar, report)
        specular = fit(spec_t, ssrc.file.name, "specular")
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
