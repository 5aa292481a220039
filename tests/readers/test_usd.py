"""USD inputs: swatch's own .usda (and a .usdz of it) read back; metallic workflow; errors."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from PIL import Image

from swatch.errors import SwatchError
from swatch.export import export_material
from swatch.readers import load_exemplars_with_report, load_material_with_report

pytest.importorskip("pxr")
pytestmark = pytest.mark.usefixtures("single_thread")


@pytest.mark.parametrize("fits", [True, False])
@pytest.mark.parametrize("normal", ["gl", "dx"])
def test_usda_reads_back(tmp_path, fits, normal, make_relief, same_maps):
    m = make_relief(fits=fits)
    out = export_material(m, tmp_path / "usd", "usd", name="wall", normal=normal)
    read, report = load_material_with_report(out / "wall.usda")
    assert report.layout == "USD"
    assert report.model == ("metal-rough" if fits else "diffuse-specular")  # the USD workflow
    conv = report.map("normal").convention
    assert (
        conv.startswith("OpenGL" if normal == "gl" else "DirectX") and "USD texture scale" in conv
    )
    same_maps(read, m)
    assert not report.warnings, report.warnings


def test_usdc_reads_back(tmp_path, make_relief, same_maps):
    from pxr import Sdf

    m = make_relief()
    out = export_material(m, tmp_path / "usd", "usd", name="wall")
    assert Sdf.Layer.FindOrOpen(str(out / "wall.usda")).Export(str(out / "wall.usdc"))
    read, _ = load_material_with_report(out / "wall.usdc")
    same_maps(read, m)


def test_usdz_package_reads_back(tmp_path, make_relief, same_maps):
    from pxr import UsdUtils

    m = make_relief(fits=False)
    out = export_material(m, tmp_path / "usd", "usd", name="wall")
    usdz = tmp_path / "wall.usdz"
    assert UsdUtils.CreateNewUsdzPackage(str(out / "wall.usda"), str(usdz))
    mats, report = load_exemplars_with_report(usdz)
    same_maps(mats[0], m)
    assert report.path == usdz
    assert report.map("diffuse").file.name == "wall_Diffuse.png"


_METAL_WORKFLOW = """#usda 1.0
def Material "Steel"
{
    token outputs:surface.connect = </Steel/Surface.outputs:surface>
    def Shader "Surface"
    {
        uniform token info:id = "UsdPreviewSurface"
        color3f inputs:diffuseColor.connect = </Steel/Base.outputs:rgb>
        float inputs:roughness.connect = </Steel/Orm.outputs:g>
        float inputs:metallic.connect = </Steel/Orm.outputs:b>
        float inputs:ior = 2
        token outputs:surface
    }
    def Shader "Base"
    {
        uniform token info:id = "UsdUVTexture"
        asset inputs:file = @base.png@
        token inputs:sourceColorSpace = "auto"
        float3 outputs:rgb
    }
    def Shader "Orm"
    {
        uniform token info:id = "UsdUVTexture"
        asset inputs:file = @orm.png@
        token inputs:sourceColorSpace = "raw"
        float outputs:g
        float outputs:b
    }
}
"""


def test_metallic_workflow_with_channel_outputs(tmp_path):
    rng = np.random.default_rng(1)
    base = rng.integers(0, 256, (8, 8, 3), dtype=np.uint8)
    orm = rng.integers(0, 256, (8, 8, 3), dtype=np.uint8)
    Image.fromarray(base).save(tmp_path / "base.png")
    Image.fromarray(orm).save(tmp_path / "orm.png")
    (tmp_path / "steel.usda").write_text(_METAL_WORKFLOW)
    m, report = load_material_with_report(tmp_path / "steel.usda")
    assert report.model == "metal-rough"
    assert report.map("roughness").channels == "G" and report.map("metallic").channels == "B"
    torch.testing.assert_close(m.roughness[0, 0], torch.from_numpy(orm[..., 1] / 255).float())
    metal = torch.from_numpy(orm[..., 2] / 255).float()
    from swatch.color import srgb_to_linear

    b = srgb_to_linear(torch.from_numpy(base / 255).float().permute(2, 0, 1))
    f0 = (1 / 3) ** 2
    torch.testing.assert_close(m.specular[0], f0 * (1 - metal) + b * metal, atol=1e-6, rtol=0)
    assert torch.all(m.normal[:, 2] == 1)


def test_errors_name_file_and_fix(tmp_path):
    bad = tmp_path / "bad.usda"
    bad.write_text("#usda 1.0\ndef Xform (((\n")
    with pytest.raises(SwatchError, match=r"bad\.usda: is not a readable USD file.*re-export"):
        load_material_with_report(bad)
    other = tmp_path / "other.usda"
    other.write_text(
        _METAL_WORKFLOW.replace('"UsdPreviewSurface"', '"ND_standard_surface_surfaceshader"')
    )
    with pytest.raises(SwatchError, match="swatch reads UsdPreviewSurface"):
        load_material_with_report(other)
    (tmp_path / "steel.usda").write_text(_METAL_WORKFLOW)
    with pytest.raises(SwatchError, match=r"texture base\.png is missing"):
        load_material_with_report(tmp_path / "steel.usda")


def test_usdz_without_a_layer_names_the_file(tmp_path):
    import zipfile

    usdz = tmp_path / "empty.usdz"
    with zipfile.ZipFile(usdz, "w") as z:
        z.writestr("basecolor.png", b"not a layer")
    with pytest.raises(SwatchError) as e:
        load_material_with_report(usdz)
    assert str(e.value).startswith(f"{usdz}: holds no USD layer"), str(e.value)


def test_parse_errors_say_where_not_which_cpp_function(tmp_path):
    bad = tmp_path / "bad.usda"
    bad.write_text('#usda 1.0\ndef Material "M" {{{{\n')
    with pytest.raises(SwatchError, match=r"bad\.usda: is not a readable USD file \(line 2") as e:
        load_material_with_report(bad)
    assert "pxrInternal" not in str(e.value) and ".cpp" not in str(e.value)
