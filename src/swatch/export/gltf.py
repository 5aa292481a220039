"""glTF 2.0 export: one textured plane with a metal-rough material, as a single binary ``.glb``
or as a ``.gltf`` JSON with its buffer (``.bin``) and textures (``<name>_BaseColor.png`` ...)
as separate files beside it.

Geometry: the plane [−w/L, w/L] × [−h/L, h/L] (L = the longer side, as in ``swatch.render``),
or, where the material's real-world size is known, that many metres across (glTF's unit), at
z = 0 facing +Z, so glTF's default view (looking down −Z, +Y up) shows it as swatch renders it.
UVs run left→right and top→bottom (glTF's image origin is the top-left corner); explicit
tangents (+X, w = +1) make the bitangent +Y, which is what an OpenGL normal map (glTF's
convention) needs.

Material: base colour (sRGB), ``metallicRoughnessTexture`` packed like Unreal's ORM (R = AO,
read through ``occlusionTexture`` when present; G = roughness; B = metalness) and the normal map.
glTF's roughness is perceptual (α = r²) like ours. Where the material does not fit metal-rough
(see :mod:`swatch.export.prepare`), base colour is ρd, metalness 0, and
``KHR_materials_specular`` carries F0: ``specularColorTexture`` = ρs (sRGB) with
``specularColorFactor`` = 1/0.04, since glTF's dielectric F0 is min(0.04·color·factor, 1); its
Fresnel term mixes the diffuse lobe by (1 − F), which matches swatch's ρd(1 − ρs) at normal
incidence. Viewers without the extension fall back to F0 = 0.04.

Opacity (a vendor map) goes into the base colour's alpha, with ``alphaMode`` ``MASK``
(``alphaCutoff`` 0.5) for a cut-out and ``BLEND`` otherwise; that texture is PNG even when the
others are JPEG.
"""

from __future__ import annotations

import io
import struct
from pathlib import Path
from typing import Any

import numpy as np
import torch

from swatch.color import srgb_to_linear
from swatch.errors import SwatchError
from swatch.export.manifest import encode_normal_for
from swatch.export.prepare import ExportMaps
from swatch.export.textures import encode_texture
from swatch.extras import require
from swatch.maps import DIELECTRIC_F0, decode_normal, metal_rough_to_diffuse_specular
from swatch.outputs import write_bytes

SPECULAR_EXTENSION = "KHR_materials_specular"
_MIME = {"png": "image/png", "jpg": "image/jpeg"}
# glTF sampler enums (WebGL constants).
_LINEAR, _LINEAR_MIPMAP_LINEAR, _REPEAT, _CLAMP = 9729, 9987, 10497, 33071


def _pad4(data: bytes, fill: bytes = b"\x00") -> bytes:
    return data + fill * (-len(data) % 4)


def plane_geometry(
    width: int, height: int, size_m: tuple[float, float] | None = None
) -> dict[str, np.ndarray]:
    """Vertex arrays of the textured plane (4 vertices, 2 triangles, counter-clockwise from +Z):
    ``size_m`` metres across where the real-world size is known (glTF's unit is the metre),
    else 2 units across the longer side."""
    if size_m is not None:
        hx, hy = size_m[0] / 2, size_m[1] / 2
    else:
        longest = max(width, height)
        hx, hy = width / longest, height / longest
    pos = np.array([[-hx, -hy, 0], [hx, -hy, 0], [hx, hy, 0], [-hx, hy, 0]], np.float32)
    uv = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], np.float32)
    normal = np.tile(np.array([0, 0, 1], np.float32), (4, 1))
    tangent = np.tile(np.array([1, 0, 0, 1], np.float32), (4, 1))
    index = np.array([0, 1, 2, 0, 2, 3], np.uint16)
    return {"POSITION": pos, "NORMAL": normal, "TANGENT": tangent, "TEXCOORD_0": uv, "index": index}


def _images(maps: ExportMaps, texture_format: str, bits: int) -> list[tuple[str, str, bytes]]:
    """``(key, file label, encoded bytes)`` per texture, with the format each one uses."""
    fits = maps.fits_metal_rough
    base = maps.basecolor_rgba(maps.basecolor if fits else maps.diffuse)
    metal = maps.metallic if fits else torch.zeros_like(maps.metallic)
    ao = maps.ao if maps.ao is not None else torch.ones_like(maps.roughness)
    base_fmt = "png" if base.shape[1] == 4 else texture_format  # JPEG has no alpha
    images = [
        ("basecolor", "BaseColor", base_fmt, encode_texture(base, base_fmt, bits, "srgb")),
        (
            "orm",
            "ORM",
            texture_format,
            encode_texture(
                torch.cat([ao, maps.roughness, metal], 1), texture_format, bits, "linear"
            ),
        ),
        (
            "normal",
            "Normal",
            texture_format,
            encode_texture(encode_normal_for(maps.normal, "gl"), texture_format, bits, "linear"),
        ),
    ]
    if not fits:
        images.append(
            (
                "specular",
                "Specular",
                texture_format,
                encode_texture(maps.specular, texture_format, bits, "srgb"),
            )
        )
    return [(key, f"{maps.stem(label)}.{fmt}", data) for key, label, fmt, data in images]


def _check(texture_format: str, normal: str) -> None:
    if texture_format not in _MIME:
        raise SwatchError(
            f"glTF cannot embed {texture_format} textures",
            fix="use --texture-format png or jpg for glTF",
        )
    if normal != "gl":
        raise SwatchError(
            "glTF defines normal maps as OpenGL-style (green up)", fix="drop --normal dx for glTF"
        )


def build_document(
    maps: ExportMaps,
    texture_format: str = "png",
    bits: int = 8,
    normal: str = "gl",
    *,
    buffer_uri: str | None = None,
) -> tuple[Any, bytes, dict[str, bytes]]:
    """The glTF document of one material.

    Args:
        maps: from :func:`~swatch.export.prepare.prepare_maps`.
        texture_format: ``png`` or ``jpg`` (the only image types core glTF allows).
        bits: 8, or 16 for PNG.
        normal: must be ``gl`` (glTF defines OpenGL normal maps).
        buffer_uri: ``None`` for a ``.glb`` (images inside the binary buffer); else the
            ``.bin`` file name of a ``.gltf``, whose images are then files of their own.

    Returns:
        ``(document, buffer bytes, {file name: bytes})``: the files are the textures of a
        ``.gltf`` (empty for a ``.glb``).
    """
    g = require("pygltflib", "export", "glTF export")
    _check(texture_format, normal)
    fits = maps.fits_metal_rough
    images = _images(maps, texture_format, bits)
    geo = plane_geometry(maps.width, maps.height_px, maps.size_m)
    blob = b""
    views: list[Any] = []
    accessors: list[Any] = []

    def add_view(data: bytes, target: int | None = None) -> int:
        nonlocal blob
        offset = len(blob)
        blob = _pad4(blob + data)
        views.append(g.BufferView(buffer=0, byteOffset=offset, byteLength=len(data), target=target))
        return len(views) - 1

    attributes: dict[str, int] = {}
    for key in ("POSITION", "NORMAL", "TANGENT", "TEXCOORD_0"):
        arr = geo[key]
        view = add_view(arr.tobytes(), g.ARRAY_BUFFER)
        acc = g.Accessor(
            bufferView=view,
            componentType=g.FLOAT,
            count=len(arr),
            type={2: g.VEC2, 3: g.VEC3, 4: g.VEC4}[arr.shape[1]],
        )
        if key == "POSITION":  # min/max are required on positions
            acc.min, acc.max = arr.min(0).tolist(), arr.max(0).tolist()
        accessors.append(acc)
        attributes[key] = len(accessors) - 1
    idx_view = add_view(geo["index"].tobytes(), g.ELEMENT_ARRAY_BUFFER)
    accessors.append(
        g.Accessor(bufferView=idx_view, componentType=g.UNSIGNED_SHORT, count=6, type=g.SCALAR)
    )

    gl_images, textures, files = [], [], {}
    for i, (key, file, data) in enumerate(images):
        mime = _MIME[file.rsplit(".", 1)[1]]
        if buffer_uri is None:
            gl_images.append(g.Image(name=key, mimeType=mime, bufferView=add_view(data)))
        else:
            gl_images.append(g.Image(name=key, uri=file))
            files[file] = data
        textures.append(g.Texture(sampler=0, source=i, name=key))
    tex = {key: i for i, (key, _, _) in enumerate(images)}
    wrap = _REPEAT if maps.tileable else _CLAMP
    sampler = g.Sampler(magFilter=_LINEAR, minFilter=_LINEAR_MIPMAP_LINEAR, wrapS=wrap, wrapT=wrap)

    material = g.Material(
        name=maps.name,
        pbrMetallicRoughness=g.PbrMetallicRoughness(
            baseColorTexture=g.TextureInfo(index=tex["basecolor"]),
            metallicRoughnessTexture=g.TextureInfo(index=tex["orm"]),
            metallicFactor=1.0 if fits else 0.0,
            roughnessFactor=1.0,
        ),
        normalTexture=g.NormalMaterialTexture(index=tex["normal"], scale=1.0),
    )
    if maps.opacity is not None:
        material.alphaMode = maps.alpha_mode
        if maps.alpha_mode == "MASK":
            material.alphaCutoff = 0.5
    if maps.ao is not None:
        material.occlusionTexture = g.OcclusionTextureInfo(index=tex["orm"], strength=1.0)
    extensions_used = []
    if not fits:
        material.extensions = {
            SPECULAR_EXTENSION: {
                "specularFactor": 1.0,
                "specularColorFactor": [1 / DIELECTRIC_F0] * 3,
                "specularColorTexture": {"index": tex["specular"]},
            }
        }
        extensions_used.append(SPECULAR_EXTENSION)

    extras: dict[str, Any] = {
        "swatch": {
            "metal_rough_fit_error": round(maps.fit_error, 6),
            "tileable": maps.tileable,
            "roughness": "perceptual r, GGX alpha = r^2",
            "maps": dict(maps.sources),
            "size_m": list(maps.size_m) if maps.size_m is not None else None,
        }
    }
    from swatch import __version__

    doc = g.GLTF2(
        asset=g.Asset(version="2.0", generator=f"swatch {__version__}"),
        scene=0,
        scenes=[g.Scene(nodes=[0], name=maps.name)],
        nodes=[g.Node(mesh=0, name=maps.name)],
        meshes=[
            g.Mesh(
                name=f"{maps.name}_plane",
                primitives=[
                    g.Primitive(
                        attributes=g.Attributes(**attributes),
                        indices=len(accessors) - 1,
                        material=0,
                    )
                ],
            )
        ],
        materials=[material],
        textures=textures,
        images=gl_images,
        samplers=[sampler],
        accessors=accessors,
        bufferViews=views,
        buffers=[g.Buffer(byteLength=len(blob), uri=buffer_uri)],
        extensionsUsed=extensions_used,
        extras=extras,
    )
    return doc, blob, files


def build_glb(
    maps: ExportMaps, texture_format: str = "png", bits: int = 8, normal: str = "gl"
) -> bytes:
    """The ``.glb`` file for one material (see :func:`build_document`)."""
    doc, blob, _ = build_document(maps, texture_format, bits, normal)
    doc.set_binary_blob(blob)
    return b"".join(doc.save_to_bytes())


def gltf_files(
    maps: ExportMaps, name: str, texture_format: str = "png", bits: int = 8, normal: str = "gl"
) -> dict[str, bytes]:
    """The files of a ``.gltf`` export called ``name`` (``x.gltf``): ``{file name: bytes}`` of
    the JSON, its ``x.bin`` buffer and its textures, all to lie in one folder."""
    stem = name[: -len(".gltf")] if name.lower().endswith(".gltf") else name
    doc, blob, files = build_document(maps, texture_format, bits, normal, buffer_uri=f"{stem}.bin")
    text = doc.gltf_to_json(separators=(",", ":"), indent=1)
    return {**files, f"{stem}.bin": blob, name: text.encode()}


def write_gltf(
    maps: ExportMaps, path: str | Path, *, force: bool = False, **kwargs: Any
) -> list[Path]:
    """Write a ``.gltf`` and its ``.bin`` and textures beside it; returns the files.

    Every file is checked before any is written, each is written atomically, and the
    ``.gltf`` comes last, so it never names a file that is not there yet.
    """
    from swatch.outputs import check_output_path

    path = Path(path)
    files = gltf_files(maps, path.name, **kwargs)
    targets = [path.parent / n for n in files]
    for t in targets:
        check_output_path(t, force)
    order = sorted(targets, key=lambda t: t == path)
    return [write_bytes(t, files[t.name], force=force) for t in order]


def write_glb(maps: ExportMaps, path: str | Path, *, force: bool = False, **kwargs: Any) -> Path:
    """Build (:func:`build_glb`) and write the ``.glb`` atomically."""
    return write_bytes(path, build_glb(maps, **kwargs), force=force)


# --------------------------------------------------------------------- reading back
def _parse_glb(data: bytes) -> tuple[dict[str, Any], bytes]:
    import json

    magic, version, length = struct.unpack("<4sII", data[:12])
    if magic != b"glTF" or version != 2 or length != len(data):
        raise SwatchError("not a glTF 2.0 binary file")
    pos, doc, blob = 12, None, b""
    while pos < length:
        chunk_len, chunk_type = struct.unpack("<I4s", data[pos : pos + 8])
        body = data[pos + 8 : pos + 8 + chunk_len]
        if chunk_type == b"JSON":
            doc = json.loads(body)
        elif chunk_type == b"BIN\x00":
            blob = body
        pos += 8 + chunk_len
    if doc is None:
        raise SwatchError("glb has no JSON chunk")
    return doc, blob


def read_glb(path: str | Path) -> dict[str, torch.Tensor]:
    """Decode the first material of a ``.glb`` written by :func:`write_glb` back into maps.

    Returns:
        linear ``[1, C, H, W]`` maps: ``basecolor``, ``metallic``, ``roughness``, ``normal``
        (unit), ``ao`` (if present) and the swatch model ``diffuse`` and ``specular`` derived from
        them the way a glTF renderer would (with ``KHR_materials_specular`` where present).
    """
    from PIL import Image

    from swatch.images.png import decode_png16

    path = Path(path)
    doc, blob = _parse_glb(path.read_bytes())
    mat = doc["materials"][0]

    def image(tex_info: dict[str, Any], srgb: bool) -> torch.Tensor:
        img = doc["images"][doc["textures"][tex_info["index"]]["source"]]
        view = doc["bufferViews"][img["bufferView"]]
        data = blob[view.get("byteOffset", 0) : view.get("byteOffset", 0) + view["byteLength"]]
        arr16 = decode_png16(data)
        if arr16 is not None:
            x = arr16.astype(np.float32) / 65535
        else:
            with Image.open(io.BytesIO(data)) as im:
                x = np.asarray(im.convert("RGB")).astype(np.float32) / 255
        t = torch.from_numpy(np.ascontiguousarray(x[..., :3])).permute(2, 0, 1).unsqueeze(0)
        return srgb_to_linear(t) if srgb else t

    pbr = mat["pbrMetallicRoughness"]
    base = image(pbr["baseColorTexture"], srgb=True) * torch.tensor(
        pbr.get("baseColorFactor", [1, 1, 1, 1])[:3]
    ).view(1, 3, 1, 1)
    orm = image(pbr["metallicRoughnessTexture"], srgb=False)
    metal = orm[:, 2:3] * pbr.get("metallicFactor", 1.0)
    rough = orm[:, 1:2] * pbr.get("roughnessFactor", 1.0)
    out = {"basecolor": base, "metallic": metal, "roughness": rough}
    out["normal"] = decode_normal(image(mat["normalTexture"], srgb=False))
    if "occlusionTexture" in mat:
        out["ao"] = image(mat["occlusionTexture"], srgb=False)[:, 0:1]
    spec = mat.get("extensions", {}).get(SPECULAR_EXTENSION)
    diffuse, specular = metal_rough_to_diffuse_specular(base, metal)
    if spec is not None:
        color = torch.tensor(spec.get("specularColorFactor", [1, 1, 1])).view(1, 3, 1, 1)
        if "specularColorTexture" in spec:
            color = color * image(spec["specularColorTexture"], srgb=True)
        f0 = (DIELECTRIC_F0 * color).clamp(max=1) * spec.get("specularFactor", 1.0)
        specular = f0 * (1 - metal) + base * metal
        out["specular_color"] = color
    out["diffuse"], out["specular"] = diffuse, specular
    return out
