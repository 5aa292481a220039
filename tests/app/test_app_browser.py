"""``swatch app`` in headless Chromium (Playwright, the system Chromium): drop a photo and two
exemplars (a folder as .zip and a .glb), paint a region, run a small transfer, switch the
viewer's overlay, export a .glb and check the download with the Khronos validator.

Skips when Chromium or Playwright is missing (CI installs Debian's ``chromium``).
"""

from __future__ import annotations

import base64
import json
import shutil
import subprocess

import numpy as np
import pytest
import torch
from PIL import Image

from swatch.app.server import serve
from swatch.color import linear_to_srgb
from swatch.export.browser import chromium_executable
from swatch.maps import Svbrdf
from swatch.materials import save_material
from swatch.outputs import write_image
from swatch.regions.masks import PALETTE
from swatch.render import render_input
from swatch.synth.procedural import generate

pytestmark = pytest.mark.usefixtures("single_thread")


@pytest.fixture
def inputs(tmp_path):
    """photo.png (two materials side by side), bricks.zip (a folder) and paint.glb."""
    a, b = generate(3, 64), generate(6, 64)
    wall = Svbrdf(
        *(torch.cat([x, y], -1) for (_, x), (_, y) in zip(a.items(), b.items(), strict=True))
    )
    photo = render_input(wall, torch.Generator().manual_seed(0))
    files = {"photo": write_image(linear_to_srgb(photo[0]), tmp_path / "photo.png")}
    folder = save_material(a, tmp_path / "bricks")
    files["zip"] = shutil.make_archive(str(tmp_path / "bricks"), "zip", folder)
    pytest.importorskip("pygltflib")
    from swatch.export import export_material

    files["glb"] = export_material(b, tmp_path / "paint.glb", "gltf")
    return files


@pytest.fixture
def app_page(tmp_path):
    if chromium_executable() is None:
        pytest.skip("Chromium not installed (apt-get install chromium)")
    pytest.importorskip("playwright")
    from swatch.export.browser import chromium_page

    server = serve(tmp_path / "work")
    try:
        with chromium_page(width=1280, height=860) as viewer_page:
            page = viewer_page.page
            page.goto(server.url)
            page.wait_for_function("window.swatchApp !== undefined")
            page.evaluate("swatchApp.ready")
            yield page, server, viewer_page.errors
    finally:
        server.shutdown_jobs()
        server.shutdown()
        server.server_close()


def _drop(page, target: str, paths) -> None:
    """Drop files on an element as a user's drag and drop does (a DataTransfer of Files)."""
    files = [[p.name, base64.b64encode(p.read_bytes()).decode()] for p in map(_path, paths)]
    transfer = page.evaluate_handle(
        """(files) => {
          const dt = new DataTransfer();
          for (const [name, b64] of files) {
            const bytes = Uint8Array.from(atob(b64), (c) => c.charCodeAt(0));
            dt.items.add(new File([bytes], name));
          }
          return dt;
        }""",
        files,
    )
    page.dispatch_event(target, "drop", {"dataTransfer": transfer})


def _path(p):
    from pathlib import Path

    return Path(p)


def test_drop_paint_run_relight_export(app_page, inputs, tmp_path, gltf_validator):
    page, server, errors = app_page
    _drop(page, "#photo-drop", [inputs["photo"]])
    page.wait_for_function("document.getElementById('photo-info').textContent.includes('128×64')")
    _drop(page, "#exemplar-drop", [inputs["zip"], inputs["glb"]])
    page.wait_for_function("document.querySelectorAll('.brush').length === 3", timeout=60_000)
    info = page.inner_text("#info")
    assert info.count("layout:") == 2 and "error" not in info

    # Paint a stroke on the left with exemplar 1's brush, one on the far right with 2's.
    page.fill("#brush-size", "200")
    box = page.locator("#paint").bounding_box()
    for brush, xs in (("0", (0.05, 0.15, 0.25, 0.35)), ("1", (0.8, 0.9, 0.97))):
        page.click(f'.brush[data-brush="{brush}"]')
        page.mouse.move(box["x"] + xs[0] * box["width"], box["y"] + 0.2 * box["height"])
        page.mouse.down()
        for f in xs[1:]:
            page.mouse.move(box["x"] + f * box["width"], box["y"] + 0.6 * box["height"], steps=4)
        page.mouse.up()

    page.select_option("#method", "lookup")
    page.click("#run")
    page.wait_for_function(
        "['done', 'failed'].includes(document.getElementById('status').dataset.state)",
        timeout=180_000,
    )
    assert page.get_attribute("#status", "data-state") == "done", page.inner_text("#error")
    assert page.eval_on_selector("#progress", "p => p.value") == 1

    workspace = next(iter(server.app.workspaces.values()))
    regions = np.asarray(Image.open(workspace.regions).convert("RGB"))
    assert regions.shape == (64, 128, 3)
    left = regions[:, : 64 // 2].reshape(-1, 3)
    assert (left == PALETTE[0]).all(axis=1).mean() > 0.1  # painted red
    assert (regions[:, 68:78] == 0).all()  # black (swatch decides) where nothing is painted
    right = regions[:, 110:].reshape(-1, 3)
    assert (right == PALETTE[1]).all(axis=1).mean() > 0.1
    assert set(map(tuple, regions.reshape(-1, 3))) <= {(0, 0, 0), PALETTE[0], PALETTE[1]}
    meta = json.loads((workspace.folder / "runs/1/material/material.json").read_text())
    assert "--regions" in meta["metadata"]["command"]

    # The result opens in the viewer; the overlay changes its pixels.
    frame = page.frame_locator("#viewer")
    frame.locator("#view").wait_for()
    viewer = page.frame(url=lambda u: u.endswith("viewer.html"))
    viewer.wait_for_function("window.swatchViewer !== undefined")
    viewer.evaluate("swatchViewer.ready")
    before = viewer.evaluate("swatchViewer.readPixels()")
    page.select_option("#overlay", "1")
    assert viewer.evaluate("swatchViewer.overlays") == ["assignment", "confidence"]
    after = viewer.evaluate("swatchViewer.readPixels()")
    assert before != after

    page.select_option("#format", "gltf")
    with page.expect_download(timeout=120_000) as download:
        page.click("#export")
    glb = tmp_path / "download.glb"
    download.value.save_as(glb)
    assert glb.read_bytes()[:4] == b"glTF"
    proc = subprocess.run([*gltf_validator, str(glb)], capture_output=True, text=True, timeout=60)
    issues = json.loads(proc.stdout.splitlines()[0])["issues"]
    assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, issues["messages"]

    # Fix the regions (start from the result's assignment) and run again: a second run folder.
    page.click("#regions-from-result")
    page.click("#run")
    page.wait_for_function(
        "document.getElementById('viewer').src.includes('/runs/2/')", timeout=180_000
    )
    assert (workspace.folder / "runs/2/material/normal.png").is_file()
    assert (workspace.folder / "runs/1/material/normal.png").is_file()  # the first run is kept

    # A second tab is a workspace of its own: it starts empty and writes elsewhere.
    other = page.context.new_page()
    other.goto(server.url)
    other.wait_for_function("window.swatchApp !== undefined")
    other.evaluate("swatchApp.ready")
    assert other.evaluate("swatchApp.state.sid") != page.evaluate("swatchApp.state.sid")
    assert other.evaluate("swatchApp.state.doc.photo") is None
    assert errors == []
