"""USD (``.usd``, ``.usda``, ``.usdc``, ``.usdz``) materials, read with ``usd-core`` (``pxr``).

The material bound to the first mesh (else the first material) is read; its surface must be a
``UsdPreviewSurface``. Each input is a ``UsdUVTexture`` output (``rgb``, ``r``, ``g``, ``b``,
``a``: the channel) with value = texel · ``scale`` + ``bias``, or a constant (the
specification's default where it is not authored):

* ``useSpecularWorkflow = 1``: ``diffuseColor`` and ``specularColor`` (F0) as they are;
  otherwise ``diffuseColor`` is the base colour, ``metallic`` the metalness and the dielectric
  F0 = ((ior − 1)/(ior + 1))².
* ``sourceColorSpace``: ``sRGB`` decodes, ``raw`` does not, ``auto`` decodes colour inputs only.
* ``normal``: tangent space with +Y along +t (OpenGL); a negative green ``scale`` (the DirectX
  flip ``swatch export --format usd --normal dx`` writes) marks the file DirectX. The map is
  checked against that.
* ``UsdTransform2d`` on the texture coordinates is not applied (warned).

A ``.usdz`` is a zip archive: it is extracted (with :mod:`swatch.readers.archive`'s guards) into
``tmp`` and its first layer opened, so its textures are ordinary files.

Before the stage is composed, every layer it would pull in (sublayers, references, payloads,
clips) is checked, layer by layer, to lie inside the document's folder or package, as every
texture is (:func:`swatch.readers.containment.contained`); at most :data:`MAX_LAYERS` layers.
"""

from __future__ import annotations

import re
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from swatch.errors import SwatchError
from swatch.extras import require
from swatch.maps import Svbrdf
from swatch.readers.archive import extract_zip
from swatch.readers.assemble import MaterialDesc, Slot, Texture, assemble
from swatch.readers.boundary import errors_name, reader_errors, relabel
from swatch.readers.containment import archive_root, contained
from swatch.readers.gltf import f0_from_ior
from swatch.readers.report import MaterialReport

_FIX_BROKEN = "re-export or re-download it"
_DEFAULTS: dict[str, Any] = {
    "diffuseColor": (0.18, 0.18, 0.18),
    "specularColor": (0.0, 0.0, 0.0),
    "roughness": 0.5,
    "metallic": 0.0,
    "ior": 1.5,
    "useSpecularWorkflow": 0,
}
_CHANNEL = {"rgb": "RGB", "r": "R", "g": "G", "b": "B", "a": "A"}
# Layers one document may compose (its own, sublayers, references, payloads).
MAX_LAYERS = 256


def _pxr():
    require("pxr", "export", "reading USD", package="usd-core")
    from pxr import Usd, UsdGeom, UsdShade

    return Usd, UsdGeom, UsdShade


def _tuple(v: Any) -> tuple[float, ...]:
    try:
        return tuple(float(x) for x in v)
    except TypeError:
        return (float(v),)


@dataclass
class _Source:
    """What feeds a UsdPreviewSurface input: a texture's output, or a value."""

    texture: Any = None
    output: str = ""
    value: Any = None


def _tf_message(e: BaseException) -> str:
    """The user's part of a ``pxr.Tf.ErrorException``: the first message, without the C++
    function, source file and the layer's own path (the error names the file already)."""
    text = " ".join(str(e).split())
    m = re.search(r"Error in '[^']*' at line \d+ in file \S+ : '(.*?)'(?: Error in|$)", text)
    if m:
        text = m.group(1)
        text = re.sub(r"^\S+?\.usd[acz]?:(\d+):(\d+):\s*", r"line \1, column \2: ", text)
    return text[:160]


def root_layer_of_usdz(folder: Path, names: list[str], archive: str | Path | None = None) -> Path:
    """The first USD layer of an extracted ``.usdz`` (the package's root, by its spec).

    Args:
        folder: where the package was extracted.
        names: its member names, in archive order.
        archive: the ``.usdz`` itself, which the error names.
    """
    for name in names:
        if Path(name).suffix.lower() in (".usd", ".usda", ".usdc"):
            return folder / name
    raise SwatchError(
        "holds no USD layer (.usd, .usda or .usdc)", path=archive, fix="re-export the .usdz"
    )


def check_layers(path: Path, label: Path) -> None:
    """Refuse a stage that would compose a layer outside its document's folder or package.

    Each layer is opened (parsed, not composed) only once it has passed the check, so nothing
    outside is read.
    """
    from pxr import Sdf

    seen: set[str] = set()
    todo = [str(path)]
    while todo:
        layer_path = todo.pop()
        if layer_path in seen:
            continue
        seen.add(layer_path)
        if len(seen) > MAX_LAYERS:
            raise SwatchError(
                f"composes more than {MAX_LAYERS} layers", path=label, fix=_FIX_BROKEN
            )
        try:
            layer = Sdf.Layer.FindOrOpen(layer_path)
        except Exception as e:  # pxr.Tf.ErrorException on parse errors
            if layer_path == str(path):
                raise SwatchError(
                    f"is not a readable USD file ({_tf_message(e)})",
                    path=label,
                    fix=_FIX_BROKEN,
                ) from None
            continue  # a broken sublayer: Stage.Open reports it
        if layer is None:
            continue
        deps = [*layer.GetCompositionAssetDependencies(), *layer.GetExternalAssetDependencies()]
        for dep in deps:
            if not dep:
                continue
            absolute = layer.ComputeAbsolutePath(dep) or dep
            contained(absolute, path, what="a layer", shown=dep)
            todo.append(absolute)


class _Reader:
    def __init__(self, path: Path, label: Path) -> None:
        self.Usd, self.UsdGeom, self.UsdShade = _pxr()
        self.path, self.label = path, label
        check_layers(path, label)
        try:
            self.stage = self.Usd.Stage.Open(str(path))
        except Exception as e:  # pxr.Tf.ErrorException on parse errors
            raise SwatchError(
                f"is not a readable USD file ({_tf_message(e)})", path=label, fix=_FIX_BROKEN
            ) from None
        if self.stage is None:
            raise SwatchError("is not a readable USD file", path=label, fix=_FIX_BROKEN)
        self.warnings: list[str] = []

    def material(self) -> tuple[Any, str, int]:
        UsdShade = self.UsdShade
        materials = [p for p in self.stage.Traverse() if p.IsA(UsdShade.Material)]
        for prim in self.stage.Traverse():
            if prim.IsA(self.UsdGeom.Mesh):
                bound, _ = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()
                if bound:
                    return bound, str(bound.GetPath()), len(materials)
        if not materials:
            raise SwatchError(
                "USD file has no material", path=self.label, fix="export the mesh with its material"
            )
        return UsdShade.Material(materials[0]), str(materials[0].GetPath()), len(materials)

    def surface(self, material: Any) -> Any:
        shader = material.ComputeSurfaceSource()[0]
        if not shader:
            raise SwatchError(
                f"material {material.GetPath()} has no surface shader",
                path=self.label,
                fix=_FIX_BROKEN,
            )
        ident = shader.GetIdAttr().Get()
        if ident != "UsdPreviewSurface":
            raise SwatchError(
                f"material {material.GetPath()} uses shader {ident}; swatch reads UsdPreviewSurface",
                path=self.label,
                fix="export the material as UsdPreviewSurface (or pass its .mtlx)",
            )
        return shader

    def source(self, shader: Any, name: str) -> _Source:
        """The texture output feeding input ``name`` (through node graphs), or its value."""
        inp = shader.GetInput(name)
        attrs = inp.GetValueProducingAttributes() if inp else []
        if not attrs:
            return _Source(value=_DEFAULTS.get(name))
        attr = attrs[0]
        if attr.GetName().startswith("outputs:"):
            return _Source(self.UsdShade.Shader(attr.GetPrim()), attr.GetName().split(":", 1)[1])
        value = attr.Get()
        return _Source(value=_DEFAULTS.get(name) if value is None else value)

    def texture(self, tex: Any, out: str, what: str, colour: bool) -> Texture:
        ident = tex.GetIdAttr().Get()
        if ident != "UsdUVTexture":
            raise SwatchError(
                f"{what} is fed by a {ident} shader; swatch reads UsdUVTexture",
                path=self.label,
                fix="connect the texture directly",
            )
        file_in = tex.GetInput("file")
        asset = file_in.Get() if file_in else None
        if asset is None or not asset.path:
            raise SwatchError(
                f"{what}: texture {tex.GetPath()} has no file", path=self.label, fix=_FIX_BROKEN
            )
        resolved = contained(
            asset.resolvedPath or asset.path, self.path, what="the texture", shown=asset.path
        )
        space_in = tex.GetInput("sourceColorSpace")
        space = str(space_in.Get()) if space_in and space_in.Get() else "auto"
        srgb = space == "sRGB" or (space == "auto" and colour)
        kw: dict[str, Any] = {}
        for key in ("scale", "bias"):
            i = tex.GetInput(key)
            if i and i.Get() is not None:
                kw[key] = _tuple(i.Get())[:3]
        st = tex.GetInput("st")
        if st:
            for a in st.GetValueProducingAttributes():
                s = self.UsdShade.Shader(a.GetPrim())
                if s and s.GetIdAttr().Get() == "UsdTransform2d":
                    self.warnings.append(f"{what}: UsdTransform2d is not applied")
        label = asset.path[2:] if asset.path.startswith("./") else asset.path
        return Texture(
            resolved,
            label,
            channel=_CHANNEL.get(out, "RGB"),
            colorspace="sRGB" if srgb else "linear",
            **kw,
        )

    def slot(self, shader: Any, name: str, channels: int) -> Slot:
        src = self.source(shader, name)
        if src.texture is not None:
            tex = self.texture(src.texture, src.output, name, colour=channels == 3)
            return Slot(tex, (1.0,) * channels, name)
        vals = _tuple(src.value)
        return Slot(None, vals[:channels] if len(vals) >= channels else vals * channels, name)

    def describe(self) -> MaterialDesc:
        material, name, count = self.material()
        shader = self.surface(material)
        choices = [f"material {name} (UsdPreviewSurface)"]
        if count > 1:
            choices.append(f"{count} materials in the stage: {name} is read")
        spec_workflow = int(_tuple(self.source(shader, "useSpecularWorkflow").value or 0)[0]) == 1
        color = self.slot(shader, "diffuseColor", 3)
        rough = self.slot(shader, "roughness", 1)
        if rough.texture is not None and rough.texture.channel == "RGB":
            rough.texture.channel = "gray"
        metal: Slot | None = None
        if spec_workflow:
            model, specular = "diffuse-specular", self.slot(shader, "specularColor", 3)
        else:
            model = "metal-rough"
            metal = self.slot(shader, "metallic", 1)
            ior = float(_tuple(self.source(shader, "ior").value or 1.5)[0])
            f0 = f0_from_ior(ior)
            specular = None if abs(f0 - 0.04) < 1e-6 else Slot(None, (f0,) * 3, f"ior {ior:g}")
        normal, flip = None, False
        src = self.source(shader, "normal")
        if src.texture is not None:
            normal = self.texture(src.texture, src.output, "normal", colour=False)
            scale = normal.scale if isinstance(normal.scale, tuple) else (normal.scale,) * 3
            flip = len(scale) >= 2 and scale[1] < 0
            if normal.scale == 1.0:
                self.warnings.append(
                    "normal: the texture has no scale/bias to [−1, 1]; read as (n + 1)/2"
                )
            normal.as_normal_map()
        ignored = []
        for key, why in (
            ("occlusion", "ambient occlusion is not used"),
            ("displacement", "displacement is not used"),
            ("emissiveColor", "emission is not used"),
        ):
            if self.source(shader, key).texture is not None:
                ignored.append((key, why))
        return MaterialDesc(
            path=self.label,
            layout="USD",
            model=model,
            color=color,
            roughness=rough,
            metallic=metal,
            specular=specular,
            normal=normal,
            normal_stated="dx" if flip else "gl",
            normal_stated_by="USD texture scale",
            choices=choices,
            warnings=self.warnings,
            ignored=ignored,
        )


def describe(path: str | Path, label: str | Path | None = None) -> MaterialDesc:
    """The :class:`~swatch.readers.assemble.MaterialDesc` of a USD layer.

    Args:
        path: the layer to open (for a ``.usdz``, its extracted root layer).
        label: the file to name in messages and the report (the ``.usdz`` itself).
    """
    path = Path(path)
    return _Reader(path, Path(label) if label is not None else path).describe()


def read(path: Path, size: int | None, normal_convention: str) -> tuple[Svbrdf, MaterialReport]:
    """Read a ``.usd``/``.usda``/``.usdc`` material, or a ``.usdz`` (extracted first).

    Args:
        path: the document.
        size: resample to this many pixels on the long side; None keeps the colour map's size.
        normal_convention: ``"auto"``, ``"gl"`` or ``"dx"``.
    """
    if path.suffix.lower() != ".usdz":
        return assemble(describe(path), size, normal_convention)
    with tempfile.TemporaryDirectory(prefix="swatch-usdz-") as tmp:
        with errors_name(Path(tmp), f"{path}/"), archive_root(tmp), reader_errors(path, "USD"):
            names = extract_zip(path, tmp)
            root = root_layer_of_usdz(Path(tmp), names, archive=path)
            svbrdf, report = assemble(describe(root, label=path), size, normal_convention)
        relabel(report, Path(tmp), path)
        return svbrdf, report
