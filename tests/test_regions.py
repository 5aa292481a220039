"""Regions: reading and checking masks, constraining a result by them, and the assignment."""

from __future__ import annotations

import logging

import numpy as np
import pytest
import torch
from PIL import Image, ImageDraw

from swatch.errors import ParameterError, SwatchError
from swatch.maps import Svbrdf
from swatch.regions.assignment import (
    apply_user_regions,
    encode_assignment,
    encode_legend,
    vote_assignment,
    write_region_outputs,
)
from swatch.regions.constraint import RegionConfig, feather, match_region_statistics
from swatch.regions.masks import (
    FREE,
    PALETTE,
    Regions,
    load_regions,
    regions_from_image,
    regions_from_masks,
)

pytestmark = pytest.mark.usefixtures("single_thread")

H, W = 24, 32


def _save(path, array) -> str:
    Image.fromarray(np.asarray(array, np.uint8)).save(path)
    return str(path)


def _two_halves(left=PALETTE[0], right=PALETTE[1]) -> np.ndarray:
    img = np.zeros((H, W, 3), np.uint8)
    img[:, : W // 2] = left
    img[:, W // 2 :] = right
    return img


def _material(rough: float, spec: float, h: int = H, w: int = W, seed: int = 0) -> Svbrdf:
    g = torch.Generator().manual_seed(seed)
    m = Svbrdf.constant(1, h, w)
    m.diffuse[:] = 0.4
    m.roughness = (rough + 0.03 * torch.randn(1, 1, h, w, generator=g)).clamp(0, 1)
    m.specular = (spec + 0.01 * torch.randn(1, 1, h, w, generator=g)).clamp(0, 1).expand(1, 3, h, w)
    return m


# ---------------------------------------------------------------------------- masks in
def test_palette_image_gives_one_plane_per_exemplar(tmp_path):
    img = _two_halves()
    img[:4] = FREE  # the top rows are left to swatch
    r = regions_from_image(_save(tmp_path / "r.png", img), 2)
    assert r.weights.shape == (1, 2, H, W)
    assert torch.equal(r.weights[0, 0, 4:, : W // 2], torch.ones(H - 4, W // 2))
    assert torch.equal(r.weights[0, 1, 4:, W // 2 :], torch.ones(H - 4, W - W // 2))
    assert float(r.free[0, 0, :4].min()) == 1.0
    assert r.area() == pytest.approx([0.5 * (H - 4) / H] * 2)


def test_jpeg_noise_and_soft_edges_are_read_as_blends(tmp_path):
    img = _two_halves().astype(np.float64)
    # A soft edge: four columns blending red into green, plus ±6 levels of noise.
    for i, t in enumerate((0.2, 0.4, 0.6, 0.8)):
        img[:, W // 2 - 2 + i] = (1 - t) * np.array(PALETTE[0]) + t * np.array(PALETTE[1])
    img += np.random.default_rng(0).uniform(-6, 6, img.shape)
    r = regions_from_image(_save(tmp_path / "r.png", img.clip(0, 255).round()), 2)
    w = r.weights[0]
    assert torch.allclose(w.sum(0), torch.ones(H, W), atol=1e-5)
    ramp = w[1, :, W // 2 - 2 : W // 2 + 2].mean(0)
    assert torch.allclose(ramp, torch.tensor([0.2, 0.4, 0.6, 0.8]), atol=0.05)


def test_index_image(tmp_path):
    idx = np.zeros((H, W), np.uint8)
    idx[:, :10] = 1
    idx[:, 20:] = 2
    r = regions_from_image(_save(tmp_path / "i.png", idx), 2)
    assert torch.equal(r.weights[0].argmax(0)[:, 20:], torch.ones(H, W - 20, dtype=torch.long))
    assert float(r.free[0, 0, :, 10:20].min()) == 1.0
    with pytest.raises(SwatchError, match=r"i\.png: holds value 2, which is no exemplar index"):
        regions_from_image(tmp_path / "i.png", 1)


@pytest.mark.parametrize("bits", [8, 16])
def test_index_image_of_any_bit_depth(tmp_path, bits):
    import tifffile

    from swatch.images.png import encode_png16

    idx = np.zeros((H, W), np.uint16 if bits == 16 else np.uint8)
    idx[:, :10] = 1
    idx[:, 20:] = 2
    png = tmp_path / f"i{bits}.png"
    if bits == 16:  # 1 and 2 of 65535: exemplar indices, not near-black
        png.write_bytes(encode_png16(idx[..., None]))
    else:
        _save(png, idx)
    tif = tmp_path / f"i{bits}.tif"
    tifffile.imwrite(tif, idx)
    for path in (png, tif):
        r = regions_from_image(path, 2)
        assert torch.equal(r.weights[0].argmax(0)[:, :10], torch.zeros(H, 10, dtype=torch.long))
        assert torch.equal(r.weights[0].argmax(0)[:, 20:], torch.ones(H, W - 20, dtype=torch.long))
        assert float(r.free[0, 0, :, 10:20].min()) == 1.0


def test_unknown_colour_is_refused_naming_the_file(tmp_path):
    img = _two_halves()
    img[:, :6] = (128, 128, 128)  # gray: no palette colour and no blend of two
    path = _save(tmp_path / "bad.png", img)
    with pytest.raises(SwatchError, match=r"bad\.png: cannot tell which exemplar") as e:
        regions_from_image(path, 2)
    text = str(e.value)
    assert "\n" not in text
    assert f"#808080 on {6 * H} px → none: white and gray are no regions colours" in text
    assert f"#e6194b on {(W // 2 - 6) * H} px → exemplar 1 (red)" in text
    assert "1 red #e6194b, 2 green #3cb44b" in text


def test_pixels_of_no_colour_and_no_blend_are_refused(tmp_path):
    # Noise over a fifth of the image: not flat, so no flat colour, and no blend of two.
    img = _two_halves()
    img[:, :6] = np.random.default_rng(0).integers(0, 256, (H, 6, 3))
    path = _save(tmp_path / "noise.png", img)
    with pytest.raises(SwatchError, match=r"noise\.png: holds \d+ px that are neither") as e:
        regions_from_image(path, 2)
    assert "#3cb44b on" in str(e.value) and "\n" not in str(e.value)


# Blocks of colour as an image editor paints them, and the exemplar each must be read as; none
# is within the old 30-level tolerance of its palette colour, so each reading is the new one.
PAINTED = {
    "primaries": [
        ((255, 0, 0), 1),  # red
        ((0, 255, 0), 2),  # green
        ((0, 0, 255), 3),  # blue
        ((255, 255, 0), 4),  # yellow
        ((255, 165, 0), 5),  # orange
        ((128, 0, 128), 6),  # purple
        ((0, 255, 255), 7),  # cyan
        ((255, 0, 255), 8),  # magenta
    ],
    "editor swatches": [
        ((237, 28, 36), 1),  # an editor's red, 40 levels from the palette's
        ((0, 128, 0), 2),  # web green
        ((255, 140, 0), 5),  # dark orange
        ((163, 73, 164), 6),  # an editor's purple
        ((255, 105, 180), 10),  # hot pink
        ((139, 69, 19), 12),  # saddle brown
        ((191, 255, 0), 9),  # lime
    ],
}


def _blocks(colours, side: int = 8) -> np.ndarray:
    """One ``side``-px block per colour in a row, then a black (free) block."""
    img = np.zeros((side, side * (len(colours) + 1), 3), np.uint8)
    for i, c in enumerate(colours):
        img[:, i * side : (i + 1) * side] = c
    return img


@pytest.mark.parametrize("kind", sorted(PAINTED))
def test_painted_colours_are_read_as_their_palette_entries(tmp_path, kind):
    colours, wanted = zip(*PAINTED[kind], strict=True)
    for c, k in PAINTED[kind]:
        assert np.linalg.norm(np.subtract(c, PALETTE[k - 1])) > 30, c
    side = 8
    r = regions_from_image(_save(tmp_path / "p.png", _blocks(colours, side)), 12)
    w = r.weights[0]
    for i, k in enumerate(wanted):
        block = w[:, :, i * side : (i + 1) * side]
        assert torch.equal(block[k - 1], torch.ones(side, side)), (colours[i], k)
        assert float(block.sum()) == side * side
    assert float(r.free[0, 0, :, -side:].min()) == 1.0  # black stays free
    read = {tuple(e["colour"]): e["exemplar"] for e in r.reading}
    assert read == {**dict(PAINTED[kind]), FREE: 0}
    assert all(e["pixels"] == side * side for e in r.reading)
    assert r.to_dict()["reading"] == r.reading


def test_palette_colours_are_read_as_themselves(tmp_path):
    r = regions_from_image(_save(tmp_path / "p.png", _blocks(PALETTE)), len(PALETTE))
    assert [e["colour"] for e in r.reading] == [list(c) for c in PALETTE] + [list(FREE)]
    assert [e["exemplar"] for e in r.reading] == [*range(1, len(PALETTE) + 1), 0]
    assert [e["hex"] for e in r.reading][:2] == ["#e6194b", "#3cb44b"]
    idx = r.weights[0].argmax(0)[0, :-8].reshape(-1, 8)
    assert torch.equal(idx, torch.arange(len(PALETTE))[:, None].expand(-1, 8))


def _brush_disc(size: int = 96, over: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """A pure red disc on pure green, anti-aliased as an editor's brush leaves it (drawn
    ``over`` times larger and box-filtered down), and each pixel's red coverage."""
    big = Image.new("L", (size * over, size * over), 0)
    ImageDraw.Draw(big).ellipse(
        (size * over // 5, size * over // 5, size * over * 4 // 5, size * over * 3 // 4), fill=255
    )
    cover = np.asarray(big.resize((size, size), Image.Resampling.BOX), np.float64) / 255
    img = cover[..., None] * np.array([255, 0, 0]) + (1 - cover[..., None]) * np.array([0, 255, 0])
    return img.round().astype(np.uint8), cover


def test_an_editors_anti_aliased_brush_edge_blends(tmp_path):
    img, cover = _brush_disc()
    soft = (cover > 0.02) & (cover < 0.98)
    assert soft.sum() > 100  # the edge is soft, over a few hundred pixels
    r = regions_from_image(_save(tmp_path / "brush.png", img), 2)
    w = r.weights[0].numpy()
    assert np.abs(w.sum(0) - 1).max() < 1e-5  # every pixel is read, none left free
    assert np.abs(w[0] - cover).max() < 0.02  # the edge's weights are its coverage
    assert [(e["hex"], e["exemplar"]) for e in r.reading] == [("#ff0000", 1), ("#00ff00", 2)]


def test_a_jpeg_saved_regions_image(tmp_path):
    # The 640x480 image, half pure red, half pure green, saved as a JPEG of quality 75.
    img = np.zeros((480, 640, 3), np.uint8)
    img[:, :320] = (255, 0, 0)
    img[:, 320:] = (0, 255, 0)
    Image.fromarray(img).save(tmp_path / "halves.jpg", quality=75)
    r = regions_from_image(tmp_path / "halves.jpg", 2)
    w = r.weights[0]
    assert float(w[0, :, :316].min()) > 0.99 and float(w[1, :, 324:].min()) > 0.99
    assert r.area() == pytest.approx([0.5, 0.5], abs=0.002)
    assert [e["exemplar"] for e in r.reading] == [1, 2]
    for e, pure in zip(r.reading, ((255, 0, 0), (0, 255, 0)), strict=True):
        assert np.abs(np.subtract(e["colour"], pure)).max() <= 4
        assert e["pixels"] > 0.99 * 640 * 240

    # The brush edge too, as a strong JPEG: the edge still blends, nothing is left free.
    disc, cover = _brush_disc(160)
    Image.fromarray(disc).save(tmp_path / "brush.jpg", quality=60)
    w = regions_from_image(tmp_path / "brush.jpg", 2).weights[0].numpy()
    assert np.abs(w[0] - cover).mean() < 0.01
    assert float((w.sum(0) < 0.99).mean()) < 0.01  # stray ringing only, counted as free


def test_ambiguous_colours_are_one_line_listing_every_colour(tmp_path):
    # Two reds: the palette's and a pure one, both nearest exemplar 1.
    img = _two_halves((255, 0, 0), (0, 255, 0))
    img[: H // 2, : W // 2] = PALETTE[0]
    path = _save(tmp_path / "two_reds.png", img)
    with pytest.raises(SwatchError, match=r"two_reds\.png: cannot tell which exemplar") as e:
        regions_from_image(path, 2)
    text = str(e.value)
    assert "\n" not in text
    n = H // 2 * W // 2
    assert f"#e6194b on {n} px → exemplar 1 (red), as is #ff0000" in text
    assert f"#ff0000 on {n} px → exemplar 1 (red), as is #e6194b" in text
    assert f"#00ff00 on {2 * n} px → exemplar 2 (green) — paint each" in text

    # One colour about equally near two entries: between yellow and orange.
    path = _save(tmp_path / "amber.png", _two_halves((255, 0, 0), (255, 195, 10)))
    with pytest.raises(SwatchError, match=r"amber\.png: cannot tell") as e:
        regions_from_image(path, 5)
    assert "#ffc30a on 384 px → exemplar 5 (orange) or exemplar 4 (yellow)?" in str(e.value)
    assert "#ff0000 on 384 px → exemplar 1 (red)" in str(e.value)


def test_colour_of_a_missing_exemplar_is_refused(tmp_path):
    path = _save(tmp_path / "r.png", _two_halves(PALETTE[0], PALETTE[2]))
    with pytest.raises(SwatchError, match=r"colour of exemplar 3 \(blue.*only 2 exemplar"):
        regions_from_image(path, 2)


def test_exemplar_without_pixels(tmp_path):
    only_red = np.zeros((H, W, 3), np.uint8)
    only_red[:] = PALETTE[0]
    # Every pixel is red: exemplar 2 could go nowhere, a mistake.
    with pytest.raises(SwatchError, match="gives exemplar 2 no pixel"):
        regions_from_image(_save(tmp_path / "red.png", only_red), 2)
    # With free (black) pixels left, painting only exemplar 1's region is allowed.
    only_red[:, W // 2 :] = FREE
    r = regions_from_image(_save(tmp_path / "half.png", only_red), 2)
    assert r.area()[1] == 0
    with pytest.raises(SwatchError, match="all black"):
        regions_from_image(_save(tmp_path / "black.png", np.zeros((H, W, 3))), 2)


def test_masks_count_emptiness_and_overlap(tmp_path):
    a = np.zeros((H, W), np.uint8)
    a[:, :20] = 255
    b = np.zeros((H, W), np.uint8)
    b[:, 12:] = 128  # soft: half weight, overlapping a in columns 12–19
    pa, pb = _save(tmp_path / "a.png", a), _save(tmp_path / "b.png", b)
    with pytest.raises(ParameterError, match="masks has 1 mask") as e:
        regions_from_masks([pa], 2)
    assert e.value.parameter == "masks"
    r = regions_from_masks([pa, pb], 2)
    w = r.weights[0]
    assert float(w.sum(0).max()) <= 1 + 1e-6
    assert float(w[0, 0, 0]) == 1.0 and float(w[1, 0, -1]) == pytest.approx(128 / 255)
    assert float(w[0, 0, 15]) == pytest.approx(1 / (1 + 128 / 255))  # normalised overlap
    empty = _save(tmp_path / "empty.png", np.zeros((H, W), np.uint8))
    with pytest.raises(SwatchError, match=r"empty\.png: gives exemplar 2 no pixel"):
        regions_from_masks([pa, empty], 2)


def test_masks_of_another_size_are_resampled_with_a_warning(tmp_path, caplog):
    path = _save(tmp_path / "small.png", _two_halves()[::2, ::2])
    with caplog.at_level(logging.WARNING, logger="swatch.regions"):
        r = regions_from_image(path, 2, size=(H, W))
    assert r.weights.shape == (1, 2, H, W)
    assert "resampled to the photo" in caplog.text and "small.png" in caplog.text
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="swatch.regions"):
        regions_from_image(_save(tmp_path / "same.png", _two_halves()), 2, size=(H, W))
    assert "resampled" not in caplog.text


def test_load_regions_refuses_both_and_wrong_planes(tmp_path):
    p = _save(tmp_path / "r.png", _two_halves())
    with pytest.raises(ParameterError, match="regions and masks were both given"):
        load_regions(p, [p, p], n_exemplars=2, size=(H, W))
    with pytest.raises(ParameterError, match="3 weight plane"):
        load_regions(torch.ones(1, 3, H, W) / 3, n_exemplars=2, size=(H, W))
    assert load_regions(None, None, n_exemplars=2, size=(H, W)) is None
    with pytest.raises(ParameterError, match="maps must name"):
        RegionConfig(maps=("albedo",))


# ---------------------------------------------------------------------------- masks used
def test_regions_move_each_region_to_its_exemplar_and_leave_free_pixels_alone():
    # A "prediction" that got both halves wrong: middling roughness and specular everywhere.
    pred = _material(0.45, 0.2, seed=1)
    glossy, rough = _material(0.2, 0.5, seed=2), _material(0.75, 0.04, seed=3)
    w = torch.zeros(1, 2, H, W)
    w[:, 0, :, :12] = 1
    w[:, 1, :, 20:] = 1  # columns 12–19 stay free
    out, info = match_region_statistics(pred, [glossy, rough], w, RegionConfig(feather=0))
    for k, (ex, cols) in enumerate(((glossy, slice(0, 12)), (rough, slice(20, W)))):
        for name in ("roughness", "specular"):
            region = getattr(out, name)[..., cols]
            target = getattr(ex, name)
            assert float(region.mean()) == pytest.approx(float(target.mean()), abs=2e-3)
            # Spread never grows beyond the exemplar's (gain ≤ 1).
            assert float(region.std()) <= float(target.std()) * 1.05
            before = getattr(pred, name)[..., cols]
            assert abs(float(before.mean()) - float(target.mean())) > 0.1  # it was wrong
        assert "roughness" in info[f"exemplar_{k + 1}"]
    for name in ("roughness", "specular"):
        assert torch.equal(getattr(out, name)[..., 12:20], getattr(pred, name)[..., 12:20])
    assert torch.equal(out.diffuse, pred.diffuse) and torch.equal(out.normal, pred.normal)


def test_feathering_keeps_sums_and_smooths_edges():
    w = torch.zeros(1, 2, 16, 40)
    w[:, 0, :, :20] = 1
    w[:, 1, :, 20:] = 1
    f = feather(w, 2.0)
    assert torch.allclose(f.sum(1), torch.ones(1, 16, 40), atol=1e-5)
    assert 0.1 < float(f[0, 0, 8, 20]) < 0.9  # the edge is soft
    assert float(f[0, 0, 8, 5]) == pytest.approx(1.0)
    assert torch.equal(feather(w, 0.2), w)


# ---------------------------------------------------------------------------- masks out
def test_vote_smooths_a_noisy_source():
    src = torch.zeros(1, 1, 40, 40, dtype=torch.long)
    src[..., 20:] = 1
    noisy = src.clone()
    flip = torch.rand(1, 1, 40, 40, generator=torch.Generator().manual_seed(0)) < 0.15
    noisy[flip] = 1 - noisy[flip]
    voted, conf = vote_assignment(noisy, 2, window=0.05)
    assert float((voted == src).float().mean()) > 0.95 > float((noisy == src).float().mean())
    assert float(conf.min()) >= 0.5


def test_user_regions_override_the_assignment():
    idx = torch.zeros(1, 1, H, W, dtype=torch.long)
    conf = torch.full((1, 1, H, W), 0.7)
    w = torch.zeros(1, 2, H, W)
    w[:, 1, :, :8] = 0.9
    new_idx, new_conf = apply_user_regions(idx, conf, Regions(w, ["t"]))
    assert int(new_idx[..., :8].min()) == 1 and int(new_idx[..., 8:].max()) == 0
    assert float(new_conf[..., 0, 0]) == pytest.approx(0.9)
    assert float(new_conf[..., 0, 10]) == pytest.approx(0.7)


def test_assignment_round_trip(tmp_path):
    g = torch.Generator().manual_seed(0)
    # Blocky labels over five exemplars, as a user would leave them after editing.
    idx = torch.randint(0, 5, (1, 1, 6, 8), generator=g)
    idx = idx.repeat_interleave(4, 2).repeat_interleave(4, 3)
    conf = torch.rand(1, 1, 24, 32, generator=g)
    files = write_region_outputs(tmp_path, idx, conf, n_exemplars=5, names=list("abcde"))
    assert files == {
        "assignment": "assignment.png",
        "confidence": "confidence.png",
        "legend": "legend.png",
    }
    back = regions_from_image(tmp_path / "assignment.png", 5)
    assert torch.equal(back.weights.argmax(1, keepdim=True), idx)
    assert torch.equal(back.weights.amax(1), torch.ones(1, 24, 32))  # one-hot, nothing free
    assert {tuple(e["colour"]): e["exemplar"] for e in back.reading} == {
        PALETTE[k]: k + 1 for k in range(5)
    }
    # Saved again as a JPEG, as an editor might: the same exemplars, away from block edges.
    big = np.asarray(Image.open(tmp_path / "assignment.png")).repeat(8, 0).repeat(8, 1)
    Image.fromarray(big).save(tmp_path / "assignment.jpg", quality=80)
    jpeg = regions_from_image(tmp_path / "assignment.jpg", 5, size=(24, 32))
    inner = torch.zeros(24, 32, dtype=torch.bool)
    inner[1::4, 1::4] = inner[2::4, 2::4] = True  # block centres after resampling
    assert torch.equal(jpeg.weights.argmax(1)[0][inner], idx[0, 0][inner])
    saved = np.asarray(Image.open(tmp_path / "confidence.png"), np.float32) / 255
    assert np.abs(saved - conf[0, 0].numpy()).max() <= 0.5 / 255 + 1e-6
    assert encode_assignment(idx)[0, 0].tolist() == list(PALETTE[int(idx[0, 0, 0, 0])])
    with pytest.raises(SwatchError, match="colour of exemplar 5"):
        regions_from_image(tmp_path / "assignment.png", 4)


def test_legend_shows_each_exemplars_swatch(tmp_path):
    idx = torch.zeros(1, 1, 8, 8, dtype=torch.long)
    idx[..., 4:] = 2
    write_region_outputs(tmp_path, idx, torch.ones(1, 1, 8, 8))
    legend = np.asarray(Image.open(tmp_path / "legend.png").convert("RGB"))
    assert legend.shape[0] == 8 + 3 * 40  # one row per exemplar up to the highest used
    for k in range(3):
        assert tuple(legend[8 + 40 * k + 16, 24]) == PALETTE[k]  # the swatch's middle
    text = legend[:, 60:]
    assert (text.min(2) < 128).any(1)[8:48].any()  # a label beside the first swatch
    named = encode_legend(2, ["bricks", "a-much-longer-exemplar-name"])
    assert named.shape[:2] == (88, named.shape[1]) and named.shape[1] > legend.shape[1]
    with pytest.raises(ValueError, match="n_exemplars"):
        encode_legend(13)


def test_run_transfer_takes_each_region_from_its_exemplar():
    from swatch.pipeline import run_transfer
    from swatch.render import render_input

    glossy, rough = _material(0.2, 0.5, 48, 64, 2), _material(0.75, 0.04, 48, 64, 3)
    photo = render_input(glossy, torch.Generator().manual_seed(0), augment=False)
    # The photo shows the glossy material everywhere; the user says the right half is rough.
    w = torch.zeros(1, 2, 48, 64)
    w[:, 1, :, 32:] = 1
    plain = run_transfer(photo, [glossy, rough], method="lookup", exposure="none")
    ruled = run_transfer(photo, [glossy, rough], method="lookup", exposure="none", regions=w)
    right = (..., slice(None), slice(40, 64))  # away from the feathered edge
    left = (..., slice(None), slice(0, 24))
    assert float(plain.svbrdf.roughness[right].mean()) < 0.4  # the photo alone says glossy
    assert float(ruled.svbrdf.roughness[right].mean()) == pytest.approx(0.75, abs=0.02)
    assert float(ruled.svbrdf.specular[right].mean()) == pytest.approx(0.04, abs=0.01)
    assert torch.equal(ruled.svbrdf.roughness[left], plain.svbrdf.roughness[left])
    assert int(ruled.assignment[right].min()) == 1
    info = ruled.info["regions"]
    assert info["user"]["area"] == pytest.approx([0.0, 0.5])
    assert info["assignment_from"] == "lookup source+user"
    assert "regions_s" in ruled.info["timings"]
    with pytest.raises(ParameterError, match="3 weight plane"):
        run_transfer(photo, [glossy, rough], method="lookup", regions=torch.ones(1, 3, 48, 64))


def test_allowed_exemplars_resample_small_regions_to_the_photo_band_by_band():
    import torch.nn.functional as F

    from swatch.regions import Regions, allowed_exemplars

    g = torch.Generator().manual_seed(0)
    w = torch.rand(1, 2, 25, 9, generator=g)
    w = w / w.sum(1, keepdim=True) * torch.rand(1, 1, 25, 9, generator=g)  # some free share
    size = (2000, 700)  # two bands of rows
    got = allowed_exemplars(Regions(w, ["test"]), size)
    big = F.interpolate(w, size=size, mode="bilinear", align_corners=False)
    want = allowed_exemplars(Regions(big, ["test"]))
    assert got.shape == size and got.dtype == torch.int8
    assert (got == want).float().mean() > 0.999  # float rounding at a threshold, no more
    for k in (-1, 0, 1):  # each label as often as its share
        share = (1 - big.sum(1)) if k < 0 else big[:, k]
        assert abs(float((got == k).float().mean()) - float(share.mean())) < 0.01
