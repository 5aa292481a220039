"""A document reads only what it contains: every format refuses a reference that escapes it.

Each test plants a readable image *outside* the document and a reference to it (``..``, an
absolute path, a symbolic link), so that a reader which followed it would succeed; the read must
instead fail with one line naming the document and the reference.
"""

from __future__ import annotations

import json
import os
import urllib.parse
import zipfile
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from swatch.errors import SwatchError
from swatch.export import export_material
from swatch.readers import load_material_with_report
from swatch.readers.containment import archive_root, contained

pytestmark = pytest.mark.usefixtures("single_thread")


def _png(path: Path, value: int = 128) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.full((8, 8, 3), value, np.uint8)).save(path)
    return path


def _gltf(folder: Path, uri: str, name: str = "wall.gltf") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    doc = {
        "asset": {"version": "2.0"},
        "materials": [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}],
        "textures": [{"source": 0}],
        "images": [{"uri": uri}],
    }
    (folder / name).write_text(json.dumps(doc))
    return folder / name


_MTLX = """<?xml version="1.0"?>
<materialx version="1.38"{prefix}>
  <standard_surface name="S" type="surfaceshader">
    <input name="base_color" type="color3" nodename="color" />
  </standard_surface>
  <surfacematerial name="M" type="material">
    <input name="surfaceshader" type="surfaceshader" nodename="S" />
  </surfacematerial>
  <image name="color" type="color3">
    <input name="file" type="filename" value="{uri}" colorspace="srgb_texture" />
  </image>
</materialx>
"""

_USDA = """#usda 1.0
def Material "M"
{{
    token outputs:surface.connect = </M/S.outputs:surface>
    def Shader "S"
    {{
        uniform token info:id = "UsdPreviewSurface"
        color3f inputs:diffuseColor.connect = </M/T.outputs:rgb>
        token outputs:surface
    }}
    def Shader "T"
    {{
        uniform token info:id = "UsdUVTexture"
        asset inputs:file = @{uri}@
        float3 outputs:rgb
    }}
}}
"""


def _mtlx(folder: Path, uri: str, prefix: str = "") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    attr = f' fileprefix="{prefix}"' if prefix else ""
    (folder / "wall.mtlx").write_text(_MTLX.format(uri=uri, prefix=attr))
    return folder / "wall.mtlx"


def _usda(folder: Path, uri: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "wall.usda").write_text(_USDA.format(uri=uri))
    return folder / "wall.usda"


def _refused(path: Path, ref: str) -> str:
    with pytest.raises(SwatchError) as e:
        load_material_with_report(path)
    line = str(e.value)
    assert "\n" not in line and "outside its own folder" in line, line
    assert ref in line, line
    assert "swatch-zip-" not in line and "swatch-usdz-" not in line, line  # no temporary path
    return line


@pytest.fixture
def secret(tmp_path) -> Path:
    """A readable image outside every document: following a reference to it would succeed."""
    return _png(tmp_path / "private" / "secret.png", 200)


# ---------------------------------------------------------------------- the helper
def test_contained_resolves_dot_dot_links_and_absolute_paths(tmp_path, secret):
    doc = tmp_path / "doc" / "wall.gltf"
    _png(tmp_path / "doc" / "textures" / "c.png")
    assert contained("textures/c.png", doc) == tmp_path / "doc" / "textures" / "c.png"
    assert contained("textures/../textures/c.png", doc).name == "c.png"
    for ref in ("../private/secret.png", str(secret), "textures/../../private/secret.png"):
        with pytest.raises(SwatchError, match="outside its own folder"):
            contained(ref, doc)
    os.symlink(secret, tmp_path / "doc" / "textures" / "link.png")
    with pytest.raises(SwatchError, match=r"wall\.gltf: refers to .*link\.png"):
        contained("textures/link.png", doc)
    with pytest.raises(SwatchError, match="empty or invalid"):
        contained("a\x00b", doc)
    # Inside an extracted archive, the whole archive is the document's folder.
    with archive_root(tmp_path):
        assert contained("../private/secret.png", doc) == doc.parent / "../private/secret.png"
    with pytest.raises(SwatchError):
        contained("../private/secret.png", doc)  # and only while it is read


# ---------------------------------------------------------------------- per format
@pytest.mark.parametrize("how", ["dot-dot", "absolute", "link"])
def test_gltf_image_outside_is_refused(tmp_path, secret, how):
    pytest.importorskip("pygltflib")
    folder = tmp_path / "doc"
    if how == "link":
        folder.mkdir()
        os.symlink(secret, folder / "c.png")
        uri = "c.png"
    else:
        uri = "../private/secret.png" if how == "dot-dot" else urllib.parse.quote(str(secret))
    _refused(_gltf(folder, uri), uri if how != "absolute" else "secret.png")


def test_gltf_buffer_outside_is_refused(tmp_path, secret):
    pytest.importorskip("pygltflib")
    folder = tmp_path / "doc"
    folder.mkdir()
    doc = {
        "asset": {"version": "2.0"},
        "buffers": [{"uri": "../private/secret.png", "byteLength": 8}],
        "bufferViews": [{"buffer": 0, "byteLength": 8}],
        "images": [{"bufferView": 0, "mimeType": "image/png"}],
        "textures": [{"source": 0}],
        "materials": [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}],
    }
    (folder / "wall.gltf").write_text(json.dumps(doc))
    _refused(folder / "wall.gltf", "../private/secret.png")


@pytest.mark.parametrize("how", ["dot-dot", "absolute"])
def test_gltf_in_a_zip_may_not_leave_the_archive(tmp_path, secret, how):
    pytest.importorskip("pygltflib")
    uri = "../../private/secret.png" if how == "dot-dot" else urllib.parse.quote(str(secret))
    doc = _gltf(tmp_path / "pkg", uri)
    archive = tmp_path / "wall.zip"
    with zipfile.ZipFile(archive, "w") as z:
        z.write(doc, "Wall/wall.gltf")
    line = _refused(archive, "secret.png")
    assert line.startswith(f"{archive}/Wall/wall.gltf: refers to an image")


@pytest.mark.parametrize("how", ["dot-dot", "absolute", "fileprefix"])
def test_mtlx_texture_outside_is_refused(tmp_path, secret, how):
    pytest.importorskip("MaterialX")
    uri = {"dot-dot": "../private/secret.png", "absolute": str(secret)}.get(how, "secret.png")
    prefix = f"{secret.parent}/" if how == "fileprefix" else ""
    _refused(_mtlx(tmp_path / "doc", uri, prefix), "secret.png")


def test_mtlx_include_outside_is_refused(tmp_path, secret):
    pytest.importorskip("MaterialX")
    outside = _mtlx(tmp_path / "private", "secret.png")
    folder = tmp_path / "doc"
    folder.mkdir()
    (folder / "wall.mtlx").write_text(
        '<?xml version="1.0"?>\n<materialx version="1.38" '
        'xmlns:xi="http://www.w3.org/2001/XInclude">\n'
        f'  <xi:include href="../private/{outside.name}" />\n</materialx>\n'
    )
    _refused(folder / "wall.mtlx", "../private/wall.mtlx")


@pytest.mark.parametrize("how", ["dot-dot", "absolute"])
def test_usd_texture_outside_is_refused(tmp_path, secret, how):
    pytest.importorskip("pxr")
    uri = "../private/secret.png" if how == "dot-dot" else str(secret)
    _refused(_usda(tmp_path / "doc", uri), "secret.png")


def test_usd_sublayer_outside_is_refused(tmp_path, secret):
    pytest.importorskip("pxr")
    _usda(tmp_path / "private", "secret.png")
    folder = tmp_path / "doc"
    folder.mkdir()
    (folder / "wall.usda").write_text("#usda 1.0\n(\n    subLayers = [@../private/wall.usda@]\n)\n")
    _refused(folder / "wall.usda", "../private/wall.usda")


def test_usdz_texture_outside_the_package_is_refused(tmp_path, secret):
    pytest.importorskip("pxr")
    layer = _usda(tmp_path / "src", str(secret))
    usdz = tmp_path / "wall.usdz"
    with zipfile.ZipFile(usdz, "w") as z:  # usdz members are stored, not deflated
        z.write(layer, "wall.usda")
    line = _refused(usdz, "secret.png")
    assert line.startswith(f"{usdz}/wall.usda: ")


def test_export_manifest_file_outside_is_refused(tmp_path, secret, make_relief):
    out = export_material(make_relief(), tmp_path / "unreal", "unreal", name="wall")
    manifest = json.loads((out / "export.json").read_text())
    first = next(iter(manifest["textures"].values()))
    first["file"] = "../private/secret.png"
    (out / "export.json").write_text(json.dumps(manifest))
    _refused(out, "../private/secret.png")


def test_zip_member_through_a_linked_folder_is_refused(tmp_path, secret):
    from swatch.readers.archive import extract_zip

    archive = tmp_path / "a.zip"
    with zipfile.ZipFile(archive, "w") as z:
        z.writestr("textures/c.png", b"x")
    dest = tmp_path / "dest"
    dest.mkdir()
    os.symlink(secret.parent, dest / "textures")  # a folder in the way that leads outside
    with pytest.raises(
        SwatchError, match=r"a\.zip: archive member 'textures/c\.png' has an unsafe"
    ):
        extract_zip(archive, dest)
    assert not (secret.parent / "c.png").exists()
