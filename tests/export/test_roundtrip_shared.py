"""Every export of every real material in ``../shared/data`` loads back (at 256 px).

Two checks per format: the files hold exactly what the exporter meant to write (metal-rough fit,
roughness, normals, height, AO: within 8-bit quantisation), and the swatch model re-derived from
them matches the loaded material within quantisation plus the measured metal-rough fit error.
"""

from __future__ import annotations

import pytest
import torch

from swatch.color import linear_to_srgb
from swatch.export import FORMATS, export_material
from swatch.export.gltf import read_glb
from swatch.export.prepare import prepare_maps
from swatch.maps import metal_rough_to_diffuse_specular
from swatch.readers import load_material
from swatch.readers.export_folder import read_export

pytestmark = pytest.mark.usefixtures("single_thread")

SRGB_STEP = 1.01 / 255
LINEAR_STEP = 0.51 / 255
HEIGHT_STEP = 0.51 / 65535  # heights are 16-bit


def _p999(x: torch.Tensor) -> float:
    return float(torch.quantile(x.flatten().double(), 0.999))


def _srgb_diff(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    return (linear_to_srgb(a) - linear_to_srgb(b)).abs()


def test_all_formats_round_trip(tmp_path, shared_data, expected_folder):
    folder = shared_data / expected_folder
    if not folder.is_dir():
        pytest.skip(
            f"{expected_folder} not in the shared data — put the sample materials at ../shared/data beside the repository (or set SWATCH_TEST_DATA)"
        )
    m = load_material(folder, size=256)
    ref = prepare_maps(m, ao=True)
    for fmt in FORMATS:
        if fmt == "usdz":  # the usd folder, packaged: checked by tests/export/test_usd.py
            continue
        out = tmp_path / (f"{fmt}.glb" if fmt == "gltf" else fmt)
        export_material(m, out, fmt, name=folder.name, ao=True)
        back = read_glb(out) if fmt == "gltf" else read_export(out)
        where = f"{expected_folder} → {fmt}"
        assert float((back["roughness"] - m.roughness).abs().max()) <= LINEAR_STEP, where
        assert float((back["normal"] * m.normal).sum(1).min()) > 0.9995, where  # within ~1.8°
        assert float((back["ao"] - ref.ao).abs().max()) <= LINEAR_STEP, where
        if fmt != "gltf":
            assert float((back["height"] - ref.height).abs().max()) <= HEIGHT_STEP, where
        if "basecolor" in back and "specular_color" not in back:
            assert float(_srgb_diff(back["basecolor"], ref.basecolor).max()) <= SRGB_STEP, where
            assert float((back["metallic"] - ref.metallic).abs().max()) <= LINEAR_STEP, where
        # The swatch model, as a renderer of this format would rebuild it.
        if "specular_color" in back or ("diffuse" in back and "basecolor" not in back):
            # ρd and ρs stored as they are (USD's specular workflow, glTF's specular extension)
            assert float(_srgb_diff(back["diffuse"], m.diffuse).max()) <= SRGB_STEP, where
            assert float(_srgb_diff(back["specular"], m.specular).max()) <= SRGB_STEP, where
        else:
            # d = b(1−m), s = lerp(0.04, b, m) from an 8-bit sRGB base and an 8-bit metalness:
            # linear error ≤ 2.4·½ + ½ steps, plus what the metal-rough fit itself misses.
            d, s = metal_rough_to_diffuse_specular(back["basecolor"], back["metallic"])
            tol = 2 / 255 + ref.fit_error
            assert _p999((d - m.diffuse).abs()) <= tol, where
            assert _p999((s - m.specular).abs()) <= tol, where
