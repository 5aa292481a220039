"""The maps every export writes, computed once from an :class:`~swatch.maps.Svbrdf`.

Targets differ in which model they speak: glTF, Unreal, Unity and Blender want metal-rough
(base colour + metalness), USD's UsdPreviewSurface takes diffuse/specular directly, and
MaterialX's standard_surface can do either. :func:`prepare_maps` computes both, and measures how
well metal-rough reproduces the material (:attr:`ExportMaps.fit_error`) so a writer can add
glTF's ``KHR_materials_specular`` (or an IOR graph in MaterialX) where it does not.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import torch

from swatch.errors import SwatchError
from swatch.export.height import (
    ambient_occlusion,
    height_from_normals,
    is_periodic_height,
    make_map_tileable,
    make_tileable,
    material_is_tileable,
    normalize_height,
)
from swatch.maps import Svbrdf, diffuse_specular_to_metal_rough, metal_rough_to_diffuse_specular
from swatch.readers.vendor import VENDOR_ROLES, VendorMaps

# Metal-rough "fits" when re-deriving diffuse/specular from it is off by at most this (linear,
# 99.9th percentile of all pixels and channels): about one 8-bit sRGB step in the mid-tones.
METAL_ROUGH_TOLERANCE = 2.0 / 255.0
# Opacity is a cut-out (glTF alphaMode MASK, alpha clipping) when at most this fraction of the
# pixels lies between 0.02 and 0.98; otherwise it is blended.
MASK_MAX_PARTIAL = 0.01


@dataclass
class ExportMaps:
    """Maps of one material, ``[1, C, H, W]`` linear, ready to be encoded.

    Attributes:
        name: a file-name-safe material name.
        normal: unit OpenGL normals.
        diffuse, specular, roughness: the swatch model.
        basecolor, metallic: the metal-rough fit of diffuse/specular.
        fit_error: 99.9th percentile of |metal-rough → diffuse/specular − original|.
        height: height in [0, 1] (``None`` if not requested); metres are unknown, so
            ``height_range_px`` gives its range in pixels of this texture.
        ao: ambient occlusion in [0, 1] (``None`` if neither requested nor shipped).
        opacity: 1 = opaque (``None``: opaque; only a vendor map gives one).
        alpha_mode: ``OPAQUE``, ``MASK`` (a cut-out, threshold 0.5) or ``BLEND``.
        sources: per extra map (``ao``, ``height``, ``opacity``) where it came from:
            ``vendor (FILE)``, ``derived`` or ``none``.
        tileable: whether all maps wrap around seamlessly (made so, or found so); writers then
            ask for repeating texture addressing.
        size_m: the texture's real-world ``(width, height)`` in metres, ``None`` if unknown
            (:mod:`swatch.realsize`).
    """

    name: str
    normal: torch.Tensor
    diffuse: torch.Tensor
    specular: torch.Tensor
    roughness: torch.Tensor
    basecolor: torch.Tensor
    metallic: torch.Tensor
    fit_error: float
    height: torch.Tensor | None = None
    height_range_px: float = 0.0
    ao: torch.Tensor | None = None
    opacity: torch.Tensor | None = None
    alpha_mode: str = "OPAQUE"
    sources: dict[str, str] = field(default_factory=dict)
    tileable: bool = False
    size_m: tuple[float, float] | None = None

    def plane_half_size(self) -> tuple[float, float]:
        """Half the width and height of the plane the documents put the texture on: its
        real-world size in metres where known, else 2 units across the longer side (the plane
        of ``swatch.render``)."""
        if self.size_m is not None:
            return self.size_m[0] / 2, self.size_m[1] / 2
        longest = max(self.width, self.height_px)
        return self.width / longest, self.height_px / longest

    @property
    def fits_metal_rough(self) -> bool:
        """The one decision every target makes: metal-rough maps, or the exact specular ones."""
        return self.fit_error <= METAL_ROUGH_TOLERANCE

    def stem(self, label: str) -> str:
        """The file stem of one map: ``<name>_<Label>`` (e.g. ``Wall_BaseColor``), so two
        materials exported into one folder never collide and readers still find each map."""
        return f"{self.name}_{label}"

    def basecolor_rgba(self, color: torch.Tensor) -> torch.Tensor:
        """``color`` with the opacity as alpha when the material has one (engines' convention)."""
        if self.opacity is None:
            return color
        return torch.cat([color, self.opacity], dim=1)

    @property
    def width(self) -> int:
        return self.normal.shape[-1]

    @property
    def height_px(self) -> int:
        return self.normal.shape[-2]

    @property
    def height_scale_uv(self) -> float:
        """Height range as a fraction of the texture width (displacement scale for a 1-unit UV tile)."""
        return self.height_range_px / self.width

    def svbrdf(self) -> Svbrdf:
        return Svbrdf(self.normal, self.diffuse, self.roughness, self.specular)


def safe_name(name: str) -> str:
    """A name usable in file names and in MaterialX/USD identifiers (letters, digits, _)."""
    clean = re.sub(r"[^A-Za-z0-9_]+", "_", name).strip("_") or "material"
    return f"m_{clean}" if clean[0].isdigit() else clean


def metal_rough_fit(svbrdf: Svbrdf) -> tuple[torch.Tensor, torch.Tensor, float]:
    """``(basecolor, metallic, fit_error)`` of a material (see :data:`METAL_ROUGH_TOLERANCE`)."""
    base, metal = diffuse_specular_to_metal_rough(svbrdf.diffuse, svbrdf.specular)
    d2, s2 = metal_rough_to_diffuse_specular(base, metal)
    err = torch.cat([(d2 - svbrdf.diffuse).abs().flatten(), (s2 - svbrdf.specular).abs().flatten()])
    # quantile() refuses huge inputs; a strided subsample keeps the estimate and the speed.
    step = max(1, err.numel() // 4_000_000)
    return base, metal, float(torch.quantile(err[::step].double(), 0.999))


def alpha_mode(opacity: torch.Tensor | None) -> str:
    """``OPAQUE``, ``MASK`` or ``BLEND`` for an opacity map (see :data:`MASK_MAX_PARTIAL`)."""
    if opacity is None or float(opacity.min()) >= 254.5 / 255:
        return "OPAQUE"
    partial = ((opacity > 0.02) & (opacity < 0.98)).float().mean()
    return "MASK" if float(partial) <= MASK_MAX_PARTIAL else "BLEND"


def map_sources(vendor: VendorMaps | None, *, height: bool, ao: bool) -> dict[str, str]:
    """Where each extra map of an export comes from: ``vendor (FILE)``, ``derived`` or ``none``.

    A vendor map always wins over a derived one; AO is derived only when asked for, height
    unless turned off, opacity never (it cannot be); an opacity map that is opaque everywhere
    is no opacity.
    """
    files = vendor.files if vendor is not None else {}

    def which(role: str, derive: bool, wanted: bool = True) -> str:
        if wanted and role in files:
            return f"vendor ({files[role].name})"
        return "derived" if wanted and derive else "none"

    sources = {
        "ao": which("ao", ao),
        "height": which("height", True, wanted=height),
        "opacity": which("opacity", False),
    }
    if "opacity" in files and alpha_mode(vendor.opacity) == "OPAQUE":
        sources["opacity"] = f"none ({files['opacity'].name} is opaque everywhere)"
    return sources


def format_sources(sources: dict[str, str]) -> str:
    """One line for the user, e.g. ``ao: vendor (ao.jpg), height: derived, opacity: none``."""
    return ", ".join(f"{role}: {src}" for role, src in sources.items())


def vendor_height_range(vendor_height: torch.Tensor, derived_px: torch.Tensor) -> float:
    """The range in pixels of a vendor height map, fitted to the height integrated from the
    normals (least squares of ``derived ≈ a · vendor + b``; a vendor's map has no unit)."""
    v = vendor_height.flatten().double()
    d = derived_px.flatten().double()
    v, d = v - v.mean(), d - d.mean()
    var = float((v * v).mean())
    return max(float((v * d).mean()) / var, 0.0) if var > 0 else 0.0


def _tileable(vendor: VendorMaps) -> VendorMaps:
    """The vendor maps made seamless like the material (:func:`make_map_tileable`)."""
    out = VendorMaps(files=dict(vendor.files))
    for role in VENDOR_ROLES:
        t = vendor.get(role)
        setattr(out, role, None if t is None else make_map_tileable(t))
    return out


def _checked_size(size_m: object) -> tuple[float, float] | None:
    """``size_m`` as two positive floats (or ``None``), or a :class:`ParameterError`."""
    if size_m is None:
        return None
    from swatch.errors import ParameterError
    from swatch.realsize import check_size_m

    try:
        return check_size_m(size_m)
    except ValueError as e:
        raise ParameterError("size_m", str(e)) from None


def _cut(
    svbrdf: Svbrdf,
    vendor: VendorMaps,
    crop: tuple[int, int, int, int],
    tileable: bool,
    size_m: tuple[float, float] | None,
) -> tuple[Svbrdf, VendorMaps, tuple[float, float] | None]:
    """The region ``crop`` of the material and its vendor maps (seamless if ``tileable``), and
    the real-world size scaled to it."""
    from swatch.export.tiles import tile_crop

    extra = {r: t for r in ("ao", "height", "opacity") if (t := vendor.get(r)) is not None}
    full_w, full_h = svbrdf.width, svbrdf.height
    svbrdf, cut = tile_crop(svbrdf, crop, tileable=tileable, extra=extra)
    out = VendorMaps(files=dict(vendor.files))
    for role, t in cut.items():
        setattr(out, role, t.clamp(0, 1))
    if size_m is not None:
        size_m = (size_m[0] * svbrdf.width / full_w, size_m[1] * svbrdf.height / full_h)
    return svbrdf, out, size_m


def prepare_maps(
    svbrdf: Svbrdf,
    name: str = "material",
    *,
    tileable: bool = False,
    height: bool = True,
    ao: bool = False,
    ao_radius: float | None = None,
    vendor: VendorMaps | None = None,
    size_m: tuple[float, float] | None = None,
    crop: tuple[int, int, int, int] | None = None,
) -> ExportMaps:
    """Compute everything the writers need from one material.

    Args:
        svbrdf: a single material (batch 1), validated.
        name: material name (sanitised with :func:`safe_name`).
        tileable: make the material seamless first (:func:`~swatch.export.height.make_tileable`).
        height: export a height map: the vendor's, else derived from the normals.
        ao: derive ambient occlusion from the height where the vendor ships none (a vendor AO
            map is always passed through).
        ao_radius: AO search radius in pixels (default: 1/32 of the texture width, at least 4).
        vendor: the material folder's own AO, height and opacity maps, at the material's size
            (:func:`~swatch.readers.vendor.read_vendor_maps`).
        size_m: the material's real-world ``(width, height)`` in metres (``None``: unknown).
        crop: ``(x, y, width, height)`` in pixels: export only that region; with ``tileable``
            it is made seamless by a minimum-error cut (:func:`~swatch.export.tiles.tile_crop`)
            rather than the offset blend. ``size_m`` is the whole material's and is scaled to
            the region.

    Raises:
        ParameterError: ``size_m`` is not two positive numbers.
    """
    size_m = _checked_size(size_m)
    if svbrdf.batch != 1:
        raise SwatchError(f"exports take one material, got a batch of {svbrdf.batch}")
    svbrdf = svbrdf.detach().to("cpu", torch.float32)
    vendor = vendor or VendorMaps()
    for role in ("ao", "height", "opacity"):
        t = vendor.get(role)
        if t is not None and tuple(t.shape) != (1, 1, svbrdf.height, svbrdf.width):
            raise SwatchError(
                f"vendor {role} map is {list(t.shape)}, the material "
                f"[1, 1, {svbrdf.height}, {svbrdf.width}]"
            )
    if crop is not None:
        svbrdf, vendor, size_m = _cut(svbrdf, vendor, crop, tileable, size_m)
    elif tileable:
        svbrdf = make_tileable(svbrdf)
        vendor = _tileable(vendor)
    periodic = True if tileable else is_periodic_height(svbrdf.normal)
    seamless = True if tileable else material_is_tileable(svbrdf)
    base, metal, err = metal_rough_fit(svbrdf)
    out = ExportMaps(
        name=safe_name(name),
        normal=svbrdf.normal,
        diffuse=svbrdf.diffuse,
        specular=svbrdf.specular,
        roughness=svbrdf.roughness,
        basecolor=base,
        metallic=metal,
        fit_error=err,
        tileable=seamless,
        opacity=vendor.opacity,
        alpha_mode=alpha_mode(vendor.opacity),
        sources=map_sources(vendor, height=height, ao=ao),
        size_m=size_m,
    )
    if out.alpha_mode == "OPAQUE":
        out.opacity = None  # an all-opaque map is no opacity
    derive_ao = ao and vendor.ao is None
    if height or derive_ao:
        h_px = height_from_normals(svbrdf.normal, periodic=periodic)
        if height and vendor.height is not None:
            out.height = vendor.height
            out.height_range_px = vendor_height_range(vendor.height, h_px)
        elif height:
            out.height, _, out.height_range_px = normalize_height(h_px)
        if derive_ao:
            radius = ao_radius if ao_radius is not None else max(4.0, svbrdf.width / 32)
            out.ao = ambient_occlusion(h_px, radius=radius, periodic=periodic)
    if vendor.ao is not None:
        out.ao = vendor.ao
    return out
