"""MaterialX (``.mtlx``) materials, read with the ``materialx`` package.

The first ``surfacematerial`` is read; its surface shader may be ``standard_surface``,
``open_pbr_surface``, ``gltf_pbr`` or ``UsdPreviewSurface``. For each input the reader follows
the connection upstream (through node graphs, ``normalmap``, ``convert``, ``extract`` /
``separate3`` channel picks and arithmetic nodes) to the first node with a ``file`` input
(``image``, ``tiledimage``, ``gltf_image``, ``UsdUVTexture``); an unconnected input is a
constant (the node definition's default where it is not set).

* Colour: ``base_color`` × the ``base`` weight, sRGB where the file input's colour space is
  ``srgb_texture`` (MaterialX's own default is linear; a colour texture without a colour space
  is read linear, with a warning).
* Dielectric F0 = ``specular`` · ``specular_color`` · ((IOR − 1)/(IOR + 1))². Where the IOR is
  itself a graph and ``specular_color`` is textured — how ``swatch export --format mtlx`` writes
  a coloured F0 — the texture is F0. ambientCG's documents set ``specular`` to 0 and put the
  reflection in the ``coat`` layer; the coat then stands for the specular layer.
* Normals: a ``normalmap`` node reads OpenGL (+Y up) tangent-space maps; a ``multiply`` by a
  vector with a negative y on the way (the DirectX flip ``swatch export`` writes) marks the file
  DirectX. The map is checked against that.
* ``uvtiling``/``uvoffset`` other than identity and texture coordinate transforms are not
  applied (warned).

Every ``file`` input and every ``xi:include`` must lie inside the document's folder
(:func:`swatch.readers.containment.contained`). The graph walk visits each node once
(memoised), so a graph whose nodes all feed each other costs as many steps as it has nodes; a
cycle, or a chain deeper than 64 nodes, is an error naming the node.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from swatch.errors import SwatchError
from swatch.extras import require
from swatch.maps import Svbrdf
from swatch.readers.assemble import MaterialDesc, Slot, Texture, assemble
from swatch.readers.containment import contained
from swatch.readers.gltf import f0_from_ior
from swatch.readers.report import MaterialReport

_FIX_BROKEN = "re-export or re-download it"
_MAX_DEPTH = 64
_SRGB = {"srgb_texture", "srgb_rec709", "g22_rec709", "g18_rec709", "srgb_displayp3"}
# One-letter swizzle channels (vector or colour names) → the image channel they pick.
_SWIZZLE = {"r": "R", "g": "G", "b": "B", "a": "A", "x": "R", "y": "G", "z": "B"}
_PICK = {"outr": "R", "outg": "G", "outb": "B", "outa": "A", "outx": "R", "outy": "G", "outz": "B"}


@dataclass
class _Shader:
    """Input names of one shading model (None: the model has no such input)."""

    color: str
    color_weight: str | None
    metal: str | None
    rough: str
    spec_weight: str | None
    spec_color: str | None
    ior: str | None
    normal: str
    defaults: dict[str, Any] = field(default_factory=dict)
    spec_workflow: bool = False


_SHADERS = {
    "standard_surface": _Shader(
        "base_color", "base", "metalness", "specular_roughness", "specular",
        "specular_color", "specular_IOR", "normal",
        {"base": 0.8, "base_color": (0.8, 0.8, 0.8), "metalness": 0.0, "specular": 1.0,
         "specular_color": (1.0, 1.0, 1.0), "specular_roughness": 0.2, "specular_IOR": 1.5,
         "coat": 0.0, "coat_color": (1.0, 1.0, 1.0), "coat_IOR": 1.5},
    ),
    "open_pbr_surface": _Shader(
        "base_color", "base_weight", "base_metalness", "specular_roughness", "specular_weight",
        "specular_color", "specular_ior", "geometry_normal",
        {"base_weight": 1.0, "base_color": (0.8, 0.8, 0.8), "base_metalness": 0.0,
         "specular_weight": 1.0, "specular_color": (1.0, 1.0, 1.0), "specular_roughness": 0.3,
         "specular_ior": 1.5},
    ),
    "gltf_pbr": _Shader(
        "base_color", None, "metallic", "roughness", "specular", "specular_color", "ior",
        "normal",
        {"base_color": (1.0, 1.0, 1.0), "metallic": 1.0, "roughness": 1.0, "specular": 1.0,
         "specular_color": (1.0, 1.0, 1.0), "ior": 1.5},
    ),
    "UsdPreviewSurface": _Shader(
        "diffuseColor", None, "metallic", "roughness", None, "specularColor", "ior", "normal",
        {"diffuseColor": (0.18, 0.18, 0.18), "metallic": 0.0, "roughness": 0.5,
         "specularColor": (0.0, 0.0, 0.0), "ior": 1.5, "useSpecularWorkflow": 0},
        spec_workflow=True,
    ),
}  # fmt: skip


def _mx():
    return require("MaterialX", "export", "reading MaterialX", package="materialx")


@dataclass
class _Trace:
    """What feeds an input: an image node, the channel picked, and what lies between."""

    image: Any
    channel: str | None = None
    categories: list[str] = field(default_factory=list)
    flip_y: bool = False
    normal_scale: float = 1.0

    def copy(self) -> _Trace:
        return replace(self, categories=list(self.categories))


def _value(v: Any) -> Any:
    if isinstance(v, (int, float, str)):
        return v
    try:
        return tuple(float(x) for x in v)
    except TypeError:
        return v


class _Reader:
    def __init__(self, path: Path) -> None:
        self.mx = mx = _mx()
        self.path = path
        self.doc = mx.createDocument()
        options = mx.XmlReadOptions()
        options.readXIncludeFunction = self._include
        try:
            mx.readFromXmlFile(self.doc, str(path), mx.FileSearchPath(), options)
        except SwatchError:
            raise
        except Exception as e:  # ExceptionParseError, ExceptionFileMissing ...
            detail = " ".join(str(e).split())[:120]
            raise SwatchError(
                f"is not a readable MaterialX document ({detail})", path=path, fix=_FIX_BROKEN
            ) from None
        self.warnings: list[str] = []
        # (node path, output) → what it traces to, and the walks in progress (cycle check).
        self._traced: dict[tuple[str, str], _Trace | None] = {}
        self._walking: set[tuple[str, str]] = set()

    def _include(self, doc: Any, filename: Any, search: Any, options: Any) -> None:
        """Read an ``xi:include``d document, only if it lies inside this document's folder."""
        name = filename.asString()
        found = search.find(filename).asString() or name
        contained(found, self.path, base=Path.cwd(), what="an included document", shown=name)
        self.mx.readFromXmlFile(doc, found, search, options)

    # ------------------------------------------------------------------ graph walking
    def _upstream(self, inp: Any) -> Any:
        """The node an input is connected to (by node name, graph output or interface)."""
        for _ in range(_MAX_DEPTH):  # interface inputs may chain through nested graphs
            node = inp.getConnectedNode()
            if node is not None:
                return node
            out = inp.getConnectedOutput()
            if out is not None:
                return out.getConnectedNode()
            iface = inp.getInterfaceInput() if hasattr(inp, "getInterfaceInput") else None
            if iface is None or iface is inp:
                return None
            inp = iface
        return None

    def trace(self, inp: Any, depth: int = 0) -> _Trace | None:
        if inp is None or depth > _MAX_DEPTH:
            return None
        node = self._upstream(inp)
        if node is None:
            return None
        return self._walk(
            node, inp.getOutputString() if hasattr(inp, "getOutputString") else "", depth
        )

    def _walk(self, node: Any, out_name: str, depth: int) -> _Trace | None:
        """:meth:`_walk_node`, memoised per (node, output), refusing cycles and deep chains."""
        key = (node.getNamePath(), out_name)
        if key in self._traced:
            known = self._traced[key]
            return None if known is None else known.copy()
        if key in self._walking:
            raise SwatchError(
                f"node {key[0]} feeds back into itself (its graph has a cycle)",
                path=self.path,
                fix=_FIX_BROKEN,
            )
        self._walking.add(key)
        try:
            t = self._walk_node(node, out_name, depth)
        finally:
            self._walking.discard(key)
        self._traced[key] = None if t is None else t.copy()
        return t

    def _walk_node(self, node: Any, out_name: str, depth: int) -> _Trace | None:
        cat = node.getCategory()
        file_input = node.getInput("file")
        if file_input is not None and file_input.getType() == "filename":
            t = _Trace(node)
            if out_name in ("r", "g", "b", "a"):  # UsdUVTexture's outputs
                t.channel = out_name.upper()
            return t
        if cat in ("extract", "separate2", "separate3", "separate4", "swizzle"):
            return self._walk_channel(node, cat, out_name, depth)
        return self._walk_through(node, cat, depth)

    def _walk_channel(self, node: Any, cat: str, out_name: str, depth: int) -> _Trace | None:
        """A node that picks one channel of its input."""
        t = self.trace(node.getInput("in"), depth + 1)
        if cat == "swizzle":
            ch = node.getInput("channels")
            if t is not None and ch is not None and len(str(ch.getValue())) == 1:
                t.channel = _SWIZZLE.get(str(ch.getValue()), t.channel)
            return t
        if t is not None:
            if cat == "extract":
                idx = node.getInput("index")
                t.channel = "RGBA"[int(idx.getValue()) if idx is not None else 0]
            else:
                t.channel = _PICK.get(out_name, "R")
            t.categories.append(cat)
        return t

    def _walk_through(self, node: Any, cat: str, depth: int) -> _Trace | None:
        """Any other node: follow the first input that leads to an image."""
        names = ["in", "in1", "in2", "bg", "fg", "mix"]
        inputs = sorted(
            node.getInputs(), key=lambda i: names.index(i.getName()) if i.getName() in names else 99
        )
        for inp in inputs:
            t = self.trace(inp, depth + 1)
            if t is None:
                continue
            t.categories.append(cat)
            if cat == "multiply":
                for other in inputs:
                    v = _value(other.getValue()) if other.hasValueString() else None
                    if isinstance(v, tuple) and len(v) >= 2 and v[1] < 0:
                        t.flip_y = not t.flip_y
            if cat == "normalmap":
                s = node.getInput("scale")
                if s is not None and s.hasValueString() and isinstance(_value(s.getValue()), float):
                    t.normal_scale = float(s.getValue())
            return t
        return None

    # ------------------------------------------------------------------ files
    def texture(self, t: _Trace, what: str, channel: str, colour: bool) -> Texture:
        node = t.image
        f = node.getInput("file")
        rel = f.getResolvedValueString() or f.getValueString()
        if not rel:
            raise SwatchError(
                f"{what}: image node {node.getName()} has no file", path=self.path, fix=_FIX_BROKEN
            )
        file = contained(rel, self.path, what="the texture")
        cs = f.getActiveColorSpace() if hasattr(f, "getActiveColorSpace") else f.getColorSpace()
        space = "sRGB" if str(cs).lower() in _SRGB else "linear"
        if colour and not cs:
            self.warnings.append(
                f"{what}: {rel} has no colour space; read as linear, as MaterialX specifies"
            )
        for name, identity in (("uvtiling", (1.0, 1.0)), ("uvoffset", (0.0, 0.0))):
            i = node.getInput(name)
            if i is not None and i.hasValueString() and _value(i.getValue()) != identity:
                self.warnings.append(f"{what}: {name} {i.getValueString()} is not applied")
        if (
            node.getInput("texcoord") is not None
            and self._upstream(node.getInput("texcoord")) is not None
        ):
            self.warnings.append(f"{what}: a texture-coordinate graph is not applied")
        kw: dict[str, Any] = {}
        if node.getCategory() == "UsdUVTexture":
            for name in ("scale", "bias"):
                i = node.getInput(name)
                if i is not None and i.hasValueString():
                    kw[name] = tuple(_value(i.getValue()))[:3]
            sc = node.getInput("sourceColorSpace")
            if sc is not None and sc.hasValueString():
                space = (
                    "sRGB"
                    if sc.getValueString() == "sRGB" or (sc.getValueString() == "auto" and colour)
                    else "linear"
                )
        return Texture(file, rel, channel=t.channel or channel, colorspace=space, **kw)

    # ------------------------------------------------------------------ material
    def _shader(self) -> Any:
        mats = self.doc.getMaterialNodes()
        if not mats:
            shaders = [n for n in self.doc.getNodes() if n.getCategory() in _SHADERS]
            if not shaders:
                raise SwatchError(
                    "MaterialX document has no material or surface shader",
                    path=self.path,
                    fix="pass a document with a surfacematerial",
                )
            return shaders[0], shaders[0].getName(), 1
        mat = mats[0]
        inp = mat.getInput("surfaceshader")
        shader = self._upstream(inp) if inp is not None else None
        if shader is None:
            raise SwatchError(
                f"material {mat.getName()} has no surface shader", path=self.path, fix=_FIX_BROKEN
            )
        return shader, mat.getName(), len(mats)

    def describe(self) -> MaterialDesc:
        shader, name, count = self._shader()
        cat = shader.getCategory()
        spec = _SHADERS.get(cat)
        if spec is None:
            raise SwatchError(
                f"surface shader {shader.getName()} is a {cat}, which swatch does not read",
                path=self.path,
                fix="use standard_surface, open_pbr_surface, gltf_pbr or UsdPreviewSurface",
            )
        choices = [f"material {name} ({cat})"]
        if count > 1:
            choices.append(f"{count} materials in the document: the first ({name}) is read")

        def const(key: str | None, default: Any = None) -> Any:
            if key is None:
                return default
            inp = shader.getInput(key)
            if inp is not None and inp.hasValueString():
                return _value(inp.getValue())
            return spec.defaults.get(key, default)

        def slot(key: str, channel: str, colour: bool, weight: float = 1.0) -> Slot:
            inp = shader.getInput(key)
            t = self.trace(inp) if inp is not None else None
            if t is not None:
                n = 3 if colour else 1
                return Slot(self.texture(t, key, channel, colour), (weight,) * n, key)
            value = const(key)
            if value is None:
                raise SwatchError(f"{cat} has no input {key}", path=self.path, fix=_FIX_BROKEN)
            vals = value if isinstance(value, tuple) else (float(value),)
            return Slot(None, tuple(float(v) * weight for v in vals), key)

        weight = float(const(spec.color_weight, 1.0)) if spec.color_weight else 1.0
        color = slot(spec.color, "RGB", True, weight)
        rough = slot(spec.rough, "gray", False)
        spec_workflow = spec.spec_workflow and int(const("useSpecularWorkflow", 0)) == 1
        specular: Slot | None = None
        metal: Slot | None = None
        model = "metal-rough"
        if spec_workflow:
            model = "diffuse-specular"
            specular = slot("specularColor", "RGB", True)
        else:
            metal = slot(spec.metal, "gray", False) if spec.metal else Slot(None, (0.0,))
            specular = self._dielectric(shader, spec, const, slot, choices)
        normal, flip, nscale = None, False, 1.0
        ninp = shader.getInput(spec.normal)
        nt = self.trace(ninp) if ninp is not None else None
        if nt is not None:
            normal = self.texture(nt, spec.normal, "RGB", False).as_normal_map()
            flip, nscale = nt.flip_y, nt.normal_scale
            if nt.image.getCategory() == "UsdUVTexture":
                flip = self._usd_texture_flips(nt.image) != flip
        return MaterialDesc(
            path=self.path,
            layout="MaterialX",
            model=model,
            color=color,
            roughness=rough,
            metallic=metal,
            specular=specular,
            normal=normal,
            normal_stated="dx" if flip else "gl",
            normal_stated_by="MaterialX graph",
            normal_scale=nscale,
            choices=choices,
            warnings=self.warnings,
        )

    def _usd_texture_flips(self, node: Any) -> bool:
        s = node.getInput("scale")
        v = _value(s.getValue()) if s is not None and s.hasValueString() else None
        return isinstance(v, tuple) and len(v) >= 2 and v[1] < 0

    def _dielectric(self, shader, spec: _Shader, const, slot, choices: list[str]) -> Slot | None:
        """The dielectric F0 input, or None for 0.04."""
        weight_key = spec.spec_weight
        weight = float(const(weight_key, 1.0)) if weight_key else 1.0
        color_key, ior_key = spec.spec_color, spec.ior
        if weight == 0 and spec is _SHADERS["standard_surface"] and float(const("coat", 0.0)) > 0:
            # ambientCG: no specular layer, the clear coat reflects instead.
            choices.append("specular weight 0 with a coat: the coat is read as the specular layer")
            weight, color_key, ior_key = float(const("coat", 0.0)), "coat_color", "coat_IOR"
        ior_inp = shader.getInput(ior_key) if ior_key else None
        ior_graph = ior_inp is not None and self.trace(ior_inp) is not None
        color = slot(color_key, "RGB", True) if color_key else Slot(None, (1.0, 1.0, 1.0))
        if ior_graph and color.texture is not None:
            choices.append(f"{color_key} is textured and {ior_key} is a graph: the texture is F0")
            return Slot(color.texture, (weight,) * 3, f"{color_key} as F0")
        if ior_graph:
            self.warnings.append(f"{ior_key} is a graph; read as 1.5")
            ior = 1.5
        else:
            ior = float(const(ior_key, 1.5)) if ior_key else 1.5
        f0 = f0_from_ior(ior) * weight
        if color.texture is None and all(abs(c * f0 - 0.04) < 1e-6 for c in color.factor):
            return None
        return Slot(
            color.texture, tuple(c * f0 for c in color.factor), f"{color_key} · F0(IOR {ior:g})"
        )


def describe(path: str | Path) -> MaterialDesc:
    """The :class:`~swatch.readers.assemble.MaterialDesc` of a ``.mtlx`` document."""
    return _Reader(Path(path)).describe()


def read(path: Path, size: int | None, normal_convention: str) -> tuple[Svbrdf, MaterialReport]:
    """Read a ``.mtlx`` material (see :func:`describe`; ``size`` and ``normal_convention`` as
    in :func:`~swatch.readers.assemble.assemble`)."""
    return assemble(describe(path), size, normal_convention)
