"""Engine presets: texture sets laid out and packed the way Unreal, Unity and Blender expect.

* **Unreal**: ``T_<name>_BaseColor`` (sRGB), ``T_<name>_Normal`` (DirectX, green down),
  ``T_<name>_ORM`` (linear; R = ambient occlusion, G = roughness, B = metalness).
* **Unity** (Built-in Standard / URP Lit, metallic workflow): ``<name>_Albedo`` (sRGB),
  ``<name>_MetallicSmoothness`` (linear RGBA; RGB = metalness, A = smoothness = 1 − roughness),
  ``<name>_Normal`` (OpenGL), ``<name>_Occlusion`` (if AO was asked for).
* **Blender**: one map per file with the names the Principled BSDF's sockets use, plus a note
  (``BLENDER.md``) of which node takes which file and in which colour space.

All three engines use α = r² for roughness (r = 1 − smoothness in Unity), like swatch, so
roughness is copied, not remapped. Every preset also writes ``<name>_Height`` (16-bit) and
``export.json``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from swatch.export.manifest import (
    NORMAL_CONVENTIONS,
    TextureWriter,
    encode_normal_for,
    write_manifest,
)
from swatch.export.prepare import METAL_ROUGH_TOLERANCE, ExportMaps


def export_metadata(maps: ExportMaps, fmt: str, normal: str, **extra: Any) -> dict[str, Any]:
    """The manifest fields every export shares."""
    meta: dict[str, Any] = {
        "format": fmt,
        "name": maps.name,
        "size": [maps.width, maps.height_px],
        "normal_convention": NORMAL_CONVENTIONS[normal],
        "roughness": "perceptual r, GGX alpha = r^2",
        "metal_rough_fit_error": round(maps.fit_error, 6),
        "metal_rough_fits": maps.fits_metal_rough,
        "metal_rough_tolerance": round(METAL_ROUGH_TOLERANCE, 6),
        "tileable": maps.tileable,
    }
    if maps.height is not None:
        meta["height"] = {
            "range_px": round(maps.height_range_px, 6),
            "scale_uv": round(maps.height_scale_uv, 8),
            "note": "height = min + value * range; scale_uv is the range for a texture 1 unit wide",
        }
    meta.update(extra)
    return meta


def _write_height(w: TextureWriter, maps: ExportMaps, stem: str) -> None:
    if maps.height is not None:
        w.write("height", stem, maps.height, color=False, channels="height", kind="height")


def write_unreal(
    maps: ExportMaps, folder: Path, fmt: str, bits: int, normal: str = "dx"
) -> list[str]:
    """Unreal Engine preset (see module docstring); returns the files written."""
    w = TextureWriter(folder, fmt, bits)
    stem = f"T_{maps.name}_"
    ao = maps.ao if maps.ao is not None else torch.ones_like(maps.roughness)
    w.write("basecolor", f"{stem}BaseColor", maps.basecolor, color=True, channels="basecolor")
    w.write(
        "normal",
        f"{stem}Normal",
        encode_normal_for(maps.normal, normal),
        color=False,
        channels="normal",
    )
    orm = torch.cat([ao, maps.roughness, maps.metallic], dim=1)
    w.write(
        "orm",
        f"{stem}ORM",
        orm,
        color=False,
        channels={"R": "ao", "G": "roughness", "B": "metallic"},
    )
    _write_height(w, maps, f"{stem}Height")
    notes = _UNREAL_NOTES.format(
        stem=stem,
        normal="DirectX (Unreal's own)"
        if normal == "dx"
        else "OpenGL: tick *Flip Green Channel* on import",
    )
    _write_notes(folder, "UNREAL.md", notes, maps)
    write_manifest(folder, export_metadata(maps, "unreal", normal), w.entries)
    return sorted(e["file"] for e in w.entries.values())


def write_unity(
    maps: ExportMaps, folder: Path, fmt: str, bits: int, normal: str = "gl"
) -> list[str]:
    """Unity preset (metallic workflow, smoothness in the metallic map's alpha)."""
    w = TextureWriter(folder, fmt, bits)
    stem = f"{maps.name}_"
    w.write("basecolor", f"{stem}Albedo", maps.basecolor, color=True, channels="basecolor")
    ms = torch.cat([maps.metallic.expand(-1, 3, -1, -1), 1 - maps.roughness], dim=1)
    w.write(
        "metallic_smoothness",
        f"{stem}MetallicSmoothness",
        ms,
        color=False,
        channels={"R": "metallic", "A": "smoothness"},
    )
    w.write(
        "normal",
        f"{stem}Normal",
        encode_normal_for(maps.normal, normal),
        color=False,
        channels="normal",
    )
    if maps.ao is not None:
        w.write("ao", f"{stem}Occlusion", maps.ao, color=False, channels="ao")
    _write_height(w, maps, f"{stem}Height")
    notes = _UNITY_NOTES.format(
        stem=stem,
        normal="OpenGL (Unity's own)"
        if normal == "gl"
        else "DirectX: re-export with `--normal gl` for Unity",
    )
    _write_notes(folder, "UNITY.md", notes, maps)
    write_manifest(folder, export_metadata(maps, "unity", normal), w.entries)
    return sorted(e["file"] for e in w.entries.values())


def write_blender(
    maps: ExportMaps, folder: Path, fmt: str, bits: int, normal: str = "gl"
) -> list[str]:
    """Blender preset: separate maps and ``BLENDER.md`` with the node wiring."""
    w = write_blender_textures(maps, folder, fmt, bits, normal)
    _write_notes(folder, "BLENDER.md", blender_note(maps, w.entries, normal), None)
    write_manifest(folder, export_metadata(maps, "blender", normal), w.entries)
    return sorted(e["file"] for e in w.entries.values())


def write_blender_textures(
    maps: ExportMaps, folder: Path, fmt: str, bits: int, normal: str = "gl"
) -> TextureWriter:
    """The Blender preset's textures (shared with the ``.blend`` export); returns the writer."""
    w = TextureWriter(folder, fmt, bits)
    w.write("basecolor", "basecolor", maps.basecolor, color=True, channels="basecolor")
    w.write("metallic", "metallic", maps.metallic, color=False, channels="metallic")
    w.write("roughness", "roughness", maps.roughness, color=False, channels="roughness")
    w.write(
        "normal", "normal", encode_normal_for(maps.normal, normal), color=False, channels="normal"
    )
    if maps.ao is not None:
        w.write("ao", "ao", maps.ao, color=False, channels="ao")
    if not maps.fits_metal_rough:
        # The swatch model itself, for a specular-workflow node setup.
        w.write("diffuse", "diffuse", maps.diffuse, color=True, channels="diffuse")
        w.write("specular", "specular", maps.specular, color=True, channels="specular")
    _write_height(w, maps, "height")
    return w


def blender_note(maps: ExportMaps, entries: dict[str, dict[str, Any]], normal: str) -> str:
    """``BLENDER.md``: which file goes to which node and socket, in which colour space."""
    files = {k: e["file"] for k, e in entries.items()}
    cs = {k: blender_colorspace(k, e) for k, e in entries.items()}
    lines = [
        f"# {maps.name} in Blender (Principled BSDF)",
        "",
        "| file | node → socket | Image Texture colour space |",
        "|---|---|---|",
        f"| `{files['basecolor']}` | Image Texture → Principled BSDF *Base Color* | {cs['basecolor']} |",
        f"| `{files['metallic']}` | Image Texture → Principled BSDF *Metallic* | {cs['metallic']} |",
        f"| `{files['roughness']}` | Image Texture → Principled BSDF *Roughness* | {cs['roughness']} |",
        f"| `{files['normal']}` | Image Texture → Normal Map node (Tangent Space, UV map) → Principled BSDF *Normal* | {cs['normal']} |",
    ]
    if "ao" in files:
        lines.append(
            f"| `{files['ao']}` | Image Texture → MixRGB *Multiply* with the base colour (Cycles computes AO itself; optional) | {cs['ao']} |"
        )
    if "height" in files:
        lines.append(
            f"| `{files['height']}` | Image Texture → Displacement node *Height* (Midlevel 0, Scale = {maps.height_scale_uv:.5g} × object width) → Material Output *Displacement* | {cs['height']} |"
        )
    lines += [
        "",
        f"Normals are {'OpenGL (Blender’s own)' if normal == 'gl' else 'DirectX: add a Separate/Combine step that inverts green, or re-export with --normal gl'}.",
        "Roughness is used as is (Blender, like swatch, squares it: GGX α = r²).",
    ]
    if not maps.fits_metal_rough:
        lines += [
            "",
            f"This material does not fit metal-rough exactly (error {maps.fit_error:.3f} > {METAL_ROUGH_TOLERANCE:.3f});"
            " the base colour and metalness above are the closest fit. `diffuse.png` (ρd) and `specular.png`"
            " (F0, sRGB) hold the exact maps: Base Color ← diffuse, Metallic = 0, and F0 = specular via"
            " *IOR* = (1 + √s)/(1 − √s) with s the mean of specular (Math nodes) and *Specular Tint*"
            " = specular / s.",
        ]
    return "\n".join(lines) + "\n"


# Maps that are colours (the rest is data: Blender's "Non-Color").
_COLOUR_MAPS = ("basecolor", "diffuse", "specular")


def blender_colorspace(key: str, entry: dict[str, Any]) -> str:
    """The Image Texture colour space Blender must read a written texture in.

    Colour maps are sRGB in PNG/JPEG and linear Rec.709 in EXR; data maps are ``Non-Color``.
    """
    if key not in _COLOUR_MAPS:
        return "Non-Color"
    return "sRGB" if entry["colorspace"] == "srgb" else "Linear Rec.709"


def _write_notes(folder: Path, name: str, text: str, maps: ExportMaps | None) -> None:
    from swatch.outputs import write_bytes

    if maps is not None and not maps.fits_metal_rough:
        text += (
            f"\nNote: this material's specular does not fit metal-rough exactly (error {maps.fit_error:.3f});"
            " base colour and metalness are the closest fit.\n"
        )
    write_bytes(folder / name, text.encode(), force=True)


_UNREAL_NOTES = """# Unreal Engine import

| texture | compression | sRGB | material pin |
|---|---|---|---|
| `{stem}BaseColor` | Default | on | Base Color |
| `{stem}Normal` | Normalmap | off | Normal |
| `{stem}ORM` | Masks (no sRGB) | off | R → Ambient Occlusion, G → Roughness, B → Metallic |
| `{stem}Height` | Grayscale (16-bit) | off | optional: World Position Offset / Nanite displacement |

Normals: {normal}.
"""

_UNITY_NOTES = """# Unity import (Built-in Standard or URP Lit, metallic workflow)

| texture | Texture Type | sRGB (Color Texture) | material slot |
|---|---|---|---|
| `{stem}Albedo` | Default | on | Albedo / Base Map |
| `{stem}MetallicSmoothness` | Default | off | Metallic (Smoothness Source: Metallic Alpha) |
| `{stem}Normal` | Normal map | off | Normal Map |
| `{stem}Occlusion` (if present) | Default | off | Occlusion |
| `{stem}Height` | Default | off | Height Map (parallax) |

Normals: {normal}.
"""
