"""Which file is which: the file-name rules of material folders, and the names swatch writes.

A file name's stem is lower-cased and split into tokens at every character that is not a letter
or digit (``Bricks102_1K-JPG_NormalGL`` → ``bricks102 1k jpg normalgl``). Known tokens name a
map (:func:`classify`):

=============  ==============================================================================
map            tokens (layout)
=============  ==============================================================================
base colour    ``color`` (ambientCG), ``diff``, ``col`` (Poly Haven), ``albedo``, ``basecolor``,
               ``base color``, ``diffuse`` (generic)
normal         ``normalgl`` / ``normaldx`` (ambientCG), ``nor gl`` / ``nor dx`` (Poly Haven),
               ``normal``, ``nor``, ``nrm`` (generic: the convention is measured)
roughness      ``roughness``, ``rough``; ``gloss``/``glossiness``/``smoothness`` give 1 − gloss
metalness      ``metalness``, ``metallic``, ``metal``
specular       ``specular``, ``spec``
packed         ``arm``, ``orm`` (R = AO, G = roughness, B = metal), ``metallicroughness``
               (glTF: G = roughness, B = metal), ``metallicsmoothness`` (Unity: R = metal,
               A = smoothness = 1 − roughness), ``maskmap`` (Unity HDRP: R = metal, G = AO,
               B = detail mask, A = smoothness)
not maps       ``ao``, ``ambientocclusion``, ``displacement``, ``disp``, ``height``, ``bump``,
               ``preview``, ``opacity``, ``emission`` ... (ignored; :func:`classify_extra`
               names the AO, height and opacity maps an export passes through)
=============  ==============================================================================

When a name holds several such tokens the **last one wins**: vendors put the map type after
the material's name, so ``rusty_metal_05_diff_1k`` is a colour map, not a metal map. Files
whose name has no map token (e.g. ambientCG's preview render ``Bricks102.png``) are ignored.

The names swatch itself gives meaning to: :data:`SIDECAR` (``material.json``, written with every
material in the swatch layout, format :data:`FORMAT_NAME` version :data:`FORMAT_VERSION`) and
:data:`MANIFEST_NAME` (``export.json``, written with every ``swatch export``).
"""

from __future__ import annotations

import re
from pathlib import Path

FORMAT_NAME = "swatch-material"
FORMAT_VERSION = 1
SIDECAR = "material.json"
MANIFEST_NAME = "export.json"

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
