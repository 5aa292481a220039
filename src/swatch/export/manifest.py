"""Folder exports: a texture writer that records what it wrote in ``export.json``.

:func:`swatch.readers.export_folder.read_export` loads any such folder back into maps (the
round-trip the tests check).

``export.json`` states, for each texture file, its colour space, bit depth and which map each
channel holds (``{"R": "ao", "G": "roughness", "B": "metallic"}`` for Unreal's ORM, ``"A":
"smoothness"`` for Unity, ``"alpha": "opacity"`` for a base colour carrying opacity), plus the
normal convention, the height's range and where each extra map came from (vendor or derived) —
everything a person or a script needs to wire the textures up without guessing.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from swatch.errors import SwatchError
from swatch.export.prepare import ExportMaps
from swatch.export.textures import encode_texture, stored_colorspace, texture_suffix
from swatch.maps import encode_normal, normal_gl_to_dx
from swatch.outputs import write_bytes
from swatch.readers.names import MANIFEST_NAME

MANIFEST_VERSION = 1
NORMAL_CONVENTIONS = {"gl": "opengl", "dx": "directx"}


def encode_normal_for(normal: torch.Tensor, convention: str) -> torch.Tensor:
    """Unit OpenGL normals to the stored (n+1)/2 image in ``gl`` or ``dx`` convention."""
    if convention not in NORMAL_CONVENTIONS:
        raise SwatchError(f"unknown normal convention {convention!r}", fix="use --normal gl or dx")
    return encode_normal(normal_gl_to_dx(normal) if convention == "dx" else normal)


@dataclass
class TextureWriter:
    """Writes textures into ``folder`` and keeps their manifest entries.

    Args:
        folder: destination (normally a temporary folder from :func:`atomic_dir`).
        fmt: ``png``, ``jpg`` or ``exr`` for ordinary textures.
        bits: their bit depth.
    """

    folder: Path
    fmt: str
    bits: int
    entries: dict[str, dict[str, Any]] = field(default_factory=dict)

    def write(
        self,
        key: str,
        stem: str,
        image: torch.Tensor,
        *,
        color: bool,
        channels: str | dict[str, str],
        kind: str = "map",
        alpha: str | None = None,
    ) -> str:
        """Encode and write one texture; returns its file name.

        Args:
            key: manifest key (e.g. ``basecolor``, ``orm``).
            stem: file name without suffix.
            image: ``[1, C, H, W]`` linear values in [0, 1].
            color: an sRGB colour map (encoded with the sRGB curve in PNG/JPEG).
            channels: the map the whole image holds, or a map name per channel letter.
            kind: ``height`` stores 16-bit PNG whatever ``bits`` says (8 bits of height make
                visible terraces); textures with alpha are PNG even when ``fmt`` is JPEG.
            alpha: the map a fourth channel holds where ``channels`` names the whole (RGB)
                image, e.g. ``opacity`` in a base colour's alpha.
        """
        fmt, bits = self.fmt, self.bits
        if image.shape[1] == 4 and fmt == "jpg":
            fmt = "png"
        if kind == "height" and fmt != "exr":
            fmt, bits = "png", 16
        if fmt == "png" and bits not in (8, 16):
            bits = 8
        colorspace = stored_colorspace(color, fmt)
        name = stem + texture_suffix(fmt)
        write_bytes(self.folder / name, encode_texture(image, fmt, bits, colorspace), force=True)
        self.entries[key] = {
            "file": name,
            "colorspace": colorspace,
            "bits": bits,
            "channels": channels,
        }
        if alpha is not None:
            self.entries[key]["alpha"] = alpha
        return name


def write_manifest(folder: Path, data: dict[str, Any], textures: dict[str, dict[str, Any]]) -> Path:
    """Write ``export.json`` (sorted keys, so identical exports are identical files)."""
    body = {"swatch_export": MANIFEST_VERSION, **data, "textures": textures}
    text = json.dumps(body, indent=2, sort_keys=True) + "\n"
    return write_bytes(folder / MANIFEST_NAME, text.encode(), force=True)


def write_document_textures(
    maps: ExportMaps, folder: Path, fmt: str, bits: int, normal: str
) -> TextureWriter:
    """The textures a material document (MaterialX, USD) points at, named ``<name>_<Map>``:
    base colour + metallic when the material fits metal-rough, else diffuse + specular; then
    roughness, normal (in the ``normal`` convention) and height, AO and opacity where present.

    Returns:
        The :class:`TextureWriter`, whose ``entries`` the document and manifest are built from.
    """
    w = TextureWriter(folder, fmt, bits)
    st = maps.stem
    if maps.fits_metal_rough:
        w.write("basecolor", st("BaseColor"), maps.basecolor, color=True, channels="basecolor")
        w.write("metallic", st("Metallic"), maps.metallic, color=False, channels="metallic")
    else:
        w.write("diffuse", st("Diffuse"), maps.diffuse, color=True, channels="diffuse")
        w.write("specular", st("Specular"), maps.specular, color=True, channels="specular")
    w.write("roughness", st("Roughness"), maps.roughness, color=False, channels="roughness")
    w.write(
        "normal",
        st("Normal"),
        encode_normal_for(maps.normal, normal),
        color=False,
        channels="normal",
    )
    if maps.height is not None:
        w.write("height", st("Height"), maps.height, color=False, channels="height", kind="height")
    if maps.ao is not None:  # standard_surface has no AO input; shipped for other tools
        w.write("ao", st("AO"), maps.ao, color=False, channels="ao")
    if maps.opacity is not None:
        w.write("opacity", st("Opacity"), maps.opacity, color=False, channels="opacity")
    return w
