"""Zip archives: vendor layouts read like their folders; unsafe or oversized archives refused."""

from __future__ import annotations

import zipfile

import pytest
import torch

from swatch.errors import SwatchError
from swatch.export import export_material
from swatch.materials import load_exemplars_with_report, load_material, load_material_with_report
from swatch.readers.archive import ArchiveLimits, extract_zip

pytestmark = pytest.mark.usefixtures("single_thread")


def _zip(path, folder, prefix=""):
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for f in sorted(folder.rglob("*")):
            if f.is_file():
                z.write(f, prefix + str(f.relative_to(folder)))
    return path


@pytest.mark.parametrize("prefix", ["", "Test_1K-PNG/"])
def test_ambientcg_zip_reads_like_its_folder(tmp_path, tmp_material, prefix):
    mat = tmp_material("ambientcg")
    archive = _zip(tmp_path / "Test_1K-PNG.zip", mat.path, prefix)
    m, report = load_material_with_report(archive)
    torch.testing.assert_close(m.normal, load_material(mat.path).normal)
    assert report.path == archive and report.layout == "ambientCG, from a zip archive"
    src = report.map("basecolor").file
    assert src.name == mat.files["color"] and str(src).startswith(str(archive))
    assert ("README.txt", "not an image") in report.ignored


@pytest.mark.filterwarnings("ignore:Removing bufferView")
def test_poly_haven_style_archives(tmp_path, tmp_material, make_relief, same_maps):
    pygltflib = pytest.importorskip("pygltflib")
    # glTF download: name.gltf + name.bin + textures/
    m = make_relief()
    glb = export_material(m, tmp_path / "wall.glb", "gltf", name="wall")
    doc = pygltflib.GLTF2.load(str(glb))
    folder = tmp_path / "wall_1k.gltf"
    (folder / "textures").mkdir(parents=True)
    doc.convert_images(pygltflib.ImageFormat.FILE, path=str(folder / "textures"))
    for img in doc.images:
        img.uri = f"textures/{img.uri}"
    doc.convert_buffers(pygltflib.BufferFormat.BINFILE)
    doc.save(str(folder / "wall_1k.gltf"))
    read, report = load_exemplars_with_report(_zip(tmp_path / "wall_1k.gltf.zip", folder))
    same_maps(read[0], m)
    assert report.layout == "glTF, from a zip archive"
    # Blender download: name.blend beside textures/ — the texture folder is read.
    mat = tmp_material("polyhaven")
    blend = tmp_path / "blend"
    (blend / "textures").mkdir(parents=True)
    (blend / "Test_1k.blend").write_bytes(b"BLENDER-v300")
    for f in mat.path.iterdir():
        (blend / "textures" / f.name).write_bytes(f.read_bytes())
    m2, report2 = load_material_with_report(_zip(tmp_path / "blend.zip", blend))
    torch.testing.assert_close(m2.diffuse, load_material(mat.path).diffuse)


@pytest.mark.parametrize("member", ["../evil.png", "/abs/evil.png", "a/../../evil.png", "C:/x.png"])
def test_unsafe_member_paths_are_refused(tmp_path, member):
    archive = tmp_path / "evil.zip"
    with zipfile.ZipFile(archive, "w") as z:
        z.writestr(member, b"x")
    with pytest.raises(SwatchError, match="unsafe path") as e:
        load_material_with_report(archive)
    assert "evil.zip" in str(e.value) and "\n" not in str(e.value)
    assert not (tmp_path / "evil.png").exists()


def test_size_and_count_limits(tmp_path):
    archive = tmp_path / "bomb.zip"
    with zipfile.ZipFile(archive, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("a.png", b"\0" * 1_000_000)  # compresses to about 1 kB
        z.writestr("b.png", b"\0" * 10)
    dest = tmp_path / "out"
    dest.mkdir()
    with pytest.raises(SwatchError, match="unpacks to .* more than"):
        extract_zip(archive, dest, ArchiveLimits(max_total_bytes=500_000))
    with pytest.raises(SwatchError, match="2 members, more than the 1 allowed"):
        extract_zip(archive, dest, ArchiveLimits(max_members=1))
    assert extract_zip(archive, dest) == ["a.png", "b.png"]


def test_broken_empty_and_ambiguous_archives(tmp_path, tmp_material):
    bad = tmp_path / "broken.zip"
    bad.write_bytes(b"PK\x03\x04 not really")
    with pytest.raises(
        SwatchError, match=r"broken\.zip: is not a readable zip archive.*re-download"
    ):
        load_exemplars_with_report(bad)
    empty = tmp_path / "empty.zip"
    zipfile.ZipFile(empty, "w").close()
    with pytest.raises(SwatchError, match="archive is empty"):
        load_material_with_report(empty)
    two = tmp_path / "two"
    for name in ("a", "b"):
        mat = tmp_material("generic")
        (two / name).mkdir(parents=True)
        for f in mat.path.iterdir():
            (two / name / f.name).write_bytes(f.read_bytes())
    with pytest.raises(SwatchError, match=r"several materials \(a, b\).*pass one material folder"):
        load_material_with_report(_zip(tmp_path / "two.zip", two))
    # An error about a file inside names the archive, not the temporary folder.
    mat = tmp_material("generic")
    (mat.path / "normal.png").write_bytes(b"\x89PNG broken")
    with pytest.raises(SwatchError, match=r"one\.zip/normal\.png: file is truncated") as e:
        load_material_with_report(_zip(tmp_path / "one.zip", mat.path))
    assert "swatch-zip-" not in str(e.value)
