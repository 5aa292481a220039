"""USD (``.usda``) export: a plane mesh bound to a ``UsdPreviewSurface`` material (``usd-core``).

Workflow: where the material fits metal-rough (:attr:`ExportMaps.fits_metal_rough`, the decision
the glTF export makes), UsdPreviewSurface's metallic workflow (``useSpecularWorkflow = 0``:
``diffuseColor`` = base colour, ``metallic``, ``ior`` 1.5 so the dielectric F0 is 0.04), which
every USD renderer supports; otherwise its specular workflow (``useSpecularWorkflow = 1``:
``diffuseColor`` = ρd and ``specularColor`` = F0 as they are). ``export.json`` records which
(``usd_workflow``). ``roughness`` is perceptual (α = r²) as in swatch. An opacity map feeds
``opacity`` (with ``opacityThreshold`` 0.5 for a cut-out). The normal texture is remapped to
[−1, 1] by the UsdUVTexture's ``scale``/``bias`` (with the green flip for ``--normal dx``),
``displacement`` takes the height in UV units.

Stage: Y up, one unit = 1 m as in glTF: the plane is the material's real-world size where it is
known (also in the root prim's ``customData["swatch:size_m"]``), else 2 m across its longer side
(scale the prim to the real size), plane in the XY plane facing +Z like the glTF
export; ``st`` has USD's bottom-left origin.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from swatch.export.engines import export_metadata
from swatch.export.manifest import write_document_textures, write_manifest
from swatch.export.prepare import ExportMaps
from swatch.extras import require


def _pxr():
    require("pxr", "export", "USD export")
    from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade

    return Gf, Sdf, Usd, UsdGeom, UsdShade


def build_stage(maps: ExportMaps, files: dict[str, dict[str, Any]], normal: str = "gl"):
    """An in-memory stage for textures already written (``files`` = manifest entries)."""
    Gf, Sdf, Usd, UsdGeom, UsdShade = _pxr()
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)  # glTF's unit: the plane is 2 m wide in both
    root = UsdGeom.Xform.Define(stage, f"/{maps.name}")
    stage.SetDefaultPrim(root.GetPrim())

    hx, hy = maps.plane_half_size()
    if maps.size_m is not None:
        root.GetPrim().SetCustomDataByKey("swatch:size_m", Gf.Vec2d(*maps.size_m))
    mesh = UsdGeom.Mesh.Define(stage, f"/{maps.name}/Plane")
    mesh.CreatePointsAttr([(-hx, -hy, 0), (hx, -hy, 0), (hx, hy, 0), (-hx, hy, 0)])
    mesh.CreateFaceVertexCountsAttr([4])
    mesh.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    mesh.CreateExtentAttr([(-hx, -hy, 0), (hx, hy, 0)])
    mesh.CreateNormalsAttr([(0, 0, 1)] * 4)
    mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    st = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar(
        "st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex
    )
    st.Set([(0, 0), (1, 0), (1, 1), (0, 1)])

    UsdGeom.Scope.Define(stage, f"/{maps.name}/Materials")
    mat_path = f"/{maps.name}/Materials/{maps.name}"
    material = UsdShade.Material.Define(stage, mat_path)
    surface = UsdShade.Shader.Define(stage, f"{mat_path}/PreviewSurface")
    surface.CreateIdAttr("UsdPreviewSurface")
    metallic = "metallic" in files
    surface.CreateInput("useSpecularWorkflow", Sdf.ValueTypeNames.Int).Set(0 if metallic else 1)
    material.CreateSurfaceOutput().ConnectToSource(surface.ConnectableAPI(), "surface")

    reader = UsdShade.Shader.Define(stage, f"{mat_path}/stReader")
    reader.CreateIdAttr("UsdPrimvarReader_float2")
    reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set("st")
    st_out = reader.CreateOutput("result", Sdf.ValueTypeNames.Float2)
    wrap = "repeat" if maps.tileable else "clamp"

    def texture(key: str, output: str, scale=None, bias=None):
        entry = files[key]
        tex = UsdShade.Shader.Define(stage, f"{mat_path}/{key}Texture")
        tex.CreateIdAttr("UsdUVTexture")
        tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(f"./{entry['file']}")
        tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(st_out)
        space = "sRGB" if entry["colorspace"] == "srgb" else "raw"
        tex.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set(space)
        tex.CreateInput("wrapS", Sdf.ValueTypeNames.Token).Set(wrap)
        tex.CreateInput("wrapT", Sdf.ValueTypeNames.Token).Set(wrap)
        if scale is not None:
            tex.CreateInput("scale", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(*scale))
            tex.CreateInput("bias", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(*bias))
        type_ = Sdf.ValueTypeNames.Float3 if output == "rgb" else Sdf.ValueTypeNames.Float
        return tex.CreateOutput(output, type_)

    def connect(name: str, type_, source) -> None:
        surface.CreateInput(name, type_).ConnectToSource(source)

    if metallic:
        connect("diffuseColor", Sdf.ValueTypeNames.Color3f, texture("basecolor", "rgb"))
        connect("metallic", Sdf.ValueTypeNames.Float, texture("metallic", "r"))
        surface.CreateInput("ior", Sdf.ValueTypeNames.Float).Set(1.5)
    else:
        connect("diffuseColor", Sdf.ValueTypeNames.Color3f, texture("diffuse", "rgb"))
        connect("specularColor", Sdf.ValueTypeNames.Color3f, texture("specular", "rgb"))
    connect("roughness", Sdf.ValueTypeNames.Float, texture("roughness", "r"))
    y = -2 if normal == "dx" else 2
    n_tex = texture("normal", "rgb", scale=(2, y, 2, 1), bias=(-1, -y / 2, -1, 0))
    connect("normal", Sdf.ValueTypeNames.Normal3f, n_tex)
    if "height" in files:
        # displacement = scale · h01 (UV units of a texture 1 unit wide); bias keeps h = 0 at 0.
        s = float(maps.height_scale_uv)
        h_tex = texture("height", "r", scale=(s, s, s, 1), bias=(0, 0, 0, 0))
        connect("displacement", Sdf.ValueTypeNames.Float, h_tex)
    if "ao" in files:
        connect("occlusion", Sdf.ValueTypeNames.Float, texture("ao", "r"))
    if "opacity" in files:
        connect("opacity", Sdf.ValueTypeNames.Float, texture("opacity", "r"))
        if maps.alpha_mode == "MASK":
            surface.CreateInput("opacityThreshold", Sdf.ValueTypeNames.Float).Set(0.5)

    UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(material)
    return stage


def write_usd(maps: ExportMaps, folder: Path, fmt: str, bits: int, normal: str = "gl") -> list[str]:
    """Write textures, ``<name>.usda`` and ``export.json`` into ``folder``."""
    w = write_document_textures(maps, folder, fmt, bits, normal)
    stage = build_stage(maps, w.entries, normal)
    name = f"{maps.name}.usda"
    stage.GetRootLayer().Export(str(folder / name))
    workflow = "metallic" if maps.fits_metal_rough else "specular"
    meta = export_metadata(maps, "usd", normal, document=name, usd_workflow=workflow)
    write_manifest(folder, meta, w.entries)
    return sorted([name, *(e["file"] for e in w.entries.values())])


def package_usdz(usda: Path, target: Path, *, force: bool = False) -> Path:
    """Package a written USD export (``usda`` and the textures it names) into ``target``.

    ``UsdUtils.CreateNewUsdzPackage`` collects the layer and its textures, uncompressed and
    64-byte aligned as the USDZ specification asks; the file then replaces ``target``
    atomically.
    """
    import tempfile

    from pxr import UsdUtils

    from swatch.errors import SwatchError
    from swatch.outputs import write_bytes

    with tempfile.TemporaryDirectory(prefix="swatch-usdz-") as tmp:
        out = Path(tmp) / target.name
        if not UsdUtils.CreateNewUsdzPackage(str(usda), str(out)) or not out.is_file():
            raise SwatchError("USD could not write the .usdz package", path=target)
        return write_bytes(target, out.read_bytes(), force=force)


def read_usd_textures(path: str | Path) -> dict[str, dict[str, Any]]:
    """Open a stage with ``pxr.Usd`` and list ``{surface_input: {file, colorspace, scale, bias}}``."""
    from swatch.errors import SwatchError

    _, _, Usd, _, UsdShade = _pxr()
    stage = Usd.Stage.Open(str(path))
    if stage is None:
        raise SwatchError("USD cannot open the file", path=path)
    out: dict[str, dict[str, Any]] = {}
    for prim in stage.Traverse():
        shader = UsdShade.Shader(prim)
        if not shader or shader.GetIdAttr().Get() != "UsdPreviewSurface":
            continue
        for inp in shader.GetInputs():
            if not inp.HasConnectedSource():
                continue
            (source, _, _) = inp.GetConnectedSource()
            tex = UsdShade.Shader(source.GetPrim())
            file_in = tex.GetInput("file")
            if file_in is None:
                continue

            def val(name: str, tex=tex):
                i = tex.GetInput(name)
                return None if i is None else i.Get()

            out[inp.GetBaseName()] = {
                "file": file_in.Get().path,
                "resolved": file_in.Get().resolvedPath,
                "colorspace": val("sourceColorSpace"),
                "scale": None if val("scale") is None else tuple(val("scale")),
                "bias": None if val("bias") is None else tuple(val("bias")),
            }
    return out
