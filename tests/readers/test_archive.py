"""Zip archives: vendor layouts read like their folders; unsafe or oversized archives refused."""

from __future__ import annotations

import zipfile

import pytest
import torch

from swatch.errors import SwatchError
from swatch.export import export_material
from swatch.readers import load_exemplars_with_report, load_material, load_material_with_report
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


def _one_line(e: pytest.ExceptionInfo, archive) -> str:
    line = str(e.value)
    assert line.startswith(f"{archive}: ") and "\n" not in line, line
    assert "swatch-zip-" not in line, line  # the archive as given, not the temporary folder
    return line


def test_encrypted_member_is_one_line(tmp_path, tmp_material):
    mat = tmp_material("generic")
    archive = _zip(tmp_path / "locked.zip", mat.path)
    data = bytearray(archive.read_bytes())
    # Set the "encrypted" flag of every member (local and central headers): what a
    # password-protected archive carries, and what zipfile refuses with a RuntimeError.
    for sig, offset in ((b"PK\x03\x04", 6), (b"PK\x01\x02", 8)):
        at = data.find(sig)
        while at >= 0:
            data[at + offset] |= 1
            at = data.find(sig, at + 4)
    archive.write_bytes(bytes(data))
    with pytest.raises(SwatchError, match="is encrypted — extract it with its password") as e:
        load_material_with_report(archive)
    _one_line(e, archive)


def test_member_name_longer_than_the_file_system_allows(tmp_path, tmp_material):
    mat = tmp_material("generic")
    archive = tmp_path / "long.zip"
    with zipfile.ZipFile(archive, "w") as z:
        for f in mat.path.iterdir():
            z.write(f, "m/" + "x" * 300 + f.name)
    with pytest.raises(SwatchError, match=r"cannot be extracted \(File name too long\)") as e:
        load_material_with_report(archive)
    line = _one_line(e, archive)
    assert len(line) < 400, line  # the 300-character name is quoted in short


def test_a_member_that_inflates_like_a_bomb_is_refused(tmp_path):
    archive = tmp_path / "bomb.zip"
    with zipfile.ZipFile(archive, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("basecolor.png", b"\0" * 8_000_000)  # ≈ 1000:1
    dest = tmp_path / "out"
    dest.mkdir()
    with pytest.raises(SwatchError, match="inflates more than 100 times"):
        extract_zip(archive, dest, ArchiveLimits(max_ratio=100))
    (tmp_path / "out2").mkdir()
    assert extract_zip(archive, tmp_path / "out2") == ["basecolor.png"]  # the default allows it
