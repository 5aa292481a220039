"""Texture encoding (PNG 8/16, JPEG, EXR), the PNG16 reader, and export folders."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from swatch.color import linear_to_srgb
from swatch.errors import SwatchError
from swatch.export.textures import (
    MANIFEST_NAME,
    atomic_dir,
    check_texture_format,
    encode_texture,
)
from swatch.outputs import write_bytes
from swatch.readers.decode import read_texture

pytestmark = pytest.mark.usefixtures("single_thread")


def _ramp(c: int, h: int = 9, w: int = 13, seed: int = 0) -> torch.Tensor:
    return torch.rand(1, c, h, w, generator=torch.Generator().manual_seed(seed))


@pytest.mark.parametrize("channels", [1, 3, 4])
@pytest.mark.parametrize("bits", [8, 16])
def test_png_roundtrip_is_exact_to_the_quantisation(tmp_path, channels, bits):
    x = _ramp(channels)
    p = write_bytes(tmp_path / "t.png", encode_texture(x, "png", bits, "linear"))
    y = read_texture(p)
    levels = 2**bits - 1
    assert y.shape == x.shape
    # Exactly the nearest level: decoding a 16-bit file as 8-bit would fail this by far.
    assert torch.equal(torch.round(y * levels), torch.round(x * levels))


def test_srgb_encoding_applies_the_curve_to_colour_not_alpha(tmp_path):
    x = _ramp(4)
    p = write_bytes(tmp_path / "t.png", encode_texture(x, "png", 16, "srgb"))
    raw = read_texture(p, colorspace="linear")
    assert torch.allclose(raw[:, :3], linear_to_srgb(x[:, :3]), atol=1 / 65535)
    assert torch.allclose(raw[:, 3:], x[:, 3:], atol=1 / 65535)
    back = read_texture(p, colorspace="srgb")
    assert torch.allclose(back, x, atol=2e-4)


def test_jpeg_is_close_and_refuses_alpha(tmp_path):
    x = torch.full((1, 3, 16, 16), 0.5)
    p = write_bytes(tmp_path / "t.jpg", encode_texture(x, "jpg", 8, "linear"))
    assert (read_texture(p) - x).abs().max() < 2 / 255
    with pytest.raises(SwatchError, match="alpha"):
        encode_texture(_ramp(4), "jpg", 8, "linear")


@pytest.mark.parametrize("bits,tol", [(16, 1e-3), (32, 1e-7)])
def test_exr_is_linear_float(tmp_path, bits, tol):
    pytest.importorskip("OpenEXR")
    x = _ramp(3)
    p = write_bytes(tmp_path / "t.exr", encode_texture(x, "exr", bits, "linear"))
    assert (read_texture(p) - x).abs().max() < tol
    g = write_bytes(tmp_path / "g.exr", encode_texture(_ramp(1), "exr", bits, "linear"))
    assert read_texture(g).shape == (1, 1, 9, 13)


@pytest.mark.parametrize("fmt,bits", [("jpg", 16), ("png", 32), ("exr", 8), ("tga", 8)])
def test_impossible_format_and_depth(fmt, bits):
    with pytest.raises(SwatchError):
        check_texture_format(fmt, bits)


def test_atomic_dir_leaves_nothing_on_failure(tmp_path):
    target = tmp_path / "out"
    with pytest.raises(RuntimeError), atomic_dir(target) as tmp:
        (tmp / "half.png").write_bytes(b"x")
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_atomic_dir_replaces_only_earlier_exports(tmp_path):
    target = tmp_path / "out"
    with atomic_dir(target) as tmp:
        (tmp / MANIFEST_NAME).write_text("{}")
        (tmp / "old.png").write_bytes(b"x")
    with pytest.raises(SwatchError, match="--force"), atomic_dir(target):
        pass
    with atomic_dir(target, force=True) as tmp:
        (tmp / MANIFEST_NAME).write_text("{}")
    assert sorted(p.name for p in target.iterdir()) == [MANIFEST_NAME]
    # An unrelated folder is never replaced, even with force (think `-o .`).
    precious = tmp_path / "precious"
    precious.mkdir()
    (precious / "thesis.tex").write_text("x")
    with pytest.raises(SwatchError, match="not a swatch export"), atomic_dir(precious, force=True):
        pass
    assert (precious / "thesis.tex").exists()


def test_reader_handles_pillow_written_files(tmp_path):
    from PIL import Image

    a = (np.arange(60, dtype=np.uint8).reshape(5, 4, 3) * 4).astype(np.uint8)
    Image.fromarray(a).save(tmp_path / "p.png")
    t = read_texture(tmp_path / "p.png")
    assert torch.equal(
        torch.round(t[0].permute(1, 2, 0) * 255).to(torch.uint8), torch.from_numpy(a)
    )
    with pytest.raises(SwatchError, match="not found"):
        read_texture(tmp_path / "missing.png")


@pytest.mark.parametrize(
    "fmt,module",
    [("mtlx", "MaterialX"), ("usd", "pxr"), ("gltf", "pygltflib")],
)
def test_missing_optional_package_names_the_extra(tmp_path, monkeypatch, material, fmt, module):
    import sys

    from swatch.export import export_material

    monkeypatch.setitem(sys.modules, module, None)  # makes `import module` raise ImportError
    with pytest.raises(SwatchError, match=r"pip install 'swatch\[export\]'"):
        export_material(material, tmp_path / "out", fmt)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("interlace", [False, True])
@pytest.mark.parametrize("filters", [(3,), (4,), (4, 3, 2, 1, 0)])
@pytest.mark.parametrize("channels", [1, 2, 3, 4])
def test_reader_keeps_16_bits_of_files_from_other_software(
    tmp_path, reference_png16, channels, filters, interlace
):
    # Average/Paeth filters and interlacing, as other tools write them: still every bit.
    a = np.random.default_rng(channels).integers(0, 65536, (10, 7, channels), dtype=np.uint16)
    p = tmp_path / "t.png"
    p.write_bytes(reference_png16(a, filters, interlace))
    t = read_texture(p)
    assert t.shape == (1, channels, 10, 7)
    assert torch.equal(
        torch.round(t[0].permute(1, 2, 0) * 65535).to(torch.int32),
        torch.from_numpy(a.astype(np.int32)),
    )
