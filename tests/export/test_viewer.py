"""The viewer page without a browser: self-contained, textures exact, options checked."""

from __future__ import annotations

import base64
import re

import pytest
import torch

from swatch.color import linear_to_srgb
from swatch.errors import SwatchError
from swatch.export.viewer import (
    decode_viewer_textures,
    encode_viewer_textures,
    read_viewer_data,
    viewer_html,
    write_viewer,
)
from swatch.render.geometry import CAMERA_DISTANCE

pytestmark = pytest.mark.usefixtures("single_thread")


def test_page_is_self_contained(tmp_path, material):
    html = viewer_html(material, name="<wall & co>")
    # No network access at view time: no remote scripts, styles, images or fetches.
    assert not re.search(r"https?://", html)
    assert not re.search(r"<(script|link|img)[^>]+(src|href)=", html)
    assert "<title>&lt;wall &amp; co&gt; — swatch viewer</title>" in html
    assert "__SWATCH_DATA__" not in html and "__SWATCH_TITLE__" not in html
    path = write_viewer(material, tmp_path / "v.html", name="x")
    data = read_viewer_data(path)
    assert (data["width"], data["height"]) == (64, 48)
    assert data["cameraDistance"] == CAMERA_DISTANCE
    assert set(data["textures"]) == {"normal", "diffuse", "roughness", "specular"}


def test_textures_decode_to_the_8bit_material(material):
    m = decode_viewer_textures(encode_viewer_textures(material))
    assert (
        float((linear_to_srgb(m.diffuse) - linear_to_srgb(material.diffuse)).abs().max())
        <= 0.51 / 255
    )
    assert float((m.roughness - material.roughness).abs().max()) <= 0.51 / 255
    assert float((m.normal * material.normal).sum(1).min()) > 0.9998
    m.validate()


def test_large_materials_are_resampled(material):
    big = material.resize(96, 128)
    data = read_viewer_data_from(viewer_html(big, max_size=64))
    assert (data["width"], data["height"]) == (64, 48)
    m = decode_viewer_textures({k: base64.b64decode(v) for k, v in data["textures"].items()})
    assert m.normal.shape == (1, 3, 48, 64)


def read_viewer_data_from(html: str) -> dict:
    import json

    start = html.index('type="application/json">') + len('type="application/json">')
    return json.loads(html[start : html.index("</script>", start)])


def test_script_breaking_names_are_escaped(material):
    html = viewer_html(material, name="</script><script>alert(1)</script>")
    data = read_viewer_data_from(html)
    assert data["name"] == "</script><script>alert(1)</script>"


def test_errors(tmp_path, material):
    with pytest.raises(SwatchError, match="html"):
        write_viewer(material, tmp_path / "v.png")
    write_viewer(material, tmp_path / "v.html")
    with pytest.raises(SwatchError, match="--force"):
        write_viewer(material, tmp_path / "v.html")
    with pytest.raises(SwatchError, match="one material"):
        viewer_html(material.map(lambda t: torch.cat([t, t])))


def test_overlays_are_read_from_a_transfer_folder_and_resampled(tmp_path, material):
    import numpy as np
    from PIL import Image

    from swatch.export.viewer import read_overlays
    from swatch.regions.masks import PALETTE

    assert read_overlays(tmp_path) == {}
    labels = np.zeros((24, 32, 3), np.uint8)  # half the material's size: resampled ×2
    labels[:, :16] = PALETTE[0]
    labels[:, 16:] = PALETTE[2]
    Image.fromarray(labels).save(tmp_path / "assignment.png")
    Image.fromarray(np.full((24, 32), 200, np.uint8)).save(tmp_path / "confidence.png")
    overlays = read_overlays(tmp_path)
    assert set(overlays) == {"assignment", "confidence"}
    data = read_viewer_data_from(viewer_html(material, overlays=overlays))
    assert data["overlays"] == ["assignment", "confidence"]
    page_labels = np.asarray(
        Image.open(__import__("io").BytesIO(base64.b64decode(data["textures"]["assignment"])))
    )
    assert page_labels.shape[:2] == (48, 64)
    # Nearest resampling: only palette colours, none blended at the seam.
    colours = {tuple(c) for c in page_labels.reshape(-1, 3)}
    assert colours == {PALETTE[0], PALETTE[2]}
    with pytest.raises(SwatchError, match="unknown viewer overlay"):
        viewer_html(material, overlays={"heatmap": labels})
    assert read_viewer_data_from(viewer_html(material))["overlays"] == []


def test_view_shows_a_material_at_its_own_size(tmp_path, make_material, capsys, monkeypatch):
    """A small material is not upsampled to a fixed size; only sides above the cap shrink."""
    from swatch.cli import main
    from swatch.materials import save_material

    src = save_material(make_material(h=40, w=72), tmp_path / "small")
    page = tmp_path / "small.html"
    assert main(["view", str(src), "-o", str(page), "--no-open"]) == 0
    data = read_viewer_data(page)
    assert (data["width"], data["height"]) == (72, 40)
    assert "(72x40)" in capsys.readouterr().out
    monkeypatch.setattr("swatch.export.viewer.DEFAULT_MAX_SIZE", 36)  # a cap below the material
    assert main(["view", str(src), "-o", str(tmp_path / "capped.html"), "--no-open"]) == 0
    data = read_viewer_data(tmp_path / "capped.html")
    assert (data["width"], data["height"]) == (36, 20)


def test_viewer_never_upsamples(material):
    data = read_viewer_data_from(viewer_html(material, max_size=4096))
    assert (data["width"], data["height"]) == (material.width, material.height)
