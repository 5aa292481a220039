"""USD export: opens with pxr.Usd, passes USD's own validators, and its textures load back."""

from __future__ import annotations

import json
import zipfile

import pytest
import torch

from swatch.color import linear_to_srgb
from swatch.export import export_material
from swatch.export.prepare import prepare_maps
from swatch.export.usd import read_usd_textures
from swatch.maps import decode_normal
from swatch.readers import load_material
from swatch.readers.decode import read_texture
from swatch.readers.export_folder import read_export

pytestmark = pytest.mark.usefixtures("single_thread")
pxr = pytest.importorskip("pxr")
from pxr import Usd, UsdGeom, UsdShade  # noqa: E402

SRGB_TOL = 1.01 / 255


def _validation_errors(path) -> list[str]:
    UsdValidation = pytest.importorskip("pxr.UsdValidation")
    reg = UsdValidation.ValidationRegistry()
    validators = [
        reg.GetOrLoadValidatorByName(m.name) for m in reg.GetAllValidatorMetadata() if not m.isSuite
    ]
    errors = UsdValidation.ValidationContext(validators).Validate(Usd.Stage.Open(str(path)))
    return [f"{e.GetName()}: {e.GetMessage()}" for e in errors]


@pytest.mark.parametrize("fits", [True, False])
def test_stage_opens_and_maps_round_trip(tmp_path, make_material, fits):
    m = make_material(fits=fits)
    out = export_material(m, tmp_path / "usd", "usd", name="pattern", ao=True)
    stage = Usd.Stage.Open(str(out / "pattern.usda"))
    assert stage is not None and stage.GetDefaultPrim().GetName() == "pattern"
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/pattern/Plane"))
    material, _ = UsdShade.MaterialBindingAPI(mesh.GetPrim()).ComputeBoundMaterial()
    assert material.GetPath() == "/pattern/Materials/pattern"
    surface = UsdShade.Shader(stage.GetPrimAtPath("/pattern/Materials/pattern/PreviewSurface"))
    tex = read_usd_textures(out / "pattern.usda")
    meta = json.loads((out / "export.json").read_text())
    colour = {"diffuseColor", "metallic"} if fits else {"diffuseColor", "specularColor"}
    assert set(tex) == colour | {"roughness", "normal", "displacement", "occlusion"}
    assert tex["diffuseColor"]["colorspace"] == "sRGB" and tex["roughness"]["colorspace"] == "raw"
    d = read_texture(tex["diffuseColor"]["resolved"], "srgb")
    if fits:
        # Metallic workflow: the one metal-rough decision of the glTF export says it fits.
        ref = prepare_maps(m)
        assert ref.fits_metal_rough
        assert surface.GetInput("useSpecularWorkflow").Get() == 0
        assert surface.GetInput("ior").Get() == pytest.approx(1.5)  # dielectric F0 = 0.04
        assert meta["usd_workflow"] == "metallic"
        metal = read_texture(tex["metallic"]["resolved"])
        assert float((linear_to_srgb(d) - linear_to_srgb(ref.basecolor)).abs().max()) <= SRGB_TOL
        assert float((metal - ref.metallic).abs().max()) <= 0.51 / 255
    else:
        # Specular workflow: the swatch maps go in unchanged.
        assert surface.GetInput("useSpecularWorkflow").Get() == 1
        assert meta["usd_workflow"] == "specular"
        s = read_texture(tex["specularColor"]["resolved"], "srgb")
        assert float((linear_to_srgb(d) - linear_to_srgb(m.diffuse)).abs().max()) <= SRGB_TOL
        assert float((linear_to_srgb(s) - linear_to_srgb(m.specular)).abs().max()) <= SRGB_TOL
    # The normal goes through the texture's scale/bias: apply them as a renderer would.
    raw = read_texture(tex["normal"]["resolved"])
    scale = torch.tensor(tex["normal"]["scale"][:3]).view(1, 3, 1, 1)
    bias = torch.tensor(tex["normal"]["bias"][:3]).view(1, 3, 1, 1)
    n = torch.nn.functional.normalize(raw * scale + bias, dim=1)
    assert float((n * m.normal).sum(1).min()) > 0.9998
    assert not _validation_errors(out / "pattern.usda")
    # swatch's own USD reader rebuilds the material either way.
    read = load_material(out / "pattern.usda")
    for got, want in ((read.diffuse, m.diffuse), (read.specular, m.specular)):
        assert float((linear_to_srgb(got) - linear_to_srgb(want)).abs().max()) <= SRGB_TOL


def _compliance_errors(path) -> list[str]:
    """USD's compliance check of a package: ``UsdUtils.ComplianceChecker`` (ARKit rules) where
    this usd-core has it, else the ``UsdValidation`` validators, USDZ ones included."""
    from pxr import UsdUtils

    checker_type = getattr(UsdUtils, "ComplianceChecker", None)
    if checker_type is not None:
        checker = checker_type(arkit=True, skipARKitRootLayerCheck=False)
        checker.CheckCompliance(str(path))
        return list(checker.GetErrors()) + list(checker.GetFailedChecks())
    return _validation_errors(path)


@pytest.mark.parametrize("fits", [True, False])
def test_usdz_package_is_compliant_and_reads_back(tmp_path, make_material, fits):
    from swatch.readers import load_material_with_report

    m = make_material(fits=fits)
    out = export_material(m, tmp_path / "m.usdz", "usdz", name="pattern", ao=True)
    assert out == tmp_path / "m.usdz" and out.is_file()
    stage = Usd.Stage.Open(str(out))
    assert stage is not None and stage.GetDefaultPrim().GetName() == "pattern"
    with zipfile.ZipFile(out) as z:
        names = z.namelist()
        assert names[0] == "pattern.usda"  # the root layer comes first
        assert all(i.compress_type == zipfile.ZIP_STORED for i in z.infolist())
    assert "pattern_Normal.png" in names and "export.json" not in names
    assert not _compliance_errors(out)
    read, report = load_material_with_report(out)
    assert report.path == out
    srgb = linear_to_srgb  # within one 8-bit step, in the sRGB encoding the files use
    assert float((srgb(read.diffuse) - srgb(m.diffuse)).abs().max()) <= SRGB_TOL
    assert float((srgb(read.specular) - srgb(m.specular)).abs().max()) <= SRGB_TOL
    assert float((read.roughness - m.roughness).abs().max()) <= 0.51 / 255
    assert float((read.normal * m.normal).sum(1).min()) > 0.9998


def test_compliance_check_can_fail(tmp_path, material):
    """A package whose texture is missing must not pass the same check."""
    out = export_material(material, tmp_path / "m.usdz", "usdz", name="p")
    broken = tmp_path / "broken.usdz"
    with zipfile.ZipFile(out) as z, zipfile.ZipFile(broken, "w", zipfile.ZIP_STORED) as b:
        for info in z.infolist():
            if not info.filename.endswith("_Normal.png"):
                b.writestr(info, z.read(info))
    assert _compliance_errors(broken)


def test_usdz_options(tmp_path, material):
    from swatch.errors import SwatchError

    with pytest.raises(SwatchError, match="cannot be stored in USDZ"):
        export_material(material, tmp_path / "m.usdz", "usdz", texture_format="exr")
    assert export_material(material, tmp_path / "d", "usdz", name="w").name == "w.usdz"
    with pytest.raises(SwatchError, match="--force"):
        export_material(material, tmp_path / "d", "usdz", name="w")


def test_directx_normals_use_a_flipped_scale(tmp_path, material):
    out = export_material(material, tmp_path / "usd", "usd", name="dx", normal="dx")
    tex = read_usd_textures(out / "dx.usda")
    raw = read_texture(tex["normal"]["resolved"])
    assert (
        float((decode_normal(raw)[:, 1] + material.normal[:, 1]).abs().max()) < 0.01
    )  # green stored flipped
    scale = torch.tensor(tex["normal"]["scale"][:3]).view(1, 3, 1, 1)
    bias = torch.tensor(tex["normal"]["bias"][:3]).view(1, 3, 1, 1)
    n = torch.nn.functional.normalize(raw * scale + bias, dim=1)
    assert float((n * material.normal).sum(1).min()) > 0.9998
    assert float((read_export(out)["normal"] * material.normal).sum(1).min()) > 0.9998


def test_exr_textures_are_raw(tmp_path, coloured_specular):
    pytest.importorskip("OpenEXR")
    out = export_material(
        coloured_specular, tmp_path / "usd", "usd", texture_format="exr", name="e"
    )
    tex = read_usd_textures(out / "e.usda")
    assert (
        tex["diffuseColor"]["file"].endswith(".exr") and tex["diffuseColor"]["colorspace"] == "raw"
    )
    d = read_texture(tex["diffuseColor"]["resolved"])
    assert float((d - coloured_specular.diffuse).abs().max()) < 1e-3  # half floats
