"""Strip-wise PNG writing and row-wise photo reading: the same pixels as the whole-image path."""

import io
import tracemalloc

import numpy as np
import pytest
import tifffile
import torch

from swatch.images.decode import read_image
from swatch.images.encode import encode_image
from swatch.images.photo import PhotoRows, load_photo, open_photo
from swatch.images.png import PngStripWriter
from swatch.outputs import write_image


@pytest.mark.parametrize("bits", [8, 16])
@pytest.mark.parametrize("channels", [1, 3])
def test_strips_decode_to_the_whole_image_levels(tmp_path, bits, channels):
    rng = np.random.default_rng(bits + channels)
    img = rng.random((53, 41, channels), dtype=np.float32)
    write_image(img, tmp_path / "whole.png", bits=bits)
    levels = np.round(img.astype(np.float64) * (2**bits - 1)).astype(
        np.uint8 if bits == 8 else np.uint16
    )
    with open(tmp_path / "strips.png", "wb") as fh:
        png = PngStripWriter(fh, 41, 53, channels, bits, chunk_bytes=64)
        for y0, y1 in [(0, 7), (7, 8), (8, 40), (40, 53)]:  # uneven strips
            png.write(levels[y0:y1])
        png.close()
    np.testing.assert_array_equal(
        read_image(tmp_path / "strips.png"), read_image(tmp_path / "whole.png")
    )


def test_strip_writer_refuses_wrong_rows():
    png = PngStripWriter(io.BytesIO(), 4, 3, 3)
    with pytest.raises(ValueError, match="expected uint8"):
        png.write(np.zeros((1, 5, 3), np.uint8))
    png.write(np.zeros((2, 4, 3), np.uint8))
    with pytest.raises(ValueError, match="2 of its 3 rows"):
        png.close()
    with pytest.raises(ValueError, match="4 rows written"):
        png.write(np.zeros((2, 4, 3), np.uint8))


def test_strip_writer_holds_one_strip_not_the_image(tmp_path):
    h, w = 4096, 1024
    strip = np.random.default_rng(0).integers(0, 256, (32, w, 3), dtype=np.uint8)
    tracemalloc.start()
    try:
        with open(tmp_path / "big.png", "wb") as fh:
            png = PngStripWriter(fh, w, h, 3, chunk_bytes=1 << 18)
            for _ in range(h // 32):
                png.write(strip)
            png.close()
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    image_bytes = h * w * 3
    assert peak < image_bytes / 4, f"peak {peak} B for a {image_bytes} B image"


def test_whole_image_encoder_is_the_reference(tmp_path):
    img = torch.rand(3, 9, 11)
    buf = io.BytesIO()
    encode_image(img, buf, "PNG", 16)
    levels = np.round(img.permute(1, 2, 0).double().numpy() * 65535).astype(np.uint16)
    out = io.BytesIO()
    png = PngStripWriter(out, 11, 9, 3, 16)
    png.write(levels)
    png.close()
    assert out.getvalue() == buf.getvalue()  # one strip, one IDAT: the same bytes


@pytest.mark.parametrize("suffix", [".png", ".tif"])
def test_photo_rows_are_load_photo(tmp_path, suffix):
    rng = np.random.default_rng(1)
    arr = rng.integers(0, 256, (37, 29, 3), dtype=np.uint8)
    path = tmp_path / f"photo{suffix}"
    if suffix == ".tif":
        tifffile.imwrite(path, arr, photometric="rgb")  # uncompressed: memory-mapped
    else:
        write_image(arr.astype(np.float32) / 255, path)
    src = open_photo(path)
    assert isinstance(src, PhotoRows)
    if suffix == ".tif":
        assert isinstance(src.samples, np.memmap)
    whole = load_photo(path)
    # The rows' table of decoded levels may round the last float32 bit differently from the
    # whole image's decode (torch's vector tails), no more.
    torch.testing.assert_close(src.rows(np.arange(37)), whole, rtol=1e-6, atol=1e-7)
    idx = np.array([5, 4, 36, 0])
    torch.testing.assert_close(src.rows(idx), whole[:, :, idx], rtol=1e-6, atol=1e-7)
