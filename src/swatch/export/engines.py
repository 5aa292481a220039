"""Engine presets: texture sets laid out and packed the way Unreal, Unity and Blender expect.

Every file is named ``<name>_<Map>`` (Unreal: ``T_<name>_<Map>``, its asset naming), so two
materials exported into one folder never collide.

* **Unreal**: ``T_<name>_BaseColor`` (sRGB), ``T_<name>_Normal`` (DirectX, green down),
  ``T_<name>_ORM`` (linear; R = ambient occlusion, G = roughness, B = metalness),
  ``T_<name>_Opacity`` where the material has one.
* **Unity** (Built-in Standard / URP Lit, metallic workflow): ``<name>_Albedo`` (sRGB, opacity
  in alpha where there is one), ``<name>_MetallicSmoothness`` (linear RGBA; RGB = metalness,
  A = smoothness = 1 − roughness), ``<name>_Normal`` (OpenGL), ``<name>_Occlusion``.
* **Unity HDRP** (Lit shader): ``<name>_BaseColor`` (sRGB, opacity in alpha),
  ``<name>_MaskMap`` (linear RGBA: R = metallic, G = ambient occlusion, 1 where there is none,
  B = detail mask = 1, A = smoothness = 1 − roughness), ``<name>_Normal`` (OpenGL).
* **Blender**: one map per file, ``<name>_BaseColor``, ``_Metallic``, ``_Roughness`` ..., plus
  a note (``BLENDER.md``) of which node takes which file and in which colour space.

All engines use α = r² for roughness (r = 1 − smoothness in Unity: HDRP's perceptual
roughness is exactly 1 − smoothness, squared to α), like swatch, so roughness is copied, not
remapped. Every preset also writes ``<name>_Height`` (16-bit) and ``export.json``; the notes
say which colour space to import each file in (sRGB for PNG/JPEG colour maps, linear for EXR,
which stores colour linear).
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

# HDRP's detail mask (mask map B): 1 lets a detail map, once one is assigned, act everywhere,
# which is what Unity's default white mask texture does.
HDRP_DETAIL_MASK = 1.0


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
        # The texture's real-world width and height in metres (null: unknown).
        "size_m": list(maps.size_m) if maps.size_m is not None else None,
    }
    if maps.height is not None:
        meta["height"] = {
            "range_px": round(maps.height_range_px, 6),
            "scale_uv": round(maps.height_scale_uv, 8),
            "note": "height = min + value * range; scale_uv is the range for a texture 1 unit wide",
        }
    meta["maps"] = dict(maps.sources)
    if maps.opacity is not None:
        meta["alpha_mode"] = maps.alpha_mode
    meta.update(extra)
    return meta


def colour_import(entry: dict[str, Any], tool: str) -> str:
    """How to import one texture's colour space in ``tool`` (``unreal``, ``unity``, ``blender``).

    Colour maps are sRGB-encoded in PNG/JPEG and linear in EXR; data maps are always linear.
    """
    srgb = entry["colorspace"] == "srgb"
    colour = entry["channels"] in ("basecolor", "diffuse", "specular")
    if tool == "blender":
        if srgb:
            return "sRGB"
        return "Linear Rec.709 (Blender 3.x: Linear)" if colour else "Non-Color"
    return "on" if srgb else ("off (linear EXR)" if colour else "off")


def _row(files: dict[str, str], key: str, rest: str) -> str:
    """A note's table row for an optional texture, or nothing where it was not written."""
    return f"| `{files[key]}` | {rest} |\n" if key in files else ""


def _write_height(w: TextureWriter, maps: ExportMaps, stem: str) -> None:
    if maps.height is not None:
        w.write("height", stem, maps.height, color=False, channels="height", kind="height")


def _alpha_note(maps: ExportMaps, where: str, how: dict[str, str]) -> str:
    if maps.opacity is None:
        return ""
    return f"\nOpacity ({maps.alpha_mode.lower()}): {where}; {how[maps.alpha_mode]}.\n"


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
    if maps.opacity is not None:
        w.write("opacity", f"{stem}Opacity", maps.opacity, color=False, channels="opacity")
    _write_height(w, maps, f"{stem}Height")
    files = {k: e["file"] for k, e in w.entries.items()}
    notes = _UNREAL_NOTES.format(
        base=files["basecolor"],
        nrm=files["normal"],
        orm=files["orm"],
        height_row=_row(
            files,
            "height",
            "Grayscale (16-bit) | off | optional: World Position Offset / Nanite displacement",
        ),
        srgb=colour_import(w.entries["basecolor"], "unreal"),
        normal="DirectX (Unreal's own)"
        if normal == "dx"
        else "OpenGL: tick *Flip Green Channel* on import",
    )
    notes += _alpha_note(
        maps,
        f"`{files.get('opacity')}` (Masks, sRGB off)",
        {
            "MASK": "Blend Mode *Masked*, into *Opacity Mask* (clip value 0.5)",
            "BLEND": "Blend Mode *Translucent*, into *Opacity*",
        },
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
    alpha = "opacity" if maps.opacity is not None else None
    w.write(
        "basecolor",
        f"{stem}Albedo",
        maps.basecolor_rgba(maps.basecolor),
        color=True,
        channels="basecolor",
        alpha=alpha,
    )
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
    files = {k: e["file"] for k, e in w.entries.items()}
    albedo = files["basecolor"]
    notes = _UNITY_NOTES.format(
        albedo=albedo,
        ms=files["metallic_smoothness"],
        nrm=files["normal"],
        ao_row=_row(files, "ao", "Default | off | Occlusion"),
        height_row=_row(files, "height", "Default | off | Height Map (parallax)"),
        srgb=colour_import(w.entries["basecolor"], "unity"),
        normal="OpenGL (Unity's own)"
        if normal == "gl"
        else "DirectX: re-export with `--normal gl` for Unity",
    )
    notes += _alpha_note(
        maps,
        f"the alpha of `{albedo}`",
        {
            "MASK": "Rendering Mode *Cutout* (URP: Alpha Clipping), threshold 0.5",
            "BLEND": "Rendering Mode *Transparent* (URP: Surface Type Transparent)",
        },
    )
    _write_notes(folder, "UNITY.md", notes, maps)
    write_manifest(folder, export_metadata(maps, "unity", normal), w.entries)
    return sorted(e["file"] for e in w.entries.values())


def write_hdrp(
    maps: ExportMaps, folder: Path, fmt: str, bits: int, normal: str = "gl"
) -> list[str]:
    """Unity HDRP preset (Lit shader: base colour, mask map, normal map)."""
    w = TextureWriter(folder, fmt, bits)
    alpha = "opacity" if maps.opacity is not None else None
    w.write(
        "basecolor",
        maps.stem("BaseColor"),
        maps.basecolor_rgba(maps.basecolor),
        color=True,
        channels="basecolor",
        alpha=alpha,
    )
    ao = maps.ao if maps.ao is not None else torch.ones_like(maps.roughness)
    detail = torch.full_like(maps.roughness, HDRP_DETAIL_MASK)
    mask = torch.cat([maps.metallic, ao, detail, 1 - maps.roughness], dim=1)
    w.write(
        "mask",
        maps.stem("MaskMap"),
        mask,
        color=False,
        channels={"R": "metallic", "G": "ao", "B": "detail_mask", "A": "smoothness"},
    )
    w.write(
        "normal",
        maps.stem("Normal"),
        encode_normal_for(maps.normal, normal),
        color=False,
        channels="normal",
    )
    _write_height(w, maps, maps.stem("Height"))
    files = {k: e["file"] for k, e in w.entries.items()}
    notes = _HDRP_NOTES.format(
        base=files["basecolor"],
        mask=files["mask"],
        nrm=files["normal"],
        height_row=_row(
            files, "height", "Default | off | Height Map (Displacement Mode: Pixel or Vertex)"
        ),
        srgb=colour_import(w.entries["basecolor"], "unity"),
        ao="ambient occlusion" if maps.ao is not None else "1 (no ambient occlusion)",
        height_note=(
            f"Height: its values 0–1 span {maps.height_scale_uv * 100:.4g} cm on a texture shown"
            " 1 m wide (0 = lowest); set the Height Map's amplitude (or Min/Max) to match when"
            " using displacement.\n\n"
            if maps.height is not None
            else ""
        ),
        normal="OpenGL (Unity's own)"
        if normal == "gl"
        else "DirectX: re-export with `--normal gl` for HDRP",
    )
    notes += _alpha_note(
        maps,
        f"the alpha of `{files['basecolor']}`",
        {
            "MASK": "tick *Alpha Clipping*, threshold 0.5",
            "BLEND": "Surface Type *Transparent*",
        },
    )
    _write_notes(folder, "HDRP.md", notes, maps)
    write_manifest(
        folder,
        export_metadata(maps, "hdrp", normal, detail_mask=HDRP_DETAIL_MASK),
        w.entries,
    )
    return sorted(e["file"] for e in w.entries.values())


def write_blender(
    maps: ExportMaps, folder: Path, fmt: str, bits: int, normal: str = "gl"
) -> list[str]:
    """Blender preset: separate maps and ``BLENDER.md`` with the node wiring."""
    w = write_blender_textures(maps, folder, fmt, bits, normal)
    _write_notes(folder, "BLENDER.md", blender_note(maps, w.entries, normal), None, maps.size_m)
    write_manifest(folder, export_metadata(maps, "blender", normal), w.entries)
    return sorted(e["file"] for e in w.entries.values())


def write_blender_textures(
    maps: ExportMaps, folder: Path, fmt: str, bits: int, normal: str = "gl"
) -> TextureWriter:
    """The Blender preset's textures (shared with the ``.blend`` export); returns the writer."""
    w = TextureWriter(folder, fmt, bits)
    st = maps.stem
    w.write("basecolor", st("BaseColor"), maps.basecolor, color=True, channels="basecolor")
    w.write("metallic", st("Metallic"), maps.metallic, color=False, channels="metallic")
    w.write("roughness", st("Roughness"), maps.roughness, color=False, channels="roughness")
    w.write(
        "normal",
        st("Normal"),
        encode_normal_for(maps.normal, normal),
        color=False,
        channels="normal",
    )
    if maps.ao is not None:
        w.write("ao", st("AO"), maps.ao, color=False, channels="ao")
    if maps.opacity is not None:
        w.write("opacity", st("Opacity"), maps.opacity, color=False, channels="opacity")
    if not maps.fits_metal_rough:
        # The swatch model itself, for a specular-workflow node setup.
        w.write("diffuse", st("Diffuse"), maps.diffuse, color=True, channels="diffuse")
        w.write("specular", st("Specular"), maps.specular, color=True, channels="specular")
    _write_height(w, maps, st("Height"))
    return w


def blender_note(maps: ExportMaps, entries: dict[str, dict[str, Any]], normal: str) -> str:
    """``BLENDER.md``: which file goes to which node and socket, in which colour space."""
    files = {k: e["file"] for k, e in entries.items()}
    cs = {k: colour_import(e, "blender") for k, e in entries.items()}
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
    if "opacity" in files:
        how = "Blend Mode *Alpha Clip*" if maps.alpha_mode == "MASK" else "Blend Mode *Alpha Blend*"
        lines.append(
            f"| `{files['opacity']}` | Image Texture → Principled BSDF *Alpha* (EEVEE: {how}) | {cs['opacity']} |"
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
    if entries["basecolor"]["colorspace"] == "linear":
        lines.append(
            "The colour maps are EXR and hold linear values: set their colour space to"
            " Linear Rec.709 (Blender 3.x: Linear), not sRGB."
        )
    if not maps.fits_metal_rough:
        lines += [
            "",
            f"This material does not fit metal-rough exactly (error {maps.fit_error:.3f} > {METAL_ROUGH_TOLERANCE:.3f});"
            f" the base colour and metalness above are the closest fit. `{files['diffuse']}` (ρd) and"
            f" `{files['specular']}` (F0) hold the exact maps: Base Color ← diffuse, Metallic = 0, and F0 ="
            " specular via *IOR* = (1 + √s)/(1 − √s) with s the mean of specular (Math nodes) and"
            " *Specular Tint* = specular / s.",
        ]
    return "\n".join(lines) + "\n"


# How each tool gives a texture its real-world size (``{w}``, ``{h}``: metres; ``_cm``: cm).
_SIZE_HOWTO = {
    "UNREAL.md": "Unreal's unit is the centimetre: one texture spans {w_cm:g} × {h_cm:g} units "
    "(a World Aligned Texture node with Texture Size ({w_cm:g}, {h_cm:g}), or UVs scaled to it).",
    "UNITY.md": "Unity's unit is the metre: a quad {w:g} × {h:g} units with Tiling (1, 1), or "
    "Tiling = object size / ({w:g}, {h:g}) on a larger surface.",
    "HDRP.md": "Unity's unit is the metre: a quad {w:g} × {h:g} units with Tiling (1, 1), or "
    "Tiling = object size / ({w:g}, {h:g}); HDRP's Planar/Triplanar UV mapping takes a World "
    "Scale of (1/{w:g}, 1/{h:g}).",
    "BLENDER.md": "In Blender (metres): a Mapping node with Scale (1/{w:g}, 1/{h:g}, 1) on UVs in "
    "metres, or a {w:g} × {h:g} m plane with UVs 0–1.",
}


def size_note(size_m: tuple[float, float] | None, notes_name: str) -> str:
    """The notes' paragraph on the texture's real-world size (or that it is unknown)."""
    if size_m is None:
        return (
            "\nReal-world size: unknown (pass `swatch transfer --size-m WIDTHxHEIGHT` to record "
            "it).\n"
        )
    w, h = size_m
    howto = _SIZE_HOWTO[notes_name].format(w=w, h=h, w_cm=100 * w, h_cm=100 * h)
    return f"\nReal-world size: one texture spans {w:g} × {h:g} m. {howto}\n"


def _write_notes(
    folder: Path,
    name: str,
    text: str,
    maps: ExportMaps | None,
    size_m: tuple[float, float] | None = None,
) -> None:
    from swatch.outputs import write_bytes

    if maps is not None and not maps.fits_metal_rough:
        text += (
            f"\nNote: this material's specular does not fit metal-rough exactly (error {maps.fit_error:.3f});"
            " base colour and metalness are the closest fit.\n"
        )
    text += size_note(maps.size_m if maps is not None else size_m, name)
    write_bytes(folder / name, text.encode(), force=True)


_UNREAL_NOTES = """# Unreal Engine import

| texture | compression | sRGB | material pin |
|---|---|---|---|
| `{base}` | Default | {srgb} | Base Color |
| `{nrm}` | Normalmap | off | Normal |
| `{orm}` | Masks (no sRGB) | off | R → Ambient Occlusion, G → Roughness, B → Metallic |
{height_row}
Normals: {normal}.
"""

_UNITY_NOTES = """# Unity import (Built-in Standard or URP Lit, metallic workflow)

| texture | Texture Type | sRGB (Color Texture) | material slot |
|---|---|---|---|
| `{albedo}` | Default | {srgb} | Albedo / Base Map |
| `{ms}` | Default | off | Metallic (Smoothness Source: Metallic Alpha) |
| `{nrm}` | Normal map | off | Normal Map |
{ao_row}{height_row}
Normals: {normal}.
"""

_HDRP_NOTES = """# Unity HDRP import (Lit shader)

| texture | Texture Type | sRGB (Color Texture) | Lit input |
|---|---|---|---|
| `{base}` | Default | {srgb} | Base Map |
| `{mask}` | Default | off | Mask Map (R metallic, G {ao}, B detail mask = 1, A smoothness) |
| `{nrm}` | Normal map | off | Normal Map (Tangent) |
{height_row}
Smoothness = 1 − roughness, where roughness is perceptual (HDRP's own: GGX α = (1 − smoothness)²),
so leave Smoothness Remapping at 0–1 and Metallic Remapping at 0–1. With Ambient Occlusion
Remapping at 0–1 the mask's G is used as written. The detail mask (B) is 1: a Detail Map, if you
add one, applies everywhere.

{height_note}Normals: {normal}.
"""
