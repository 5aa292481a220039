"""From "which texture feeds which input" to an :class:`~swatch.maps.Svbrdf` and its report.

Every document reader (glTF, MaterialX, USD, ``swatch export`` folders) describes a material
as a :class:`MaterialDesc`: for each input of the shading model, a texture channel (with its
colour space, scale and bias) and/or a constant factor, as the document states them. This
module turns that into the maps, exactly like a renderer of that document would read them:

* value = decode(texture channel) · scale + bias, then · factor; a constant where there is no
  texture. Colour textures are sRGB-decoded first (factors are linear, as in glTF).
* metal-rough: diffuse = base·(1 − m), specular = F0·(1 − m) + base·m with F0 the dielectric
  reflectance (0.04 unless the document gives a specular input or an IOR).
* diffuse-specular (USD's specular workflow, glTF's spec-gloss, swatch's own model): used as is.
* normals: decoded (n+1)/2, green flipped for DirectX; which convention is decided by
  :func:`swatch.convention.choose_convention` (the document's statement, checked
  against the map).

All maps are resampled to the colour texture's size (with a warning where a texture differs),
then to ``size`` on the long side.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from swatch.color import srgb_to_linear
from swatch.convention import choose_convention
from swatch.errors import SwatchError
from swatch.images.decode import ImageInfo, read_image_with_info
from swatch.maps import DIELECTRIC_F0, Svbrdf
from swatch.readers.decode import Fit, decode_normals, with_alpha
from swatch.readers.report import MapSource, MaterialReport

# Side of the maps of a material that has no texture at all (constants only).
CONSTANT_SIDE = 64
_CHANNELS = ("RGB", "R", "G", "B", "A", "gray")


@dataclass
class Texture:
    """One texture channel a document connects to an input.

    Attributes:
        path: a readable image file (possibly extracted into a temporary folder).
        label: how the report names it (the name in the document or archive).
        channel: ``RGB``, ``R``, ``G``, ``B``, ``A`` or ``gray`` (a gray file, or the mean
            of RGB).
        colorspace: ``sRGB`` (decoded to linear first) or ``linear``.
        scale: multiplies the decoded value (per channel or one number).
        bias: added after ``scale``.
        invert: use 1 − value (smoothness or gloss feeding roughness).
        shown: the file the report lists, where ``path`` is a temporary copy (an image
            embedded in a ``.glb``); ``path`` itself otherwise.
    """

    path: Path
    label: str
    channel: str = "RGB"
    colorspace: str = "linear"
    scale: tuple[float, ...] | float = 1.0
    bias: tuple[float, ...] | float = 0.0
    invert: bool = False
    shown: Path | None = None

    def as_normal_map(self) -> Texture:
        """Read as a normal map: all three channels, linear, stored (n + 1)/2 as they are (a
        document's scale and bias to [−1, 1] are that same decoding)."""
        self.channel, self.colorspace = "RGB", "linear"
        self.scale, self.bias = 1.0, 0.0
        return self

    def __post_init__(self) -> None:
        if self.channel not in _CHANNELS:
            raise ValueError(f"channel must be one of {_CHANNELS}, got {self.channel!r}")
        if self.colorspace not in ("sRGB", "linear"):
            raise ValueError(f"colorspace must be sRGB or linear, got {self.colorspace!r}")


@dataclass
class Slot:
    """An input of the shading model: a texture, a factor, or both (value = texture · factor).

    Attributes:
        texture: the texture, or None for a constant.
        factor: one value per channel (3 for colours, 1 for scalars).
        what: where the factor came from, for the report (e.g. ``roughnessFactor``).
    """

    texture: Texture | None
    factor: tuple[float, ...]
    what: str = ""


@dataclass
class MaterialDesc:
    """A material as a document describes it.

    Attributes:
        path: the document (or folder) read.
        layout: ``glTF``, ``MaterialX``, ``USD``, ``swatch export (unreal)`` ...
        model: ``metal-rough`` or ``diffuse-specular``.
        color: base colour (metal-rough) or diffuse albedo (diffuse-specular).
        roughness: perceptual roughness (α = r²).
        metallic: metalness (metal-rough only).
        specular: F0 (diffuse-specular), or the dielectric F0 (metal-rough; None means 0.04).
        normal: the normal texture (stored (n+1)/2), None for flat.
        normal_stated: ``gl``/``dx`` when the document says so, else None (measured).
        normal_stated_by: what says so (``glTF spec``, ``export.json`` ...).
        normal_scale: glTF's ``normalTexture.scale`` (scales n_x, n_y before renormalising).
        ignored, choices, warnings: report lines the reader collected.
    """

    path: Path
    layout: str
    model: str
    color: Slot
    roughness: Slot
    metallic: Slot | None = None
    specular: Slot | None = None
    normal: Texture | None = None
    normal_stated: str | None = None
    normal_stated_by: str = "document"
    normal_scale: float = 1.0
    ignored: list[tuple[str, str]] = field(default_factory=list)
    choices: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)


def _read_texture(tex: Texture) -> tuple[np.ndarray, ImageInfo]:
    """``H×W×C`` float32 stored values of a texture, alpha kept when it is asked for."""
    if not tex.path.is_file():
        raise SwatchError(
            f"texture {tex.label} is missing",
            path=tex.path,
            fix="keep the textures beside the document (extract or download the whole set)",
        )
    arr, info = read_image_with_info(tex.path)
    if tex.channel == "A":
        if not info.had_alpha:
            raise SwatchError(
                f"texture {tex.label} has no alpha channel, which the document reads",
                path=tex.path,
                fix="re-export it with its alpha channel",
            )
        arr = with_alpha(arr, tex.path)
    return arr, info


def _select(arr: np.ndarray, tex: Texture) -> tuple[torch.Tensor, str]:
    """The asked-for channel(s) as ``[1, C, H, W]`` and how the report describes them."""
    c = arr.shape[2]
    if tex.channel == "RGB":
        x = arr[..., :3] if c >= 3 else np.repeat(arr[..., :1], 3, axis=2)
        desc = "RGB" if c >= 3 else "gray"
    elif tex.channel == "gray":
        x = arr[..., :1] if c == 1 else arr[..., :3].mean(2, keepdims=True)
        desc = "gray" if c == 1 else "mean of RGB"
    elif tex.channel == "A":
        x, desc = arr[..., 3:4], "A"
    else:
        i = "RGB".index(tex.channel)
        # A gray file behind an .r/.g/.b read gives its one channel, as renderers do.
        x, desc = (arr[..., i : i + 1], tex.channel) if c >= 3 else (arr[..., :1], "gray")
    t = torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32)).permute(2, 0, 1)[None]
    return t.contiguous(), desc


def _vec(value: tuple[float, ...] | float, channels: int) -> torch.Tensor:
    v = torch.tensor(value if isinstance(value, tuple) else (value,), dtype=torch.float32)
    if v.numel() == 1:
        v = v.expand(channels)
    return v[:channels].reshape(1, channels, 1, 1)


class _Assembler:
    def __init__(self, desc: MaterialDesc, fit: Fit, report: MaterialReport) -> None:
        self.desc, self.fit, self.report = desc, fit, report
        self.target = fit.target

    def slot(self, name: str, slot: Slot, channels: int) -> tuple[torch.Tensor, MapSource]:
        tex = slot.texture
        factor = _vec(slot.factor, channels)
        if tex is None:
            value = factor.expand(1, channels, *self.target).clone()
            shown = ", ".join(f"{v:.3g}" for v in slot.factor[:channels])
            src = MapSource(name, None, "-", "-", note=f"constant {shown} ({slot.what})".strip())
            return value, src
        arr, info = _read_texture(tex)
        t, desc = _select(arr, tex)
        if tex.colorspace == "sRGB":
            t = srgb_to_linear(t)
        if channels == 3 and t.shape[1] == 1:
            t = t.expand(1, 3, -1, -1)
        elif channels == 1 and t.shape[1] == 3:
            t, desc = t.mean(1, keepdim=True), f"mean of {desc}"
        if tex.scale != 1.0 or tex.bias != 0.0:
            t = t * _vec(tex.scale, channels) + _vec(tex.bias, channels)
        if tex.invert:
            t, desc = 1 - t, f"1 − {desc}"
        notes = []
        if any(abs(f - 1) > 1e-9 for f in slot.factor[:channels]):
            t = t * factor
            shown = ", ".join(f"{v:.3g}" for v in slot.factor[:channels])
            notes.append(f"× {shown} ({slot.what})")
        lo, hi = float(t.min()), float(t.max())
        if lo < -1e-6 or hi > 1 + 1e-6:
            self.report.warn(
                f"{tex.label}: {name} values in [{lo:.3g}, {hi:.3g}] clipped to [0, 1]"
            )
        t = t.clamp(0, 1)
        if info.had_icc and tex.colorspace == "linear":
            notes.append("ICC ignored")
        src = MapSource.of_file(
            name, tex.shown or tex.path, desc, tex.colorspace, info, ", ".join(notes)
        )
        return self.fit(t.contiguous(), tex.label, name), src

    def normal(self, requested: str) -> tuple[torch.Tensor, MapSource]:
        tex = self.desc.normal
        if tex is None:
            self.report.choose("no normal texture: flat normals")
            flat = Svbrdf.constant(1, *self.target).normal
            return flat, MapSource("normal", None, "-", "-", note="flat (0, 0, 1)")
        arr, info = _read_texture(tex)
        if arr.shape[2] < 3:
            raise SwatchError(
                f"normal texture {tex.label} has a single channel (is it a height or bump map?)",
                path=tex.path,
                fix="connect the RGB normal map",
            )
        encoded = torch.from_numpy(np.ascontiguousarray(arr[..., :3])).permute(2, 0, 1)[None]
        choice = choose_convention(
            encoded,
            tex.label,
            requested=requested,
            stated=self.desc.normal_stated,
            stated_by=self.desc.normal_stated_by,
        )
        for w in choice.warnings:
            self.report.warn(w)
        note = ""
        if self.desc.normal_scale != 1.0:
            note = f"normal scale {self.desc.normal_scale:g}"
        src = MapSource.of_normal(tex.shown or tex.path, info, choice, note)
        enc = self.fit(encoded.float().contiguous(), tex.label, "normal")
        if self.desc.normal_scale != 1.0:
            s = self.desc.normal_scale
            enc = (enc * 2 - 1) * torch.tensor([s, s, 1.0]).view(1, 3, 1, 1)
            enc = (enc + 1) / 2
        return decode_normals(enc, choice.directx, tex.label, self.report), src


def _first_texture(desc: MaterialDesc) -> Texture | None:
    for slot in (desc.color, desc.roughness, desc.metallic, desc.specular):
        if slot is not None and slot.texture is not None:
            return slot.texture
    return desc.normal


def assemble(
    desc: MaterialDesc, size: int | None = None, normal_convention: str = "auto"
) -> tuple[Svbrdf, MaterialReport]:
    """Build the validated batch-1 material and its report from a document's description.

    Args:
        desc: what the document connects (see :class:`MaterialDesc`).
        size: resample to this many pixels on the long side; None keeps the colour map's size.
        normal_convention: ``auto``, ``gl`` or ``dx`` (see
            :func:`~swatch.convention.choose_convention`).
    """
    report = MaterialReport(desc.path, layout=desc.layout, model=desc.model)
    report.ignored.extend(desc.ignored)
    for c in desc.choices:
        report.choose(c)
    for w in desc.warnings:
        report.warn(w)
    ref_tex = desc.color.texture or _first_texture(desc)
    if ref_tex is not None:
        arr, _ = _read_texture(ref_tex)
        ref = (arr.shape[0], arr.shape[1])
    else:
        side = size or CONSTANT_SIDE
        ref = (side, side)
        report.choose(f"no textures: constant maps of {side}x{side} px")
    asm = _Assembler(desc, Fit.to_size(ref, size, report), report)
    colour_name = "diffuse" if desc.model == "diffuse-specular" else "basecolor"
    colour, csrc = asm.slot(colour_name, desc.color, 3)
    normal, nsrc = asm.normal(normal_convention)
    rough, rsrc = asm.slot("roughness", desc.roughness, 1)
    report.maps.extend([csrc, nsrc, rsrc])
    if desc.model == "diffuse-specular":
        if desc.specular is None:
            raise SwatchError("a diffuse-specular material needs a specular input", path=desc.path)
        specular, ssrc = asm.slot("specular", desc.specular, 3)
        diffuse = colour
        report.maps.append(ssrc)
    else:
        metal_slot = desc.metallic or Slot(None, (0.0,), "default")
        metal, msrc = asm.slot("metallic", metal_slot, 1)
        report.maps.append(msrc)
        if desc.specular is not None:
            f0, ssrc = asm.slot("specular", desc.specular, 3)
            ssrc.note = ", ".join(x for x in ("dielectric F0", ssrc.note) if x)
            report.maps.append(ssrc)
        else:
            f0 = torch.full_like(colour, DIELECTRIC_F0)
        diffuse = colour * (1 - metal)
        specular = f0 * (1 - metal) + colour * metal
    svbrdf = Svbrdf(normal.contiguous(), diffuse.contiguous(), rough.contiguous(), specular)
    svbrdf = svbrdf.map(lambda t: t.to(torch.float32).contiguous())
    svbrdf.validate(source=str(desc.path))
    report.size = (svbrdf.width, svbrdf.height)
    return svbrdf, report
