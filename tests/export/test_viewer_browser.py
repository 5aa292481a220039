"""The WebGL viewer in headless Chromium against ``swatch.render`` (same light, same pixels).

Tolerance, in 8-bit sRGB levels, over all pixels and channels of each rendering:
mean |Δ| ≤ 0.1, 99.9th percentile ≤ 1, max ≤ 3. Measured on SwiftShader (Chromium 156): mean
≈ 0.001, max 1 — the viewer is the renderer up to rounding. Both sides shade the *same* 8-bit
textures (decoded from the page), so quantisation is not part of the error.

Skips when Chromium or Playwright is missing (CI installs Debian's ``chromium``).
"""

from __future__ import annotations

import base64

import numpy as np
import pytest
import torch

from swatch.color import linear_to_srgb
from swatch.export.browser import chromium_executable
from swatch.export.viewer import decode_viewer_textures, read_viewer_data, write_viewer
from swatch.render import PointLight, render_point_light

pytestmark = pytest.mark.usefixtures("single_thread")

MEAN_TOL, P999_TOL, MAX_TOL = 0.1, 1.0, 3.0
LIGHTS = [
    (0.5, -0.3, 1.6),  # off-axis, highlights on the smooth half
    (-1.2, 0.8, 1.5),  # grazing from the top left
    (0.0, 0.0, 2.75),  # collocated with the camera: mirror peaks on every flat texel
    (0.3, 0.2, 0.6),  # close: strong inverse-square falloff
]


@pytest.fixture(scope="module")
def page():
    if chromium_executable() is None:
        pytest.skip("Chromium not installed (apt-get install chromium)")
    pytest.importorskip("playwright")
    from swatch.export.browser import chromium_page

    with chromium_page() as p:
        yield p


def _reference(material, light, exposure=0.0) -> np.ndarray:
    with torch.no_grad():
        lin = render_point_light(
            material, PointLight(torch.tensor([[light]]), torch.full((1, 1, 1), 5.0))
        )[0, 0]
    enc = linear_to_srgb(lin * 2.0**exposure)
    return np.round(enc.permute(1, 2, 0).numpy() * 255)


def _errors(px: np.ndarray, ref: np.ndarray) -> tuple[float, float, float]:
    d = np.abs(px.astype(np.float64) - ref)
    return float(d.mean()), float(np.percentile(d, 99.9)), float(d.max())


@pytest.mark.parametrize("size", [(96, 128), (80, 80)])
def test_viewer_matches_the_renderer(tmp_path, make_material, page, size):
    h, w = size
    m = make_material(h=h, w=w, fits=False, seed=1)
    # Rough and very smooth texels side by side: the smooth ones make sharp, sensitive peaks.
    g = torch.Generator().manual_seed(2)
    m.roughness = 0.05 + 0.6 * torch.rand(1, 1, h, w, generator=g)
    path = write_viewer(m, tmp_path / "viewer.html", name="test")
    data = read_viewer_data(path)
    seen = decode_viewer_textures({k: base64.b64decode(v) for k, v in data["textures"].items()})
    page.load(path)
    page.set_exposure(0.0)
    report = []
    for light in LIGHTS:
        page.set_light(light)
        px = page.pixels()
        assert px.shape == (h, w, 3)
        mean, p999, worst = _errors(px, _reference(seen, light))
        report.append(f"light {light}: mean {mean:.4f}, p99.9 {p999:.1f}, max {worst:.0f}")
        assert mean <= MEAN_TOL and p999 <= P999_TOL and worst <= MAX_TOL, "\n".join(report)
    # The comparison can fail: the light moved by 2% of the plane is far outside the tolerance.
    moved = (light[0] + 0.04, light[1], light[2])
    assert _errors(px, _reference(seen, moved))[2] > 5 * MAX_TOL
    print(f"[{page.renderer()}]\n" + "\n".join(report))
    assert not page.errors


def test_exposure_and_map_views(tmp_path, make_material, page):
    m = make_material(h=64, w=64, fits=True, seed=3)
    path = write_viewer(m, tmp_path / "viewer.html")
    seen = decode_viewer_textures(
        {k: base64.b64decode(v) for k, v in read_viewer_data(path)["textures"].items()}
    )
    page.load(path)
    light = (0.4, 0.4, 2.0)
    page.set_light(light)
    page.set_exposure(-1.5)
    mean, _, worst = _errors(page.pixels(), _reference(seen, light, exposure=-1.5))
    assert mean <= MEAN_TOL and worst <= MAX_TOL
    page.set_exposure(0.0)
    page.set_mode(2)  # diffuse albedo, sRGB-encoded as stored
    diffuse = np.round(linear_to_srgb(seen.diffuse)[0].permute(1, 2, 0).numpy() * 255)
    assert _errors(page.pixels(), diffuse)[2] <= 1
    page.set_mode(1)  # the normal map as stored
    normal = np.round(((seen.normal[0] + 1) / 2).permute(1, 2, 0).numpy() * 255)
    assert _errors(page.pixels(), normal)[2] <= 1
    page.set_mode(0)


def test_mouse_moves_the_light(tmp_path, make_material, page):
    path = write_viewer(make_material(h=64, w=64), tmp_path / "viewer.html")
    page.load(path)
    canvas = page.page.locator("#view")
    box = canvas.bounding_box()
    before = page.pixels()
    page.page.mouse.move(box["x"] + box["width"] * 0.9, box["y"] + box["height"] * 0.9)
    page.page.wait_for_timeout(100)  # the page redraws on the next animation frame
    after = page.pixels()
    assert np.abs(after.astype(int) - before.astype(int)).mean() > 1
    light = page.page.evaluate("document.getElementById('light').textContent")
    assert light.startswith("light (")


def test_overlays_mix_half_and_half_over_the_view(tmp_path, make_material, page):
    from swatch.regions.masks import PALETTE

    h, w = 48, 64
    m = make_material(h=h, w=w, seed=4)
    # Two exemplars' colours in vertical bands, and a confidence ramp.
    assignment = np.zeros((h, w, 3), np.uint8)
    assignment[:, : w // 2] = PALETTE[0]
    assignment[:, w // 2 :] = PALETTE[1]
    ramp = np.round(np.linspace(0, 255, w)).astype(np.uint8)
    confidence = np.repeat(np.repeat(ramp[None, :, None], h, 0), 3, 2)
    path = write_viewer(
        m, tmp_path / "viewer.html", overlays={"assignment": assignment, "confidence": confidence}
    )
    page.load(path)
    assert page.page.evaluate("swatchViewer.overlays") == ["assignment", "confidence"]
    assert page.page.locator("#overlay-label").is_visible()
    page.set_mode(2)  # the diffuse view, so the expected mix is exact
    plain = page.pixels().astype(np.float64)
    for overlay, picture in ((1, assignment), (2, confidence)):
        page.set_overlay(overlay)
        mixed = page.pixels().astype(np.float64)
        expected = (plain + picture) / 2
        assert np.abs(mixed - expected).max() <= 1.0, overlay
        # The check can fail: the other overlay (or none) is far from this mix.
        assert np.abs(plain - expected).mean() > 10
    page.set_overlay(0)
    assert np.abs(page.pixels() - plain).max() == 0
    assert not page.errors


def test_overlay_menu_is_hidden_without_overlays(tmp_path, make_material, page):
    page.load(write_viewer(make_material(h=32, w=32), tmp_path / "viewer.html"))
    assert page.page.evaluate("swatchViewer.overlays") == []
    assert not page.page.locator("#overlay-label").is_visible()
    assert not page.errors


def test_menu_labels_fit_and_small_materials_are_enlarged(tmp_path, make_material, page):
    """Every option of the view and overlay menus fits its box (the text is not clipped), and
    a 64-px material is shown at least 512 px wide on screen while its canvas stays 64 px."""
    m = make_material(h=48, w=64)
    labels = np.zeros((48, 64, 3), np.uint8)
    path = write_viewer(m, tmp_path / "viewer.html", overlays={"assignment": labels})
    page.load(path)
    overflow = page.page.evaluate(
        """() => {
          const out = [];
          for (const id of ["mode", "overlay"]) {
            const sel = document.getElementById(id);
            const style = getComputedStyle(sel);
            const ctx = document.createElement("canvas").getContext("2d");
            ctx.font = `${style.fontSize} ${style.fontFamily}`;
            const room = sel.clientWidth - parseFloat(style.paddingLeft) - 24;  // 24: the arrow
            for (const o of sel.options) {
              const w = ctx.measureText(o.text).width;
              if (w > room) out.push(`${id}: ${o.text} (${w.toFixed(0)} > ${room.toFixed(0)} px)`);
            }
          }
          return out;
        }"""
    )
    assert overflow == []
    box = page.page.evaluate(
        "(() => { const r = view.getBoundingClientRect(); return [r.width, r.height]; })()"
    )
    assert box[0] >= 512 and abs(box[0] / box[1] - 64 / 48) < 0.02
    assert page.pixels().shape == (48, 64, 3)
