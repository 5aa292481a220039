"""A material's real-world size: how many metres its texture spans, width × height.

A wall photo has a physical size, and so does an exemplar from a vendor that records it.
swatch keeps it as ``size_m = (width, height)`` in metres: in ``material.json``'s ``metadata``
(``swatch transfer --size-m``, a job file's ``size_m``), in ``export.json``, and in each export format's
own field (MaterialX ``realworldimagesize``, the plane of glTF/USD/Blender in metres, the
Blender Mapping node, the engine notes). Unknown (``None``) is the default: nothing is guessed.

:func:`read_size_m` finds it again in a swatch folder, an export, a MaterialX document or a
vendor's metadata (a Poly Haven ``*.json`` with ``dimensions`` in millimetres).
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

# MaterialX distance units (its ``distance`` unit type), in metres.
_UNITS_M = {
    "meter": 1.0,
    "metre": 1.0,
    "millimeter": 1e-3,
    "centimeter": 1e-2,
    "kilometer": 1e3,
    "inch": 0.0254,
    "foot": 0.3048,
    "yard": 0.9144,
    "mile": 1609.344,
}


def check_size_m(size: object) -> tuple[float, float]:
    """``(width, height)`` in metres as two positive finite floats, or a ``ValueError``."""
    try:
        w, h = (float(v) for v in size)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise ValueError(f"must be two numbers (width, height in metres), got {size!r}") from None
    if not (math.isfinite(w) and math.isfinite(h) and w > 0 and h > 0):
        raise ValueError(f"must be two positive sizes in metres, got {size!r}")
    return w, h


def parse_size_m(text: str) -> tuple[float, float]:
    """``"2.4x1.2"`` (also ``2.4X1.2``, ``2.4×1.2``) → ``(2.4, 1.2)``, or a ``ValueError``."""
    parts = re.split(r"\s*[xX×]\s*", text.strip())
    if len(parts) != 2:
        raise ValueError(f"must be WIDTHxHEIGHT in metres like 2.4x1.2, got {text!r}")
    try:
        return check_size_m(parts)
    except ValueError:
        raise ValueError(f"must be WIDTHxHEIGHT in metres like 2.4x1.2, got {text!r}") from None


def format_size_m(size: tuple[float, float]) -> str:
    """``(2.4, 1.2)`` → ``"2.4 × 1.2 m"``."""
    return f"{size[0]:g} × {size[1]:g} m"


def read_size_m(path: str | Path) -> tuple[float, float] | None:
    """The real-world size recorded for a material, or ``None`` where none is.

    Looks, in order, at ``material.json`` and ``export.json`` (``size_m``), a MaterialX
    document's ``realworldimagesize`` (a ``.mtlx`` file, or one in the folder), a glTF's
    ``extras.swatch.size_m``, and a vendor ``*.json`` with ``dimensions`` in millimetres (Poly
    Haven's asset metadata). Unreadable files count as no record.
    """
    from swatch.readers.names import MANIFEST_NAME  # not at import: readers/ brings torch

    path = Path(path)
    if path.is_file():
        return _from_document(path)
    if not path.is_dir():
        return None
    for name in ("material.json", MANIFEST_NAME):
        found = _from_json(path / name)
        if found is not None:
            return found
    for doc in sorted(path.glob("*.mtlx")):
        found = _from_mtlx(doc)
        if found is not None:
            return found
    for doc in sorted(path.glob("*.json")):
        if doc.name not in ("material.json", MANIFEST_NAME):
            found = _from_json(doc)
            if found is not None:
                return found
    return None


def _from_document(path: Path) -> tuple[float, float] | None:
    suffix = path.suffix.lower()
    if suffix == ".mtlx":
        return _from_mtlx(path)
    if suffix == ".json":
        return _from_json(path)
    if suffix in (".glb", ".gltf"):
        return _from_gltf(path)
    return None


def _valid(value: object) -> tuple[float, float] | None:
    try:
        return check_size_m(value)
    except ValueError:
        return None


def _from_json(path: Path) -> tuple[float, float] | None:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(doc, dict):
        return None
    meta = doc.get("metadata")  # material.json: a transfer's provenance
    recorded = doc.get("size_m", meta.get("size_m") if isinstance(meta, dict) else None)
    if recorded is not None:
        return _valid(recorded)
    dims = doc.get("dimensions")  # Poly Haven: [width, height] in millimetres
    if isinstance(dims, list) and len(dims) >= 2:
        found = _valid(dims[:2])
        return None if found is None else (found[0] / 1000, found[1] / 1000)
    return None


def _from_mtlx(path: Path) -> tuple[float, float] | None:
    import xml.etree.ElementTree as ET

    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError):
        return None
    for el in root.iter("input"):
        if el.get("name") != "realworldimagesize" or not el.get("value"):
            continue
        scale = _UNITS_M.get((el.get("unit") or "meter").lower())
        found = _valid(el.get("value", "").split(","))
        if scale is not None and found is not None:
            return found[0] * scale, found[1] * scale
    return None


def _from_gltf(path: Path) -> tuple[float, float] | None:
    try:
        data = path.read_bytes()
        if data[:4] == b"glTF":
            length = int.from_bytes(data[12:16], "little")
            doc = json.loads(data[20 : 20 + length])
        else:
            doc = json.loads(data)
        return _valid(doc["extras"]["swatch"]["size_m"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
