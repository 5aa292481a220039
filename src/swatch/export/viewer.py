"""``swatch view``: a self-contained WebGL2 page that relights a material with a point light.

The page (template ``templates/viewer.html``, our own small shaders, no third-party JS) inlines
the four maps as 8-bit PNGs and shades them with the BRDF of :mod:`swatch.render` in the same
scene: the plane [−1, 1]² (longer side), a perspective camera at (0, 0, 2.75) whose field of view
makes the plane fill the canvas, a point light with L = f · I · π / d² · max(0, n·l), a fixed
exposure 2^EV and sRGB encoding only (no tone mapping). At the texture's own resolution every
canvas pixel sees exactly the texel and the plane position that ``render_point_light`` uses, so
the browser test can compare pixels (tests/export/test_viewer_browser.py).
"""

from __future__ import annotations

import base64
import io
import json
import math
from importlib import resources
from pathlib import Path

import numpy as np
import torch

from swatch.color import linear_to_srgb, srgb_to_linear
from swatch.errors import SwatchError
from swatch.maps import Svbrdf, decode_normal, encode_normal
from swatch.outputs import write_bytes
from swatch.render.geometry import CAMERA_DISTANCE
from swatch.render.scenes import INPUT_LIGHT_DISTANCE, INPUT_LIGHT_INTENSITY

# The page shows a material at its own size, and box-filters only above this long side (a
# 4096² page is ≈ 40 MB of PNGs; WebGL2 guarantees textures of at least 4096 px).
DEFAULT_MAX_SIZE = 4096
# Up-left light at 30° from the normal and the input scene's distance: highlights and relief both show.
DEFAULT_LIGHT = (
    -INPUT_LIGHT_DISTANCE * math.sin(math.radians(30)) * math.sqrt(0.5),
    INPUT_LIGHT_DISTANCE * math.sin(math.radians(30)) * math.sqrt(0.5),
    INPUT_LIGHT_DISTANCE * math.cos(math.radians(30)),
)
_MAPS = ("normal", "diffuse", "roughness", "specular")
# Pictures a transfer writes beside its maps that the page can lay over the material.
OVERLAYS = ("assignment", "confidence")


def _png8(image: torch.Tensor) -> bytes:
    from PIL import Image

    arr = np.round(image[0].clamp(0, 1).permute(1, 2, 0).numpy() * 255).astype(np.uint8)
    buf = io.BytesIO()
    Image.fromarray(arr[..., 0] if arr.shape[2] == 1 else arr).save(
        buf, format="PNG", compress_level=6
    )
    return buf.getvalue()


def encode_viewer_textures(svbrdf: Svbrdf) -> dict[str, bytes]:
    """The four 8-bit PNGs the page shows: normal (n+1)/2, sRGB diffuse and specular, linear roughness."""
    m = svbrdf.detach().to("cpu", torch.float32)
    return {
        "normal": _png8(encode_normal(m.normal)),
        "diffuse": _png8(linear_to_srgb(m.diffuse)),
        "roughness": _png8(m.roughness),
        "specular": _png8(linear_to_srgb(m.specular)),
    }


def decode_viewer_textures(textures: dict[str, bytes]) -> Svbrdf:
    """The material exactly as the page sees it (inverse of :func:`encode_viewer_textures`)."""
    from PIL import Image

    def load(key: str) -> torch.Tensor:
        with Image.open(io.BytesIO(textures[key])) as im:
            a = np.asarray(im).astype(np.float32) / 255
        a = a[..., None] if a.ndim == 2 else a
        return torch.from_numpy(a.copy()).permute(2, 0, 1).unsqueeze(0)

    return Svbrdf(
        decode_normal(load("normal")),
        srgb_to_linear(load("diffuse")),
        load("roughness")[:, :1],
        srgb_to_linear(load("specular")),
    )


def read_overlays(folder: str | Path) -> dict[str, np.ndarray]:
    """The overlays a transfer wrote into a material folder (``assignment.png``: the exemplar
    each pixel resembles, ``confidence.png``), as uint8 ``H×W×3`` arrays; missing ones are
    left out."""
    from PIL import Image

    out: dict[str, np.ndarray] = {}
    folder = Path(folder)
    if not folder.is_dir():
        return out
    for name in OVERLAYS:
        path = folder / f"{name}.png"
        if path.is_file():
            with Image.open(path) as im:
                out[name] = np.asarray(im.convert("RGB")).copy()
    return out


def _overlay_png(image: np.ndarray, height: int, width: int, nearest: bool) -> bytes:
    """An overlay resampled to the texture size (nearest for labels, so colours stay exact)."""
    t = torch.from_numpy(np.ascontiguousarray(image)).permute(2, 0, 1)[None].float() / 255
    if t.shape[-2:] != (height, width):
        mode = "nearest" if nearest else "bilinear"
        kw = {} if nearest else {"align_corners": False}
        t = torch.nn.functional.interpolate(t, size=(height, width), mode=mode, **kw)
    return _png8(t)


def read_viewer_data(path: str | Path) -> dict:
    """The JSON block embedded in a written viewer page (textures still base64)."""
    text = Path(path).read_text(encoding="utf-8")
    start = text.index('<script id="swatch-data" type="application/json">') + len(
        '<script id="swatch-data" type="application/json">'
    )
    end = text.index("</script>", start)
    return json.loads(text[start:end])


def viewer_html(
    svbrdf: Svbrdf,
    name: str = "material",
    *,
    max_size: int = DEFAULT_MAX_SIZE,
    light: tuple[float, float, float] = DEFAULT_LIGHT,
    intensity: float = INPUT_LIGHT_INTENSITY,
    exposure: float = 0.0,
    overlays: dict[str, np.ndarray] | None = None,
) -> str:
    """The viewer page as a string.

    Args:
        svbrdf: one material (batch 1).
        name: shown in the title.
        max_size: downsample so the longer side is at most this (keeps the page small);
            smaller materials are shown at their own size, never upsampled.
        light: initial point light position (world units; the plane spans [−1, 1]).
        intensity: light intensity I (the ambient input scene uses 5).
        exposure: initial exposure in EV.
        overlays: pictures to lay over the material on demand, by name (``assignment``,
            ``confidence``; uint8 ``H×W×3``, see :func:`read_overlays`), resampled to the
            textures' size.
    """
    if svbrdf.batch != 1:
        raise SwatchError(f"the viewer shows one material, got a batch of {svbrdf.batch}")
    if max_size < 2:
        raise SwatchError(f"--size must be at least 2, got {max_size}")
    m = svbrdf.detach().to("cpu", torch.float32)
    longest = max(m.width, m.height)
    if longest > max_size:
        scale = max_size / longest
        m = m.resize(max(1, round(m.height * scale)), max(1, round(m.width * scale)))
    textures = encode_viewer_textures(m)
    for key, image in (overlays or {}).items():
        if key not in OVERLAYS:
            raise SwatchError(f"unknown viewer overlay {key!r}; use one of {', '.join(OVERLAYS)}")
        textures[key] = _overlay_png(image, m.height, m.width, nearest=key == "assignment")
    data = {
        "name": name,
        "width": m.width,
        "height": m.height,
        "cameraDistance": CAMERA_DISTANCE,
        "light": [float(v) for v in light],
        "intensity": float(intensity),
        "exposure": float(exposure),
        "textures": {k: base64.b64encode(v).decode("ascii") for k, v in textures.items()},
        "overlays": [k for k in OVERLAYS if k in textures],
    }
    # "</" cannot appear inside a <script> element; JSON allows escaping the slash.
    blob = json.dumps(data, separators=(",", ":")).replace("</", "<\\/")
    template = (
        resources.files("swatch.export")
        .joinpath("templates/viewer.html")
        .read_text(encoding="utf-8")
    )
    title = name.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
    return template.replace("__SWATCH_TITLE__", title).replace("__SWATCH_DATA__", blob)


def write_viewer(svbrdf: Svbrdf, path: str | Path, *, force: bool = False, **kwargs) -> Path:
    """Write :func:`viewer_html` to ``path`` atomically (``force`` to overwrite)."""
    path = Path(path)
    if path.suffix.lower() not in (".html", ".htm"):
        raise SwatchError(
            "the viewer is an HTML page", path=path, fix="give -o a name ending in .html"
        )
    return write_bytes(path, viewer_html(svbrdf, **kwargs).encode("utf-8"), force=force)
