"""The front door: which reader takes which input, its errors, and that the convention override
reaches transfer."""

from __future__ import annotations

import sys

import numpy as np
import pytest
import torch
from PIL import Image

from swatch.errors import SwatchError
from swatch.export import export_material
from swatch.pipeline import _as_exemplars
from swatch.readers import (
    FOLDER_READER,
    READERS,
    STRIP_READER,
    find_document,
    load_exemplars,
    load_material,
    load_material_with_report,
    reader_for,
)

pytestmark = pytest.mark.usefixtures("single_thread")


def test_each_input_has_its_reader(tmp_path, tmp_material):
    mat = tmp_material("generic")
    assert reader_for(mat.path) is FOLDER_READER  # plain folder of maps
    assert reader_for(mat.path / mat.files["color"]) is STRIP_READER  # an image: a strip
    (mat.path / "wall.mtlx").write_text("<materialx/>")
    assert reader_for(mat.path) is FOLDER_READER  # it has a colour map, which wins
    doc_only = tmp_path / "doc_only"
    doc_only.mkdir()
    (doc_only / "a.usda").write_text("#usda 1.0\n")
    (doc_only / "b.gltf").write_text("{}")
    assert reader_for(doc_only).name == "folder of a document"
    assert find_document(doc_only).name == "b.gltf"
    (doc_only / "export.json").write_text("{}")
    assert reader_for(doc_only).name == "swatch export folder"
    for name, kind in [
        ("x.zip", "zip archive"),
        ("x.glb", "glTF"),
        ("x.mtlx", "MaterialX"),
        ("x.usdz", "USD"),
        ("x.sbsar", "file of another kind"),
        ("x.txt", "file of another kind"),
    ]:
        (tmp_path / name).write_bytes(b"?")
        assert reader_for(tmp_path / name).name == kind
    assert len({r.name for r in READERS}) == len(READERS)
    with pytest.raises(SwatchError, match=r"x\.sbsar: is a Substance archive"):
        load_material_with_report(tmp_path / "x.sbsar")
    with pytest.raises(SwatchError, match=r"x\.txt: is a \.txt file, which swatch does not read"):
        load_exemplars(tmp_path / "x.txt")
    with pytest.raises(SwatchError, match="normal_convention must be"):
        load_material_with_report(tmp_path / "x.glb", normal_convention="up")


def test_transfer_exemplars_take_the_override(tmp_path, make_relief):
    m = make_relief()
    out = export_material(m, tmp_path / "ue", "unreal", name="wall")
    (as_stated,) = _as_exemplars([out])
    (as_gl,) = _as_exemplars([out], normal_convention="gl")
    torch.testing.assert_close(as_stated.normal, m.normal, atol=2.1 / 255, rtol=0)
    torch.testing.assert_close(as_gl.normal[:, 1], -as_stated.normal[:, 1])
    assert torch.equal(load_material(out, normal_convention="dx").normal, as_stated.normal)


@pytest.mark.parametrize(
    ("module", "suffix", "package"),
    [
        ("MaterialX", ".mtlx", "materialx"),
        ("pxr", ".usda", "usd-core"),
        ("pxr", ".usdz", "usd-core"),
    ],
)
def test_missing_packages_name_the_extra(tmp_path, monkeypatch, module, suffix, package):
    doc = tmp_path / f"m{suffix}"
    if suffix == ".usdz":
        import zipfile

        with zipfile.ZipFile(doc, "w") as z:
            z.writestr("m.usda", "#usda 1.0\n")
    else:
        doc.write_text("x")
    monkeypatch.setitem(sys.modules, module, None)
    with pytest.raises(
        SwatchError, match=rf"'{package}', which is not installed — pip install 'swatch\[export\]'"
    ):
        load_material_with_report(doc)


@pytest.mark.parametrize("where", ["describe", "image"])
def test_whatever_a_parser_raises_is_one_line_naming_the_file(tmp_path, monkeypatch, where):
    """The reader boundary: an exception from deep inside a third-party parser (here planted
    in the glTF reader, and in the image decoder under it) names the file, never a traceback."""
    pytest.importorskip("pygltflib")
    import swatch.readers.assemble
    import swatch.readers.gltf

    def boom(*a, **k):
        raise IndexError("list index out of range")

    if where == "describe":
        monkeypatch.setattr(swatch.readers.gltf._Reader, "describe", boom)
    else:
        monkeypatch.setattr(swatch.readers.assemble, "read_image_with_info", boom)
    glb = export_material(load_material(_tiny(tmp_path)), tmp_path / "wall.glb", "gltf")
    import zipfile

    archive = tmp_path / "wall.zip"
    with zipfile.ZipFile(archive, "w") as z:
        z.write(glb, "wall.glb")
    for path, shown in ((glb, f"{glb}: "), (archive, f"{archive}/wall.glb: ")):
        with pytest.raises(SwatchError) as e:
            load_material_with_report(path)
        line = str(e.value)
        assert line.startswith(shown) and "IndexError: list index out of range" in line, line
        assert "swatch-" not in line, line  # no temporary folder


def _tiny(tmp_path):
    from swatch.materials import save_material
    from swatch.synth.procedural import generate

    return save_material(generate(3, 16), tmp_path / "tiny")


def test_documents_over_the_size_cap_are_refused_unread(tmp_path, monkeypatch):
    import swatch.readers

    monkeypatch.setattr(swatch.readers, "MAX_DOCUMENT_BYTES", 10)
    for name in ("wall.gltf", "wall.zip", "wall.usda"):
        (tmp_path / name).write_text("x" * 11)
        with pytest.raises(SwatchError, match=f"{name}: is larger than"):
            load_material_with_report(tmp_path / name)


def test_load_exemplars_folder(shared_data, check_material):
    folder = shared_data / "ambientcg_via_simonwadsack/onyx"
    if not folder.is_dir():
        pytest.skip(
            "onyx not in shared data — put the sample materials at ../shared/data beside the repository (or set SWATCH_TEST_DATA)"
        )
    (m,) = load_exemplars(folder, size=64)
    check_material(m)


def test_missing_path_and_file_instead_of_folder(tmp_path, tmp_material):
    with pytest.raises(SwatchError, match="no such material folder"):
        load_material(tmp_path / "nope")
    mat = tmp_material("generic")
    with pytest.raises(SwatchError, match="not a material folder"):
        load_material(mat.path / "albedo.png")
    with pytest.raises(SwatchError, match="no such exemplar"):
        load_exemplars(tmp_path / "nope")
    odd = tmp_path / "odd.png"
    Image.fromarray(np.zeros((24, 30, 3), np.uint8)).save(odd)
    with pytest.raises(SwatchError, match="not a Deschaintre strip"):
        load_exemplars(odd)  # 30 px wide: not four square tiles
    # 32x24 fits 3 rows of 8 px tiles, but its "normal" tiles are a colour map: refused.
    with pytest.raises(SwatchError, match="does not look like a normal map") as e:
        load_exemplars(mat.path / "albedo.png")
    assert "albedo.png" in str(e.value)
