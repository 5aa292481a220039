"""A material folder's own AO, height and opacity maps are passed through every export."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from PIL import Image

from swatch.cli import main
from swatch.errors import SwatchError
from swatch.export import FORMATS, export_material
from swatch.export.prepare import prepare_maps
from swatch.readers import load_material
from swatch.readers.export_folder import read_export
from swatch.readers.vendor import find_vendor_files, read_vendor_maps

pytestmark = pytest.mark.usefixtures("single_thread")

H, W = 24, 32
STEP = 0.51 / 255


def _u8(a: np.ndarray) -> np.ndarray:
    return np.round(np.clip(a, 0, 1) * 255).astype(np.uint8)


def _vendor_folder(tmp_path, *, opacity: str = "mask", name: str = "Tiles"):
    """A generic folder with colour/normal/roughness plus AO, Height and Opacity files."""
    folder = tmp_path / name
    folder.mkdir()
    y, x = np.mgrid[0:H, 0:W] / np.array([H - 1, W - 1]).reshape(2, 1, 1)
    colour = np.stack([0.3 + 0.4 * x, 0.5 - 0.2 * y, 0.4 + 0 * x], -1)
    Image.fromarray(_u8(colour)).save(folder / f"{name}_Color.png")
    Image.fromarray(_u8(np.stack([0.5 + 0 * x, 0.5 + 0 * x, 1 + 0 * x], -1))).save(
        folder / f"{name}_NormalGL.png"
    )
    Image.fromarray(_u8(0.2 + 0.6 * x)).save(folder / f"{name}_Roughness.png")
    ao = 0.3 + 0.7 * y  # nothing a flat normal map would ever derive
    height = np.sin(np.pi * x) * 0.8 + 0.1
    alpha = (x > 0.5).astype(float) if opacity == "mask" else 0.2 + 0.8 * x
    Image.fromarray(_u8(ao)).save(folder / f"{name}_AmbientOcclusion.png")
    Image.fromarray(_u8(height)).save(folder / f"{name}_Displacement.png")
    Image.fromarray(_u8(alpha)).save(folder / f"{name}_Opacity.png")
    expected = {
        "ao": torch.from_numpy(_u8(ao) / 255.0).float()[None, None],
        "height": torch.from_numpy(_u8(height) / 255.0).float()[None, None],
        "opacity": torch.from_numpy(_u8(alpha) / 255.0).float()[None, None],
    }
    return folder, expected


def test_vendor_files_are_found_by_name(tmp_path):
    folder, _ = _vendor_folder(tmp_path)
    files = find_vendor_files(folder)
    assert {k: v.name for k, v in files.items()} == {
        "ao": "Tiles_AmbientOcclusion.png",
        "height": "Tiles_Displacement.png",
        "opacity": "Tiles_Opacity.png",
    }
    Image.fromarray(np.zeros((H, W), np.uint8)).save(folder / "Tiles_ao.png")
    with pytest.raises(SwatchError, match="two candidate files for the ao map"):
        find_vendor_files(folder)


def test_vendor_maps_replace_derived_ones(tmp_path):
    folder, expected = _vendor_folder(tmp_path)
    m = load_material(folder)
    vendor = read_vendor_maps(folder, m.height, m.width)
    maps = prepare_maps(m, "Tiles", ao=True, vendor=vendor)
    for role in ("ao", "height", "opacity"):
        assert float((getattr(maps, role) - expected[role]).abs().max()) <= 1e-6, role
    assert maps.sources["ao"].startswith("vendor") and maps.alpha_mode == "MASK"
    # Without vendor maps the same call derives AO and height (a flat map: AO = 1, no opacity).
    derived = prepare_maps(m, "Tiles", ao=True)
    assert derived.sources == {"ao": "derived", "height": "derived", "opacity": "none"}
    assert float(derived.ao.min()) > 0.99 and derived.opacity is None


def test_vendor_maps_are_resampled_with_the_material(tmp_path):
    folder, expected = _vendor_folder(tmp_path)
    m = load_material(folder, size=16)
    vendor = read_vendor_maps(folder, m.height, m.width)
    assert vendor.ao.shape == (1, 1, 12, 16)
    small = torch.nn.functional.interpolate(expected["ao"], size=(12, 16), mode="area")
    assert float((vendor.ao - small).abs().max()) < 0.02


@pytest.mark.parametrize("opacity", ["mask", "blend"])
def test_every_format_ships_the_vendor_maps(tmp_path, opacity):
    folder, expected = _vendor_folder(tmp_path, opacity=opacity)
    m = load_material(folder)
    vendor = read_vendor_maps(folder, m.height, m.width)
    mode = opacity.upper()
    for fmt in FORMATS:
        out = export_material(m, tmp_path / f"{fmt}_{opacity}", fmt, name="Tiles", vendor=vendor)
        if fmt == "gltf":
            pygltflib = pytest.importorskip("pygltflib")
            mat = pygltflib.GLTF2.load_binary(out).materials[0]
            assert mat.alphaMode == mode and (mat.alphaCutoff == 0.5) == (mode == "MASK")
            assert mat.occlusionTexture is not None
            continue
        if fmt == "usdz":
            from swatch.export.usd import read_usd_textures

            assert {"opacity", "occlusion", "displacement"} <= set(read_usd_textures(out))
            continue
        back = read_export(out)
        meta = json.loads((out / "export.json").read_text())
        assert meta["maps"]["height"] == "vendor (Tiles_Displacement.png)", fmt
        assert meta["alpha_mode"] == mode, fmt
        assert float((back["opacity"] - expected["opacity"]).abs().max()) <= STEP, fmt
        assert float((back["ao"] - expected["ao"]).abs().max()) <= STEP, fmt
        assert float((back["height"] - expected["height"]).abs().max()) <= 1e-4, fmt


def test_mtlx_and_usd_connect_opacity(tmp_path):
    folder, _ = _vendor_folder(tmp_path)
    m = load_material(folder)
    vendor = read_vendor_maps(folder, m.height, m.width)
    pytest.importorskip("MaterialX")
    pytest.importorskip("pxr")
    from swatch.export.mtlx import read_mtlx_textures
    from swatch.export.usd import read_usd_textures

    mx = export_material(m, tmp_path / "mx", "mtlx", name="Tiles", vendor=vendor)
    assert read_mtlx_textures(mx / "Tiles.mtlx")["opacity"]["file"] == "Tiles_Opacity.png"
    usd = export_material(m, tmp_path / "usd", "usd", name="Tiles", vendor=vendor)
    assert read_usd_textures(usd / "Tiles.usda")["opacity"]["file"] == "./Tiles_Opacity.png"
    from pxr import Usd, UsdShade

    stage = Usd.Stage.Open(str(usd / "Tiles.usda"))
    surface = UsdShade.Shader(stage.GetPrimAtPath("/Tiles/Materials/Tiles/PreviewSurface"))
    assert surface.GetInput("opacityThreshold").Get() == pytest.approx(0.5)


def test_cli_says_which_maps_are_vendor_and_which_derived(tmp_path, capsys):
    folder, _ = _vendor_folder(tmp_path)
    assert main(["export", str(folder), "--format", "unreal", "-o", str(tmp_path / "ue")]) == 0
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if x.startswith("maps:"))
    assert "ao: vendor (Tiles_AmbientOcclusion.png)" in line
    assert "height: vendor (Tiles_Displacement.png)" in line
    assert "opacity: vendor (Tiles_Opacity.png)" in line
    assert (tmp_path / "ue" / "T_Tiles_Opacity.png").is_file()
    for name in ("Tiles_AmbientOcclusion.png", "Tiles_Displacement.png", "Tiles_Opacity.png"):
        (folder / name).unlink()
    assert (
        main(["export", str(folder), "--format", "unreal", "-o", str(tmp_path / "ue2"), "--ao"])
        == 0
    )
    line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith("maps:"))
    assert line == "maps: ao: derived, height: derived, opacity: none"


def test_shared_material_with_ao_and_displacement(tmp_path, shared_data):
    folder = shared_data / "ambientcg_via_renderer_rs" / "Bricks102_1K-JPG"
    if not folder.is_dir():
        pytest.skip("Bricks102_1K-JPG not in the shared data (../shared/data)")
    m = load_material(folder, size=128)
    vendor = read_vendor_maps(folder, m.height, m.width)
    assert set(vendor.files) == {"ao", "height"}
    out = export_material(m, tmp_path / "hdrp", "hdrp", name="Bricks", vendor=vendor)
    back = read_export(out)
    assert float((back["ao"] - vendor.ao).abs().max()) <= STEP
    assert float((back["height"] - vendor.height).abs().max()) <= 1e-4
    meta = json.loads((out / "export.json").read_text())
    assert meta["maps"]["ao"] == "vendor (Bricks102_1K-JPG_AmbientOcclusion.jpg)"
    # The vendor's displacement is scaled to the relief the normals describe.
    assert meta["height"]["range_px"] > 0
    derived = prepare_maps(m, ao=True)
    assert float((derived.ao - vendor.ao).abs().mean()) > 0.01  # derived AO is another map


def test_an_opaque_opacity_map_is_dropped(tmp_path):
    folder, _ = _vendor_folder(tmp_path)
    Image.fromarray(np.full((H, W), 255, np.uint8)).save(folder / "Tiles_Opacity.png")
    m = load_material(folder)
    maps = prepare_maps(m, vendor=read_vendor_maps(folder, m.height, m.width))
    assert maps.opacity is None and maps.alpha_mode == "OPAQUE"
    assert maps.sources["opacity"] == "none (Tiles_Opacity.png is opaque everywhere)"


def test_tileable_export_tiles_the_vendor_maps_too(tmp_path):
    from swatch.export.height import seam_ratio

    folder, expected = _vendor_folder(tmp_path)
    m = load_material(folder)
    vendor = read_vendor_maps(folder, m.height, m.width)
    assert seam_ratio(vendor.ao) > 3  # AO is a ramp top to bottom: far from seamless
    maps = prepare_maps(m, tileable=True, vendor=vendor)
    assert seam_ratio(maps.ao) < 1.5 and maps.tileable
    # The middle of the map is kept as the vendor made it.
    mid = (slice(None), slice(None), slice(H // 2 - 2, H // 2 + 2), slice(W // 2 - 2, W // 2 + 2))
    assert float((maps.ao[mid] - expected["ao"][mid]).abs().max()) < 1e-6


def test_vendor_height_range_is_fitted_to_the_normals():
    from swatch.export.prepare import vendor_height_range

    v = torch.rand(1, 1, 16, 16, generator=torch.Generator().manual_seed(0))
    assert vendor_height_range(v, 3.0 * v - 1.5) == pytest.approx(3.0, rel=1e-6)
    assert vendor_height_range(v, -v) == 0.0  # inverted relief: no positive scale fits
    assert vendor_height_range(torch.ones(1, 1, 4, 4), torch.rand(1, 1, 4, 4)) == 0.0
