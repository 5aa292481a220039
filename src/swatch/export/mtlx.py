"""MaterialX (``.mtlx``) export: a ``standard_surface`` fed by image nodes, built and validated
with the ``materialx`` package against its standard libraries.

Maps: ``base_color`` (sRGB, colorspace ``srgb_texture``), ``metalness``, ``specular_roughness``
(standard_surface squares it, α = r², like swatch), ``normal`` through a ``normalmap`` node
(tangent space, OpenGL; a DirectX file is flipped back in the graph), and the height through a
``displacement`` node whose scale is the height range for a texture 1 unit wide. Where the
material's real-world size is known, the images are ``tiledimage`` nodes whose
``realworldimagesize`` and ``realworldtilesize`` are that size in metres (one image per 0–1 UV
tile); otherwise ``image`` nodes.

Files are named ``<name>_BaseColor``, ``<name>_Roughness`` ... An opacity map (a vendor's) feeds
``opacity`` (colour3, from the gray file). Colour textures are ``srgb_texture`` in PNG/JPEG and
``lin_rec709`` in EXR, which stores colour linear.

Where the material does not fit metal-rough, the graph reproduces F0 = ρs exactly instead:
``base_color`` = ρd, ``metalness`` = 0, ``specular_IOR`` = (1 + √s̄)/(1 − √s̄) with s̄ the mean
of ρs (an IOR whose normal-incidence Fresnel is s̄) and ``specular_color`` = ρs/s̄ (the tint).
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Any

from swatch.errors import SwatchError
from swatch.export.engines import export_metadata
from swatch.export.manifest import write_document_textures, write_manifest
from swatch.export.prepare import ExportMaps
from swatch.extras import require
from swatch.outputs import write_bytes

# Keeps the IOR finite and the tint bounded where a texel's specular is black.
_MIN_F0 = 1e-4


def _mx():
    return require("MaterialX", "export", "MaterialX export")


@lru_cache(maxsize=1)
def standard_libraries():
    """The MaterialX standard data libraries shipped with the package (for validation; read once,
    never modified: :func:`validate_document` imports them into a copy)."""
    mx = _mx()
    lib = mx.createDocument()
    mx.loadLibraries(mx.getDefaultDataLibraryFolders(), mx.getDefaultDataSearchPath(), lib)
    return lib


def _texture_colorspace(entry: dict[str, Any], type_: str) -> str | None:
    """The MaterialX colour space of a colour texture (None for data: roughness, normals ...)."""
    if type_ != "color3":
        return None
    return "srgb_texture" if entry["colorspace"] == "srgb" else "lin_rec709"


def _image_node(mx, ng, maps: ExportMaps, key: str, entry: dict[str, Any], type_: str) -> Any:
    """One texture's node: ``image`` (clamped, or periodic for a tileable material), or where the
    real-world size is known ``tiledimage`` with it (one image per 0–1 UV tile)."""
    category = "image" if maps.size_m is None else "tiledimage"
    node = ng.addNode(category, f"{key}_image", type_)
    file_input = node.setInputValue("file", entry["file"], "filename")
    colorspace = _texture_colorspace(entry, type_)
    if colorspace is not None:
        file_input.setColorSpace(colorspace)
    if maps.size_m is None:
        address = "periodic" if maps.tileable else "clamp"
        node.setInputValue("uaddressmode", address)
        node.setInputValue("vaddressmode", address)
        return node
    for size_input in ("realworldimagesize", "realworldtilesize"):
        inp = node.setInputValue(size_input, mx.Vector2(*maps.size_m), "vector2")
        inp.setUnitType("distance")
        inp.setUnit("meter")
    return node


def build_document(maps: ExportMaps, files: dict[str, dict[str, Any]], normal: str = "gl"):
    """The MaterialX document for textures already written (``files`` = manifest entries)."""
    mx = _mx()
    doc = mx.createDocument()
    name = maps.name
    ng = doc.addNodeGraph(f"NG_{name}")

    def image(key: str, type_: str) -> Any:
        return _image_node(mx, ng, maps, key, files[key], type_)

    def node(category: str, node_name: str, type_: str, **inputs: Any) -> Any:
        n = ng.addNode(category, node_name, type_)
        for key, value in inputs.items():
            if hasattr(value, "getCategory"):
                n.addInput(key, value.getType()).setConnectedNode(value)
            else:
                n.setInputValue(key, value)
        return n

    def output(out_name: str, src: Any) -> Any:
        out = ng.addOutput(out_name, src.getType())
        out.setConnectedNode(src)
        return out

    shader = doc.addNode("standard_surface", f"SR_{name}", "surfaceshader")

    def connect(input_name: str, type_: str, out: Any) -> None:
        inp = shader.addInput(input_name, type_)
        inp.setConnectedOutput(out)

    shader.setInputValue("base", 1.0)
    shader.setInputValue("specular", 1.0)
    connect("specular_roughness", "float", output("roughness_out", image("roughness", "float")))
    if maps.fits_metal_rough:
        connect("base_color", "color3", output("base_color_out", image("basecolor", "color3")))
        connect("metalness", "float", output("metalness_out", image("metallic", "float")))
        shader.setInputValue("specular_color", mx.Color3(1.0, 1.0, 1.0))
        shader.setInputValue("specular_IOR", 1.5)
    else:
        connect("base_color", "color3", output("base_color_out", image("diffuse", "color3")))
        shader.setInputValue("metalness", 0.0)
        spec = image("specular", "color3")
        as_vec = node("convert", "specular_vector", "vector3", **{"in": spec})
        mean = node(
            "dotproduct", "specular_mean", "float", in1=as_vec, in2=mx.Vector3(1 / 3, 1 / 3, 1 / 3)
        )
        mean = node("max", "specular_mean_safe", "float", in1=mean, in2=_MIN_F0)
        root = node("sqrt", "specular_sqrt", "float", **{"in": mean})
        num = node("add", "ior_numerator", "float", in1=root, in2=1.0)
        den = node("subtract", "ior_denominator", "float", in1=1.0, in2=root)
        ior = node("divide", "specular_ior", "float", in1=num, in2=den)
        tint = node("divide", "specular_tint", "color3", in1=spec, in2=mean)
        connect("specular_color", "color3", output("specular_color_out", tint))
        connect("specular_IOR", "float", output("specular_ior_out", ior))

    if "opacity" in files:
        alpha = node("convert", "opacity_color", "color3", **{"in": image("opacity", "float")})
        connect("opacity", "color3", output("opacity_out", alpha))

    nrm = image("normal", "vector3")
    if normal == "dx":  # (x, 1 − y, z): undo the DirectX green flip in the graph
        flip = node("multiply", "normal_flip_y", "vector3", in1=nrm, in2=mx.Vector3(1, -1, 1))
        nrm = node("add", "normal_dx_to_gl", "vector3", in1=flip, in2=mx.Vector3(0, 1, 0))
    nmap = node("normalmap", "normal_map", "vector3", **{"in": nrm})
    connect("normal", "vector3", output("normal_out", nmap))

    material = doc.addMaterialNode(f"M_{name}", shader)
    if "height" in files:
        disp = doc.addNode("displacement", f"DS_{name}", "displacementshader")
        height_out = output("height_out", image("height", "float"))
        disp.addInput("displacement", "float").setConnectedOutput(height_out)
        disp.setInputValue("scale", float(maps.height_scale_uv))
        material.addInput("displacementshader", "displacementshader").setConnectedNode(disp)
    return doc


def validate_document(doc) -> None:
    """``doc.validate()`` against the standard libraries, plus: every node has a definition."""
    mx = _mx()
    check = mx.createDocument()
    check.copyContentFrom(doc)
    check.importLibrary(standard_libraries())
    ok, message = check.validate()
    if not ok:
        raise SwatchError(f"MaterialX document does not validate: {message.strip()}")
    for elem in check.traverseTree():
        if elem.isA(mx.Node) and elem.getNodeDef() is None:
            raise SwatchError(
                f"MaterialX node {elem.getNamePath()} ({elem.getCategory()}) has no definition"
            )


def write_mtlx(
    maps: ExportMaps, folder: Path, fmt: str, bits: int, normal: str = "gl"
) -> list[str]:
    """Write textures, ``<name>.mtlx`` (validated) and ``export.json`` into ``folder``."""
    mx = _mx()
    w = write_document_textures(maps, folder, fmt, bits, normal)
    doc = build_document(maps, w.entries, normal)
    validate_document(doc)
    mtlx_name = f"{maps.name}.mtlx"
    write_bytes(folder / mtlx_name, mx.writeToXmlString(doc).encode(), force=True)
    write_manifest(folder, export_metadata(maps, "mtlx", normal, document=mtlx_name), w.entries)
    return sorted([mtlx_name, *(e["file"] for e in w.entries.values())])


def read_mtlx_textures(path: str | Path) -> dict[str, dict[str, str]]:
    """Which texture file feeds which shader input of an exported document.

    Returns:
        ``{shader_input: {"file": ..., "colorspace": ...}}`` for ``base_color``, ``metalness``,
        ``specular_roughness``, ``normal``, ``specular_color`` (where connected) and
        ``displacement`` — the first image node upstream of each.
    """
    mx = _mx()
    path = Path(path)
    doc = mx.createDocument()
    try:
        mx.readFromXmlFile(doc, str(path))
    except mx.ExceptionParseError as e:
        raise SwatchError(f"cannot parse MaterialX document ({e})", path=path) from None
    found: dict[str, dict[str, str]] = {}

    def upstream_image(out) -> dict[str, str] | None:
        for edge in out.traverseGraph():
            elem = edge.getUpstreamElement()
            if elem.isA(mx.Node) and elem.getCategory() in ("image", "tiledimage"):
                file_input = elem.getInput("file")
                return {
                    "file": file_input.getValueString(),
                    "colorspace": file_input.getColorSpace(),
                }
        return None

    for shader in doc.getNodes():
        if shader.getCategory() not in ("standard_surface", "displacement"):
            continue
        for inp in shader.getInputs():
            out = inp.getConnectedOutput()
            if out is not None:
                img = upstream_image(out)
                if img is not None:
                    found[inp.getName()] = img
    return found
