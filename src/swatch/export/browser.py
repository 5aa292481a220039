"""Drive a viewer page in headless Chromium (tests and README screenshots).

Uses the system Chromium (Debian package ``chromium``) through Playwright; no browser is
downloaded. WebGL2 runs on SwiftShader, Chromium's CPU renderer, so no GPU is needed.
"""

from __future__ import annotations

import base64
import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from swatch.errors import SwatchError
from swatch.extras import require

# Headless, offline and reproducible: no first-run UI, no background network traffic (the
# machine has no network), and WebGL on SwiftShader through ANGLE.
CHROMIUM_ARGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--use-gl=angle",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
)
_CANDIDATES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


def chromium_executable() -> str | None:
    """The system Chromium (``$SWATCH_CHROMIUM`` first), or ``None``."""
    env = os.environ.get("SWATCH_CHROMIUM")
    if env:
        return env if Path(env).is_file() else None
    for name in _CANDIDATES:
        found = shutil.which(name)
        if found:
            return found
    return None


class ViewerPage:
    """A loaded viewer page: set the light, exposure and view mode, read the pixels."""

    def __init__(self, page) -> None:
        self.page = page
        self.errors: list[str] = []
        page.on("pageerror", lambda e: self.errors.append(str(e)))

    def load(self, path: str | Path, timeout_ms: int = 30_000) -> None:
        self.page.goto(Path(path).resolve().as_uri())
        self.page.wait_for_function("window.swatchViewer !== undefined", timeout=timeout_ms)
        self.page.evaluate("swatchViewer.ready")
        if self.errors:
            raise SwatchError(f"viewer page failed: {self.errors[0]}", path=path)

    def set_light(self, position: tuple[float, float, float]) -> None:
        self.page.evaluate("p => swatchViewer.setLight(p)", [float(v) for v in position])

    def set_exposure(self, ev: float) -> None:
        self.page.evaluate("e => swatchViewer.setExposure(e)", float(ev))

    def set_mode(self, mode: int) -> None:
        self.page.evaluate("m => swatchViewer.setMode(m)", int(mode))

    def set_overlay(self, overlay: int) -> None:
        """0 none, 1 the assignment, 2 the confidence, mixed half and half over the view."""
        self.page.evaluate("o => swatchViewer.setOverlay(o)", int(overlay))

    def renderer(self) -> str:
        return self.page.evaluate("swatchViewer.renderer()")

    def pixels(self) -> np.ndarray:
        """The canvas as uint8 ``[H, W, 3]`` (sRGB), top row first."""
        w, h = self.page.evaluate("[swatchViewer.width, swatchViewer.height]")
        raw = base64.b64decode(self.page.evaluate("swatchViewer.readPixels()"))
        return np.frombuffer(raw, np.uint8).reshape(h, w, 4)[..., :3].copy()


@contextlib.contextmanager
def chromium_page(width: int = 1100, height: int = 760) -> Iterator[ViewerPage]:
    """A fresh headless Chromium (own empty profile) with one page, closed afterwards."""
    exe = chromium_executable()
    if exe is None:
        raise SwatchError(
            "Chromium not found", fix="apt-get install chromium (or set SWATCH_CHROMIUM)"
        )
    require("playwright", "export", "the browser check")
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory(prefix="swatch-chromium-") as profile, sync_playwright() as pw:
        ctx = pw.chromium.launch_persistent_context(
            profile,
            executable_path=exe,
            headless=True,
            args=list(CHROMIUM_ARGS),
            viewport={"width": width, "height": height},
        )
        try:
            yield ViewerPage(ctx.new_page())
        finally:
            ctx.close()
