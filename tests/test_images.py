"""Tests for photo/image file I/O in the swatch.images package (reading, orientation, guards, writing)."""

from __future__ import annotations

import io
import logging
import struct
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest
import tifffile
import torch
from PIL import Image, ImageOps

from swatch.color import linear_to_srgb, srgb_to_linear
from swatch.errors import SwatchError
from swatch.images.decode import MAX_SIDE, apply_orientation, read_image, read_image_with_info
from swatch.images.photo import load_photo
from swatch.images.png import decode_png16, encode_png16
from swatch.outputs import write_image

ROSEWOOD_NORMAL = (
    "polyhaven_via_robotlocomotion_models/rosewood_veneer1/rosewood_veneer1_nor_gl_1k.png"
)


pytestmark = pytest.mark.usefixtures("single_thread")


def _rgb8(h: int = 12, w: int = 17, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (h, w, 3), dtype=np.uint8)


def _u16(h: int, w: int, c: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 65536, (h, w, c), dtype=np.uint16)


def _one_line_naming(err: pytest.ExceptionInfo, path: Path) -> str:
    text = str(err.value)
    assert "\n" not in text
    assert path.name in text
    return text


def _png_header_only(path: Path, width: int, height: int) -> Path:
    """A PNG whose header claims ``width``×``height`` (the pixel data is a tiny stub)."""

    def chunk(tag: bytes, payload: bytes) -> bytes:
        return (
            struct.pack(">I", len(payload))
            + tag
            + payload
            + struct.pack(">I", zlib.crc32(tag + payload))
        )

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    data = (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", ihdr)
        + chunk(b"IDAT", zlib.compress(b"\0" * 64))
        + chunk(b"IEND", b"")
    )
    path.write_bytes(data)
    return path


# ---------------------------------------------------------------------- reading: values
def test_read_8bit_png_exact(tmp_path):
    a = _rgb8()
    Image.fromarray(a).save(tmp_path / "a.png")
    arr, info = read_image_with_info(tmp_path / "a.png")
    assert arr.dtype == np.float32 and arr.shape == (12, 17, 3)
    np.testing.assert_array_equal(arr, a.astype(np.float32) / 255)
    assert (info.bits, info.is_float, info.had_alpha, info.format) == (8, False, False, "PNG")


@pytest.mark.parametrize("channels", [1, 2, 3, 4])
def test_read_16bit_png_keeps_precision(tmp_path, channels):
    a = _u16(9, 13, channels, seed=channels)
    path = tmp_path / "a16.png"
    path.write_bytes(encode_png16(a))
    arr, info = read_image_with_info(path)
    expected = a[..., : 3 if channels >= 3 else 1].astype(np.float32) / 65535
    np.testing.assert_array_equal(arr, expected)
    assert info.bits == 16
    assert info.had_alpha == (channels in (2, 4))


def test_read_16bit_gray_png_written_by_pillow(tmp_path):
    a = _u16(10, 11, 1)[..., 0]
    Image.fromarray(a).save(
        tmp_path / "g16.png"
    )  # Pillow writes I;16 itself: an independent encoder
    arr, info = read_image_with_info(tmp_path / "g16.png")
    assert info.bits == 16
    np.testing.assert_array_equal(arr[..., 0], a.astype(np.float32) / 65535)


@pytest.mark.parametrize("interlace", [False, True])
@pytest.mark.parametrize("filters", [(0,), (1,), (2,), (3,), (4,), (4, 3, 2, 1, 0)])
@pytest.mark.parametrize("channels", [1, 2, 3, 4])
def test_16bit_png_every_filter_and_interlacing(
    tmp_path, reference_png16, channels, filters, interlace
):
    a = _u16(11, 13, channels, seed=7 * channels + len(filters))
    path = tmp_path / "f.png"
    path.write_bytes(reference_png16(a, filters, interlace))
    arr, info = read_image_with_info(path)
    keep = 3 if channels >= 3 else 1
    np.testing.assert_array_equal(arr, a[..., :keep].astype(np.float32) / 65535)
    assert info.bits == 16 and info.had_alpha == (channels in (2, 4))
    assert info.mode == {1: "I;16", 2: "LA;16", 3: "RGB;16", 4: "RGBA;16"}[channels]
    # The one decoder, as the exporters call it: every sample back, alpha kept.
    np.testing.assert_array_equal(decode_png16(path.read_bytes()), a)


def test_encode_png16_is_read_back_by_an_independent_decoder(reference_png16):
    # Pillow keeps the high byte of each 16-bit RGB sample: our writer's file must agree.
    a = _u16(9, 12, 3, seed=5)
    with Image.open(io.BytesIO(encode_png16(a))) as im:
        high = np.asarray(im.convert("RGB"))
    np.testing.assert_array_equal(high, (a >> 8).astype(np.uint8))
    assert decode_png16(reference_png16(a, (0,), False)).tobytes() == a.tobytes()


def test_decode_png16_leaves_other_files_and_refuses_corrupt_ones():
    buf = io.BytesIO()
    Image.fromarray(_rgb8()).save(buf, format="PNG")
    assert decode_png16(buf.getvalue()) is None  # 8-bit: Pillow's
    assert decode_png16(b"not a png at all, but long enough to have a header") is None
    data = encode_png16(_u16(16, 16, 3))
    with pytest.raises(ValueError, match="corrupt 16-bit PNG"):
        decode_png16(data[: len(data) // 2])


def test_truncated_16bit_png_is_one_line_error(tmp_path):
    data = encode_png16(_u16(64, 64, 3))
    path = tmp_path / "cut16.png"
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(SwatchError, match="truncated or not an image") as e:
        read_image(path)
    _one_line_naming(e, path)


@pytest.mark.parametrize("orientation", range(1, 9))
def test_16bit_png_exif_orientation_matches_pillow(tmp_path, orientation):
    # Pillow cannot hold 16-bit RGB, so ImageOps.exif_transpose cannot orient these pixels:
    # one orientation code serves every decoder. Compare the high bytes with Pillow's view.
    a = _u16(6, 10, 3, seed=orientation)
    exif = Image.Exif()
    exif[0x0112] = orientation
    data = encode_png16(a)
    payload = exif.tobytes()
    exif_chunk = struct.pack(">I", len(payload)) + b"eXIf" + payload
    exif_chunk += struct.pack(">I", zlib.crc32(b"eXIf" + payload))
    at = 8 + 25  # after the signature and IHDR
    path = tmp_path / "o16.png"
    path.write_bytes(data[:at] + exif_chunk + data[at:])
    with Image.open(path) as im:
        ref = np.asarray(ImageOps.exif_transpose(im).convert("RGB"))
    arr, info = read_image_with_info(path)
    assert info.orientation == orientation and info.bits == 16
    high = (np.round(arr.astype(np.float64) * 65535).astype(np.uint16) >> 8).astype(np.uint8)
    np.testing.assert_array_equal(high, ref)


def test_rosewood_16bit_normal_keeps_16_bits(shared_data):
    path = shared_data / ROSEWOOD_NORMAL
    arr, info = read_image_with_info(path)
    assert info.bits == 16 and arr.shape == (1024, 1024, 3)
    levels8 = arr * 255
    assert not np.allclose(levels8, np.round(levels8), atol=1e-3), (
        "values are all multiples of 1/255"
    )
    # Pillow's 8-bit reading keeps the high byte: ours must agree with it exactly.
    with Image.open(path) as im:
        high = np.asarray(im.convert("RGB")).astype(np.int64)
    levels16 = np.round(arr.astype(np.float64) * 65535).astype(np.int64)
    np.testing.assert_array_equal(levels16 // 256, high)


def test_read_jpeg_matches_pillow(tmp_path):
    Image.fromarray(_rgb8(32, 40)).save(tmp_path / "a.jpg", quality=90)
    with Image.open(tmp_path / "a.jpg") as im:
        ref = np.asarray(im.convert("RGB")).astype(np.float32) / 255
    arr, info = read_image_with_info(tmp_path / "a.jpg")
    np.testing.assert_array_equal(arr, ref)
    assert info.format == "JPEG"


def test_gray_and_gray_alpha(tmp_path):
    g = _rgb8()[..., 0]
    Image.fromarray(g).save(tmp_path / "g.png")
    la = np.stack([g, np.full_like(g, 128)], -1)
    Image.fromarray(la, mode="LA").save(tmp_path / "la.png")
    assert read_image(tmp_path / "g.png").shape == (12, 17, 1)
    arr, info = read_image_with_info(tmp_path / "la.png")
    assert arr.shape == (12, 17, 1) and info.had_alpha
    np.testing.assert_array_equal(arr[..., 0], g.astype(np.float32) / 255)


def test_rgba_drops_alpha(tmp_path):
    a = np.concatenate([_rgb8(), np.full((12, 17, 1), 7, np.uint8)], -1)
    Image.fromarray(a).save(tmp_path / "a.png")
    arr, info = read_image_with_info(tmp_path / "a.png")
    assert arr.shape == (12, 17, 3) and info.had_alpha
    np.testing.assert_array_equal(arr, a[..., :3].astype(np.float32) / 255)


def test_palette_with_transparency(tmp_path):
    im = Image.fromarray(_rgb8()).convert("P", palette=Image.Palette.ADAPTIVE, colors=16)
    im.info["transparency"] = 0
    im.save(tmp_path / "p.png", transparency=0)
    arr, info = read_image_with_info(tmp_path / "p.png")
    assert arr.shape == (12, 17, 3) and info.had_alpha


def test_cmyk_jpeg_converted_with_warning(tmp_path, caplog):
    Image.fromarray(_rgb8(16, 16)).convert("CMYK").save(tmp_path / "c.jpg")
    with caplog.at_level(logging.WARNING, logger="swatch"):
        arr, info = read_image_with_info(tmp_path / "c.jpg")
    assert arr.shape == (16, 16, 3)
    assert any("CMYK" in n for n in info.notes)
    assert "CMYK" in caplog.text and "c.jpg" in caplog.text


@pytest.mark.parametrize("orientation", range(1, 9))
def test_exif_orientation_matches_pillow(tmp_path, orientation):
    a = _rgb8(6, 10, seed=orientation)
    exif = Image.Exif()
    exif[0x0112] = orientation
    Image.fromarray(a).save(tmp_path / "o.png", exif=exif)
    with Image.open(tmp_path / "o.png") as im:
        ref = np.asarray(ImageOps.exif_transpose(im).convert("RGB")).astype(np.float32) / 255
    arr, info = read_image_with_info(tmp_path / "o.png")
    assert info.orientation == orientation
    assert (info.height, info.width) == arr.shape[:2] == ref.shape[:2]
    np.testing.assert_array_equal(arr, ref)


def test_apply_orientation_is_invertible_shape():
    a = np.arange(6).reshape(2, 3)
    assert apply_orientation(a, 6).shape == (3, 2)
    assert apply_orientation(a, 1) is a


# ---------------------------------------------------------------------- TIFF / EXR
def test_tiff_uint16_and_float(tmp_path):
    a = _u16(8, 9, 3)
    tifffile.imwrite(tmp_path / "a.tif", a, photometric="rgb")
    arr, info = read_image_with_info(tmp_path / "a.tif")
    np.testing.assert_array_equal(arr, a.astype(np.float32) / 65535)
    assert info.bits == 16 and not info.is_float

    f = np.random.default_rng(1).random((8, 9, 3)).astype(np.float32) * 3  # HDR: > 1 kept
    tifffile.imwrite(tmp_path / "f.tif", f, photometric="rgb")
    arr, info = read_image_with_info(tmp_path / "f.tif")
    np.testing.assert_array_equal(arr, f)
    assert info.is_float and info.bits == 32


def test_tiff_planar_and_gray_alpha(tmp_path):
    a = _u16(5, 7, 3)
    tifffile.imwrite(
        tmp_path / "p.tif", np.moveaxis(a, -1, 0), photometric="rgb", planarconfig="separate"
    )
    np.testing.assert_array_equal(read_image(tmp_path / "p.tif"), a.astype(np.float32) / 65535)
    ga = _u16(5, 7, 2)
    tifffile.imwrite(tmp_path / "ga.tif", ga, photometric="minisblack", extrasamples=["unassalpha"])
    arr, info = read_image_with_info(tmp_path / "ga.tif")
    assert arr.shape == (5, 7, 1) and info.had_alpha


def test_nan_in_float_tiff_is_an_error(tmp_path):
    f = np.full((4, 4, 3), 0.5, np.float32)
    f[1, 2, 0] = np.nan
    path = tmp_path / "nan.tif"
    tifffile.imwrite(path, f, photometric="rgb")
    with pytest.raises(SwatchError, match="NaN") as e:
        read_image(path)
    _one_line_naming(e, path)


def test_too_many_channels_is_an_error(tmp_path):
    path = tmp_path / "five.tif"
    tifffile.imwrite(path, _u16(4, 4, 5), photometric="minisblack", planarconfig="contig")
    with pytest.raises(SwatchError, match="5 channels") as e:
        read_image(path)
    _one_line_naming(e, path)


def test_exr_round_trip_or_clear_error(tmp_path, monkeypatch):
    f = np.random.default_rng(2).random((6, 5, 3)).astype(np.float32) * 2
    path = tmp_path / "a.exr"
    try:
        import OpenEXR
    except ImportError:
        OpenEXR = None
    if OpenEXR is not None:
        with OpenEXR.File(
            {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}, {"RGB": f}
        ) as x:
            x.write(str(path))
        arr, info = read_image_with_info(path)
        np.testing.assert_array_equal(arr, f)
        assert info.is_float and info.format == "EXR"
        t = load_photo(path)
        np.testing.assert_array_equal(t[0].permute(1, 2, 0).numpy(), f)  # linear: no decoding
    else:
        path.write_bytes(b"\x76\x2f\x31\x01" + b"\0" * 64)
    monkeypatch.setitem(sys.modules, "OpenEXR", None)  # as if the package were not installed
    with pytest.raises(SwatchError, match="OpenEXR") as e:
        read_image(path)
    assert "pip install openexr" in _one_line_naming(e, path)


# ---------------------------------------------------------------------- bad files
def test_missing_file_and_folder(tmp_path):
    with pytest.raises(SwatchError, match="no such file") as e:
        read_image(tmp_path / "nope.png")
    _one_line_naming(e, tmp_path / "nope.png")
    with pytest.raises(SwatchError, match="folder"):
        read_image(tmp_path)


def test_zero_byte_file(tmp_path):
    path = tmp_path / "empty.png"
    path.write_bytes(b"")
    with pytest.raises(SwatchError, match="truncated or not an image") as e:
        read_image(path)
    _one_line_naming(e, path)


def test_text_file_named_png(tmp_path):
    path = tmp_path / "notes.png"
    path.write_text("hello, I am not a PNG\n")
    with pytest.raises(SwatchError, match="truncated or not an image") as e:
        read_image(path)
    _one_line_naming(e, path)


@pytest.mark.parametrize("ext", [".png", ".jpg"])
def test_truncated_files(tmp_path, ext):
    full = tmp_path / f"full{ext}"
    Image.fromarray(_rgb8(64, 64)).save(full, quality=90)
    data = full.read_bytes()
    path = tmp_path / f"cut{ext}"
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(SwatchError, match="truncated or not an image") as e:
        read_image(path)
    _one_line_naming(e, path)


def test_decompression_bomb_guard_side(tmp_path):
    path = _png_header_only(tmp_path / "wide.png", MAX_SIDE + 1, 10)
    with pytest.raises(SwatchError, match="decompression-bomb guard") as e:
        read_image(path)
    _one_line_naming(e, path)


def test_the_pixel_limit_is_the_largest_photo_swatch_accepts(tmp_path):
    # 16384 × 16385: under the side limit, one row over 16384² px.
    path = _png_header_only(tmp_path / "tall.png", 16384, 16385)
    with pytest.raises(SwatchError, match=r"16384² px \(268 MP\) in all") as e:
        read_image(path)
    _one_line_naming(e, path)


def test_decompression_bomb_guard_pillow(tmp_path):
    # 30000² = 900 MP: over Pillow's bomb limit (raised to 2 × our 268 MP), which is caught.
    path = _png_header_only(tmp_path / "big.png", 30000, 30000)
    with pytest.raises(SwatchError, match="too large") as e:
        read_image(path)
    _one_line_naming(e, path)


# ---------------------------------------------------------------------- load_photo
def test_load_photo_gray_to_rgb_and_srgb_decode(tmp_path):
    g = _rgb8()[..., 0]
    Image.fromarray(g).save(tmp_path / "g.png")
    t = load_photo(tmp_path / "g.png")
    assert t.shape == (1, 3, 12, 17) and t.dtype == torch.float32
    expected = srgb_to_linear(torch.from_numpy(g.astype(np.float32) / 255))
    for c in range(3):
        torch.testing.assert_close(t[0, c], expected, rtol=0, atol=1e-7)
    t22 = load_photo(tmp_path / "g.png", gamma=2.2)
    torch.testing.assert_close(t22[0, 0], torch.from_numpy(g.astype(np.float32) / 255) ** 2.2)


def test_load_photo_rgba_warns(tmp_path, caplog):
    a = np.concatenate([_rgb8(), np.full((12, 17, 1), 200, np.uint8)], -1)
    Image.fromarray(a).save(tmp_path / "rgba.png")
    with caplog.at_level(logging.WARNING, logger="swatch"):
        t = load_photo(tmp_path / "rgba.png")
    assert t.shape == (1, 3, 12, 17)
    assert "alpha" in caplog.text and "rgba.png" in caplog.text


def test_load_photo_16bit_precision(tmp_path):
    a = _u16(6, 7, 3)
    (tmp_path / "p16.png").write_bytes(encode_png16(a))
    t = load_photo(tmp_path / "p16.png")
    expected = srgb_to_linear(torch.from_numpy(a.astype(np.float32) / 65535)).permute(2, 0, 1)
    torch.testing.assert_close(t[0], expected, rtol=0, atol=1e-7)


def test_load_photo_float_tiff_is_linear(tmp_path):
    f = np.random.default_rng(3).random((5, 6, 3)).astype(np.float32)
    tifffile.imwrite(tmp_path / "lin.tif", f, photometric="rgb")
    t = load_photo(tmp_path / "lin.tif", gamma=2.2)
    np.testing.assert_array_equal(t[0].permute(1, 2, 0).numpy(), f)


# ---------------------------------------------------------------------- writing (encoders)
@pytest.mark.parametrize(
    "make",
    [
        lambda: torch.rand(3, 10, 14, generator=torch.Generator().manual_seed(0)),
        lambda: torch.rand(1, 10, 14, generator=torch.Generator().manual_seed(1)),
        lambda: torch.rand(1, 3, 10, 14, generator=torch.Generator().manual_seed(2)),
        lambda: np.random.default_rng(0).random((10, 14, 3)).astype(np.float32),
        lambda: np.random.default_rng(0).random((10, 14)).astype(np.float32),
    ],
)
def test_write_image_shapes_and_8bit_round_trip(tmp_path, make):
    img = make()
    out = write_image(img, tmp_path / "x.png")
    back = read_image(out)
    arr = img.detach().numpy() if isinstance(img, torch.Tensor) else img
    if isinstance(img, torch.Tensor):
        arr = arr.reshape(-1, *arr.shape[-2:]).transpose(1, 2, 0)
    elif arr.ndim == 2:
        arr = arr[..., None]
    expected = np.round(arr.astype(np.float64) * 255).astype(np.float32) / np.float32(255)
    np.testing.assert_array_equal(back, expected)


@pytest.mark.parametrize("seed", range(5))
def test_write_image_16bit_exact(tmp_path, seed):
    img = torch.rand(3, 9, 11, generator=torch.Generator().manual_seed(seed))
    write_image(img, tmp_path / "x16.png", bits=16)
    back = read_image(tmp_path / "x16.png")
    expected = np.round(img.permute(1, 2, 0).numpy().astype(np.float64) * 65535) / 65535
    np.testing.assert_allclose(back, expected, rtol=0, atol=1e-7)
    # Pillow can decode what we wrote (as 8-bit high bytes): the file is a valid PNG.
    with Image.open(tmp_path / "x16.png") as im:
        im.load()


def test_write_image_jpeg_and_tiff(tmp_path):
    img = linear_to_srgb(torch.rand(3, 16, 16, generator=torch.Generator().manual_seed(0)))
    write_image(img, tmp_path / "x.jpg")
    assert read_image(tmp_path / "x.jpg").shape == (16, 16, 3)
    write_image(img, tmp_path / "x.tif", bits=16)
    np.testing.assert_allclose(
        read_image(tmp_path / "x.tif"), img.permute(1, 2, 0).numpy(), atol=1 / 65535
    )


def test_a_16k_photo_header_passes_the_size_guards(tmp_path):
    # Tiling handles up to 16k px; Pillow's default bomb limit (≈ 179 MP) would refuse
    # a 16384² PNG at open time. Only the header is read here (no 800 MB decode).
    import struct
    import zlib

    from PIL import Image

    from swatch.images.decode import check_size

    def chunk(tag: bytes, payload: bytes) -> bytes:
        crc = struct.pack(">I", zlib.crc32(tag + payload))
        return struct.pack(">I", len(payload)) + tag + payload + crc

    p = tmp_path / "big.png"
    ihdr = struct.pack(">IIBBBBB", 16384, 16384, 8, 2, 0, 0, 0)
    p.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IEND", b""))

    # Opening through our reader raises the Pillow limit before Image.open.
    with pytest.raises(Exception) as info:
        read_image(p)
    assert "too large" not in str(info.value) and "bomb" not in str(info.value)
    check_size(p, 16384, 16384)  # our own guard accepts it
    assert Image.MAX_IMAGE_PIXELS >= 16384 * 16384
