"""Screenshots of the relightable viewer for the README (``docs/img/``), taken in headless Chromium.

Usage::

    python examples/make_viewer_screenshots.py                 # shared-data materials, else procedural
    python examples/make_viewer_screenshots.py --material DIR --material DIR2 --out docs/img

For each material it writes ``viewer_<name>.png`` (the whole page: canvas and controls, light
from the upper left) and ``viewer_<name>_lights.png`` (the canvas under four lights around the
material, showing the relief and highlights move). Needs Debian's ``chromium`` and
``pip install 'swatch[export]'``.
"""

from __future__ import annotations

import argparse
import io
import tempfile
from pathlib import Path

import numpy as np
import torch

from swatch.export.browser import chromium_page
from swatch.export.prepare import safe_name
from swatch.export.viewer import write_viewer
from swatch.outputs import write_bytes

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT / ".." / "shared" / "data"
DEFAULT_SHARED = (
    "ambientcg_via_renderer_rs/Bricks102_1K-JPG",
    "polyhaven_via_wirehouse/metal_plate_02",
)
STRIP_TILE = 256  # px per rendering in the four-light strip (keeps the README images small)
# Around the material at 55° from the normal, the input scene's distance (2.197).
STRIP_LIGHTS = [
    (1.80 * np.cos(a), 1.80 * np.sin(a), 1.26) for a in np.deg2rad([135.0, 45.0, -45.0, -135.0])
]
PAGE_LIGHT = (-1.1, 1.1, 1.55)


def _materials(args) -> list[tuple[str, object]]:
    from swatch.readers import load_material

    if args.material:
        return [
            (safe_name(Path(p).resolve().name), load_material(p, size=args.size))
            for p in args.material
        ]
    found = [SHARED / rel for rel in DEFAULT_SHARED if (SHARED / rel).is_dir()]
    if found:
        return [(safe_name(p.name), load_material(p, size=args.size)) for p in found]
    from swatch.synth.procedural import generate

    return [
        (f"procedural_{fam}", generate(seed, size=args.size, family=fam))
        for seed, fam in enumerate(("bricks", "wood"))
    ]


def _resize(arr: np.ndarray, long_side: int) -> np.ndarray:
    from PIL import Image

    im = Image.fromarray(arr)
    if max(im.size) > long_side:
        s = long_side / max(im.size)
        im = im.resize((round(im.width * s), round(im.height * s)), Image.Resampling.LANCZOS)
    return np.asarray(im)


def _png(arr: np.ndarray) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(arr).save(buf, format="PNG", optimize=True)
    return buf.getvalue()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--material", action="append", help="material folder (repeatable)")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "img")
    parser.add_argument("--size", type=int, default=512, help="texture size in the page")
    args = parser.parse_args()
    torch.set_num_threads(1)
    materials = _materials(args)
    with tempfile.TemporaryDirectory() as tmp, chromium_page(width=1100, height=600) as page:
        for name, svbrdf in materials:
            html = write_viewer(svbrdf, Path(tmp) / f"{name}.html", name=name, max_size=args.size)
            page.load(html)
            strip = []
            for light in STRIP_LIGHTS:
                page.set_light(light)
                strip.append(_resize(page.pixels(), STRIP_TILE))
            gap = np.full((strip[0].shape[0], 8, 3), 255, np.uint8)
            row = np.concatenate([x for img in strip for x in (img, gap)][:-1], axis=1)
            write_bytes(args.out / f"viewer_{name}_lights.png", _png(row), force=True)
            page.set_light(PAGE_LIGHT)
            shot = page.page.screenshot(full_page=True)
            write_bytes(args.out / f"viewer_{name}.png", shot, force=True)
            print(f"wrote {args.out / f'viewer_{name}.png'} and viewer_{name}_lights.png")


if __name__ == "__main__":
    main()
