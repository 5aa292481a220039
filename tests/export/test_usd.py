"""USD export: opens with pxr.Usd, passes USD's own validators, and its textures load back."""

from __future__ import annotations

import pytest
import torch

from swatch.color import linear_to_srgb
from swatch.export import export_material, read_export
from swatch.export.textures import read_texture
from swatch.export.usd import read_usd_textures
from swatch.maps import decode_normal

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
    tex = read_usd_textures(out / "pattern.usda")
    assert set(tex) == {
        "diffuseColor",
        "specularColor",
        "roughness",
        "normal",
        "displacement",
        "occlusion",
    }
    # Specular workflow: the swatch maps go in unchanged, whether or not they fit metal-rough.
    d = read_texture(tex["diffuseColor"]["resolved"], "srgb")
    s = read_texture(tex["specularColor"]["resolved"], "srgb")
    assert tex["diffuseColor"]["colorspace"] == "sRGB" and tex["roughness"]["colorspace"] == "raw"
    assert float((linear_to_srgb(d) - linear_to_srgb(m.diffuse)).abs().max()) <= SRGB_TOL
    assert float((linear_to_srgb(s) - linear_to_srgb(m.specular)).abs().max()) <= SRGB_TOL
    # The normal goes through the texture's scale/bias: apply them as a renderer would.
    raw = read_texture(tex["normal"]["resolved"])
    scale = torch.tensor(tex["normal"]["scale"][:3]).view(1, 3, 1, 1)
    bias = torch.tensor(tex["normal"]["bias"][:3]).view(1, 3, 1, 1)
    n = torch.nn.functional.normalize(raw * scale + bias, dim=1)
    assert float((n * m.normal).sum(1).min()) > 0.9998
    assert not _validation_errors(out / "pattern.usda")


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


def test_exr_textures_are_raw(tmp_path, material):
    pytest.importorskip("OpenEXR")
    out = export_material(material, tmp_path / "usd", "usd", texture_format="exr", name="e")
    tex = read_usd_textures(out / "e.usda")
    assert (
        tex["diffuseColor"]["file"].endswith(".exr") and tex["diffuseColor"]["colorspace"] == "raw"
    )
    d = read_texture(tex["diffuseColor"]["resolved"])
    assert float((d - material.diffuse).abs().max()) < 1e-3  # half floats
