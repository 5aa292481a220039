"""The maps every export writes, computed once from an :class:`~swatch.maps.Svbrdf`.

Targets differ in which model they speak: glTF, Unreal, Unity and Blender want metal-rough
(base colour + metalness), USD's UsdPreviewSurface takes diffuse/specular directly, and
MaterialX's standard_surface can do either. :func:`prepare_maps` computes both, and measures how
well metal-rough reproduces the material (:attr:`ExportMaps.fit_error`) so a writer can add
glTF's ``KHR_materials_specular`` (or an IOR graph in MaterialX) where it does not.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import torch

from swatch.errors import SwatchError
from swatch.export.height import (
    ambient_occlusion,
    height_from_normals,
    is_periodic_height,
    make_tileable,
    material_is_tileable,
    normalize_height,
)
from swatch.maps import Svbrdf, diffuse_specular_to_metal_rough, metal_rough_to_diffuse_specular

# Metal-rough "fits" when re-deriving diffuse/specular from it is off by at most this (linear,
# 99.9th percentile of all pixels and channels): about one 8-bit sRGB step in the mid-tones.
METAL_ROUGH_TOLERANCE = 2.0 / 255.0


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
        ao: ambient occlusion in [0, 1] (``None`` if not requested).
        tileable: whether all maps wrap around seamlessly (made so, or found so); writers then
            ask for repeating texture addressing.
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
    tileable: bool = False

    @property
    def fits_metal_rough(self) -> bool:
        return self.fit_error <= METAL_ROUGH_TOLERANCE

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


def prepare_maps(
    svbrdf: Svbrdf,
    name: str = "material",
    *,
    tileable: bool = False,
    height: bool = True,
    ao: bool = False,
    ao_radius: float | None = None,
) -> ExportMaps:
    """Compute everything the writers need from one material.

    Args:
        svbrdf: a single material (batch 1), validated.
        name: material name (sanitised with :func:`safe_name`).
        tileable: make the material seamless first (:func:`~swatch.export.height.make_tileable`).
        height: derive a height map from the normals.
        ao: derive ambient occlusion from the height (implies computing the height).
        ao_radius: AO search radius in pixels (default: 1/32 of the texture width, at least 4).
    """
    if svbrdf.batch != 1:
        raise SwatchError(f"exports take one material, got a batch of {svbrdf.batch}")
    svbrdf = svbrdf.detach().to("cpu", torch.float32)
    if tileable:
        svbrdf = make_tileable(svbrdf)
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
    )
    if height or ao:
        h_px = height_from_normals(svbrdf.normal, periodic=periodic)
        if height:
            out.height, _, out.height_range_px = normalize_height(h_px)
        if ao:
            radius = ao_radius if ao_radius is not None else max(4.0, svbrdf.width / 32)
            out.ao = ambient_occlusion(h_px, radius=radius, periodic=periodic)
    return out
