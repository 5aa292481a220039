"""Folders written by ``swatch export`` (``mtlx``, ``usd``, ``unreal``, ``unity``, ``hdrp``,
``blender``).

Their ``export.json`` says, per texture file, its colour space and which map each channel
holds (Unreal's ORM: ``{"R": "ao", "G": "roughness", "B": "metallic"}``; Unity's
MetallicSmoothness: ``{"R": "metallic", "A": "smoothness"}``; HDRP's mask map: ``{"R":
"metallic", "G": "ao", "B": "detail_mask", "A": "smoothness"}``), and the normal convention
(``directx`` for Unreal by default). That is read as stated, so every export reads back to the
maps it was written from. Where the folder holds the exact diffuse/specular pair (USD, and
MaterialX/Blender exports of materials that do not fit metal-rough), those are used rather than
the metal-rough fit.

``export.json`` may have been edited by hand: every entry is type-checked, and every file it
names must lie inside the folder (:func:`swatch.readers.containment.contained`).

:func:`read_manifest` reads ``export.json`` itself; :func:`read_export` loads every map an
export holds (AO, height, opacity too) back into linear tensors, as the round-trip tests check.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import torch
import torch.nn.functional as F

from swatch.errors import SwatchError, excerpt
from swatch.maps import Svbrdf, decode_normal, normal_gl_to_dx
from swatch.readers.assemble import MaterialDesc, Slot, Texture, assemble
from swatch.readers.boundary import reader_errors
from swatch.readers.containment import contained
from swatch.readers.decode import read_texture
from swatch.readers.names import MANIFEST_NAME
from swatch.readers.report import MaterialReport

_CONVENTIONS = {"opengl": "gl", "gl": "gl", "directx": "dx", "dx": "dx"}


def read_manifest(folder: str | Path) -> dict[str, Any]:
    """The ``export.json`` of a ``swatch export`` folder, as a dict.

    Raises:
        SwatchError: the folder has no ``export.json``, or it is not a JSON object.
    """
    path = Path(folder) / MANIFEST_NAME
    if not path.is_file():
        raise SwatchError(
            "not a swatch export (no export.json)",
            path=folder,
            fix="export it with `swatch export`",
        )
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as e:
        detail = e.msg if isinstance(e, json.JSONDecodeError) else type(e).__name__
        raise SwatchError(f"export.json is not valid JSON ({detail})", path=path) from None
    if not isinstance(doc, dict):
        raise SwatchError(
            "export.json is not a JSON object", path=path, fix="export the material again"
        )
    return doc


def read_export(folder: str | Path) -> dict[str, torch.Tensor]:
    """Load an exported folder back into linear maps using its ``export.json``.

    Channel packings are undone (ORM, smoothness in alpha → roughness = 1 − smoothness) and
    DirectX normals are flipped back, so the result is in the swatch convention.

    Returns:
        maps ``[1, C, H, W]`` by name: ``normal`` (unit, OpenGL), ``basecolor``, ``metallic``,
        ``roughness``, ``diffuse``/``specular`` (where written), ``height``, ``ao``,
        ``opacity`` and ``detail_mask`` (HDRP) where written.
    """
    folder = Path(folder)
    manifest = read_manifest(folder)
    convention = manifest.get("normal_convention", "opengl")
    maps: dict[str, torch.Tensor] = {}
    for entry in manifest["textures"].values():
        # The rule of every reader: an edited export.json must not name a file elsewhere.
        file = contained(entry["file"], folder / MANIFEST_NAME, what="the texture")
        t = read_texture(file, entry["colorspace"])
        channels = entry["channels"]
        if entry.get("alpha") and t.shape[1] in (2, 4):
            maps[entry["alpha"]] = t[:, -1:]
        if isinstance(channels, str):
            maps[channels] = t[:, :3] if t.shape[1] >= 3 else t[:, :1]
            continue
        for letter, what in channels.items():
            idx = "RGBA".index(letter)
            if idx >= t.shape[1]:
                raise SwatchError(f"{entry['file']} has no {letter} channel", path=folder)
            c = t[:, idx : idx + 1]
            if what == "smoothness":
                maps["roughness"] = 1 - c
            else:
                maps[what] = c
    if "normal" in maps:
        n = decode_normal(maps["normal"])
        maps["normal"] = F.normalize(normal_gl_to_dx(n), dim=1) if convention == "directx" else n
    return maps


def _manifest(folder: Path) -> dict[str, Any]:
    doc = read_manifest(folder)
    textures = doc.get("textures")
    if not isinstance(textures, dict) or not textures:
        raise SwatchError(
            "export.json lists no textures",
            path=folder / MANIFEST_NAME,
            fix="export the material again",
        )
    return doc


# map name -> (file entry, channel letter or None for the whole image)
_Found = dict[str, tuple[dict[str, Any], str | None]]
# Maps an export may hold that swatch does not read.
_UNUSED = {
    "height": "height is not used",
    "ao": "ambient occlusion is not used",
    "opacity": "opacity is not used",
    "detail_mask": "the HDRP detail mask is not used",
}


def _maps_of_textures(folder: Path, doc: dict[str, Any], ignored: list[tuple[str, str]]) -> _Found:
    """Which texture file (and channel) holds each map, the first entry winning; alpha
    channels that hold an unused map go to ``ignored``."""
    found: _Found = {}
    manifest = folder / MANIFEST_NAME
    for entry in doc["textures"].values():
        if not isinstance(entry, dict) or "file" not in entry or "channels" not in entry:
            raise SwatchError(
                "export.json has a texture entry without file or channels",
                path=manifest,
                fix="export the material again",
            )
        channels = entry["channels"]
        ok = isinstance(entry["file"], str) and (
            isinstance(channels, str)
            or (
                isinstance(channels, dict)
                and all(
                    k in ("R", "G", "B", "A") and isinstance(v, str) for k, v in channels.items()
                )
            )
        )
        if not ok:
            raise SwatchError(
                f"export.json has a texture entry it cannot read: {excerpt(entry)}",
                path=manifest,
                fix="export the material again",
            )
        contained(entry["file"], manifest, what="the texture")
        if entry.get("alpha"):
            ignored.append((f"{entry['file']} (A)", f"{entry['alpha']} is not used"))
        if isinstance(channels, str):
            found.setdefault(channels, (entry, None))
        else:
            for letter, what in channels.items():
                found.setdefault(what, (entry, letter))
    for what, why in _UNUSED.items():
        if what in found:
            entry, letter = found.pop(what)
            ignored.append((entry["file"] + (f" ({letter})" if letter else ""), why))
    return found


def _texture(folder: Path, found: _Found, what: str, channel: str, colour: bool) -> Texture:
    entry, letter = found[what]
    cs = "sRGB" if str(entry.get("colorspace", "linear")).lower() == "srgb" else "linear"
    ch = letter if letter is not None else channel
    if what == "smoothness":
        ch = letter or "gray"
    return Texture(
        folder / entry["file"],
        entry["file"],
        channel=ch if ch != "RGB" or colour else "gray",
        colorspace=cs,
        invert=what == "smoothness",
    )


def _roughness(folder: Path, found: _Found) -> Slot:
    if "roughness" in found:
        return Slot(_texture(folder, found, "roughness", "gray", False), (1.0,))
    if "smoothness" in found:
        return Slot(_texture(folder, found, "smoothness", "gray", False), (1.0,))
    raise SwatchError(
        "export.json names no roughness texture", path=folder / MANIFEST_NAME, fix="export again"
    )


def _colour(
    folder: Path, found: _Found, choices: list[str], ignored: list[tuple[str, str]]
) -> tuple[str, Slot, Slot | None, Slot | None]:
    """``(model, colour, metallic, specular)``: the exact diffuse/specular pair where present."""
    if "diffuse" in found and "specular" in found:
        color = Slot(_texture(folder, found, "diffuse", "RGB", True), (1.0, 1.0, 1.0))
        spec = Slot(_texture(folder, found, "specular", "RGB", True), (1.0, 1.0, 1.0))
        if "basecolor" in found:
            choices.append("exact diffuse + specular used; the metal-rough fit is ignored")
            for what in ("basecolor", "metallic"):
                if what in found:
                    ignored.append((found[what][0]["file"], "metal-rough fit not used"))
        return "diffuse-specular", color, None, spec
    if "basecolor" in found:
        color = Slot(_texture(folder, found, "basecolor", "RGB", True), (1.0, 1.0, 1.0))
        metal = (
            Slot(_texture(folder, found, "metallic", "gray", False), (1.0,))
            if "metallic" in found
            else Slot(None, (0.0,), "no metalness texture")
        )
        return "metal-rough", color, metal, None
    raise SwatchError(
        "export.json names no colour texture", path=folder / MANIFEST_NAME, fix="export again"
    )


def describe(folder: str | Path) -> MaterialDesc:
    """The :class:`~swatch.readers.assemble.MaterialDesc` of a ``swatch export`` folder."""
    folder = Path(folder)
    if read_manifest(folder).get("format") == "all":
        raise SwatchError(
            "holds one export per target (swatch export --format all)",
            path=folder,
            fix=f"pass one of its folders, e.g. {folder / 'usd'}",
        )
    doc = _manifest(folder)
    fmt = str(doc.get("format", "export"))
    ignored: list[tuple[str, str]] = []
    found = _maps_of_textures(folder, doc, ignored)
    choices: list[str] = [f"read as its export.json states ({fmt} export)"]
    rough = _roughness(folder, found)
    model, color, metal, spec = _colour(folder, found, choices, ignored)
    stated = _CONVENTIONS.get(str(doc.get("normal_convention", "opengl")).lower())
    if stated is None:
        raise SwatchError(
            f"export.json has an unknown normal_convention {doc.get('normal_convention')!r}",
            path=folder / MANIFEST_NAME,
            fix="use opengl or directx",
        )
    normal = _texture(folder, found, "normal", "RGB", False) if "normal" in found else None
    if normal is not None:
        normal.channel = "RGB"
    return MaterialDesc(
        path=folder,
        layout=f"swatch export ({fmt})",
        model=model,
        color=color,
        roughness=rough,
        metallic=metal,
        specular=spec,
        normal=normal,
        normal_stated=stated,
        normal_stated_by=MANIFEST_NAME,
        ignored=ignored,
        choices=choices,
    )


def read(folder: Path, size: int | None, normal_convention: str) -> tuple[Svbrdf, MaterialReport]:
    """Read a ``swatch export`` folder as its ``export.json`` states (see :func:`describe`;
    ``size`` and ``normal_convention`` as in :func:`~swatch.readers.assemble.assemble`)."""
    with reader_errors(folder / MANIFEST_NAME, "swatch export manifest"):
        return assemble(describe(folder), size, normal_convention)
