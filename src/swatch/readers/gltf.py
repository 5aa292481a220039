"""glTF 2.0 (``.glb`` and ``.gltf``) materials, read with ``pygltflib``.

The first material of the file is read (the report says so when there are more):

* ``pbrMetallicRoughness``: ``baseColorTexture`` (sRGB) × ``baseColorFactor``;
  ``metallicRoughnessTexture`` G × ``roughnessFactor`` and B × ``metallicFactor``; the factors
  alone where a texture is absent (glTF's defaults: 1, 1, 1).
* ``KHR_materials_specular`` (``specularColorTexture`` sRGB × ``specularColorFactor``, and
  ``specularFactor``) and ``KHR_materials_ior`` set the dielectric F0 =
  min(F0(ior) · colour, 1) · factor, F0(1.5) = 0.04, as the extension defines it.
* ``KHR_materials_pbrSpecularGlossiness`` (diffuse-specular: diffuse, F0, roughness = 1 − gloss).
* ``normalTexture``: OpenGL (+Y up) as the glTF specification defines it, checked against the
  map; its ``scale`` multiplies n_x and n_y.
* ``KHR_texture_transform`` and texture coordinate sets other than 0 are not applied (warned);
  occlusion, emission and alpha are not used (listed).

Images may be files beside a ``.gltf``, ``data:`` URIs or buffer views (``.glb``); embedded ones
are written into ``tmp`` so every texture is read by :func:`swatch.images.decode.read_image_with_info`.
Files (images, ``.bin`` buffers) must lie inside the document's folder
(:func:`swatch.readers.containment.contained`); every index the file holds is checked against
the list it points into.
"""

from __future__ import annotations

import base64
import binascii
import math
import tempfile
import urllib.parse
import warnings
from pathlib import Path
from typing import Any

from swatch.errors import SwatchError, excerpt
from swatch.extras import require
from swatch.maps import Svbrdf
from swatch.readers.assemble import MaterialDesc, Slot, Texture, assemble
from swatch.readers.boundary import FIX_BROKEN, errors_name, reader_errors
from swatch.readers.containment import contained
from swatch.readers.report import MaterialReport

SPECULAR = "KHR_materials_specular"
IOR = "KHR_materials_ior"
SPEC_GLOSS = "KHR_materials_pbrSpecularGlossiness"
TRANSFORM = "KHR_texture_transform"
_SUFFIX = {"image/png": ".png", "image/jpeg": ".jpg", "image/webp": ".webp"}


def _pygltflib():
    return require("pygltflib", "export", "reading glTF")


def f0_from_ior(ior: float) -> float:
    """Normal-incidence reflectance of a dielectric of index ``ior`` (0.04 at 1.5)."""
    return ((ior - 1) / (ior + 1)) ** 2


def _get(obj: Any, key: str, default: Any = None) -> Any:
    """A field of a pygltflib object or of a plain dict (extensions are dicts)."""
    if obj is None:
        return default
    value = obj.get(key, default) if isinstance(obj, dict) else getattr(obj, key, default)
    return default if value is None else value


def _index(value: Any, items: list | None) -> int | None:
    """``value`` if it is a valid index into ``items``, else None (a hand-edited file may hold
    anything there: -1, 1e9, "0", null)."""
    if isinstance(value, bool) or not isinstance(value, int):
        return None
    return value if 0 <= value < len(items or []) else None


def _data_uri(uri: str, path: Path) -> bytes:
    head, _, data = uri.partition(",")
    try:
        return (
            base64.b64decode(data)
            if head.endswith(";base64")
            else urllib.parse.unquote_to_bytes(data)
        )
    except (binascii.Error, ValueError):
        raise SwatchError("has a broken data: URI", path=path, fix=FIX_BROKEN) from None


class _Reader:
    def __init__(self, path: Path, tmp: Path) -> None:
        g = _pygltflib()
        self.path, self.tmp = path, tmp
        try:
            # pygltflib warns on unknown chunks of a damaged .glb ("please open an issue"): the
            # user gets the reader's own error or report instead.
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                self.doc = g.GLTF2.load(str(path))
        except Exception as e:  # pygltflib raises whatever its JSON/struct parsing hits
            detail = " ".join(str(e).split())[:120]
            raise SwatchError(
                f"is not a readable glTF file ({type(e).__name__}: {detail})",
                path=path,
                fix=FIX_BROKEN,
            ) from None
        if self.doc is None:
            raise SwatchError("is not a readable glTF file", path=path, fix=FIX_BROKEN)
        self.warnings: list[str] = []
        self.ignored: list[tuple[str, str]] = []
        self._buffers: dict[int, bytes] = {}
        self._images: dict[int, tuple[Path, str, bool]] = {}

    # ------------------------------------------------------------------ binary data
    def buffer(self, index: int) -> bytes:
        if index in self._buffers:
            return self._buffers[index]
        buffers = self.doc.buffers or []
        if _index(index, buffers) is None:
            raise SwatchError(
                f"refers to buffer {excerpt(index)}, which it lacks",
                path=self.path,
                fix=FIX_BROKEN,
            )
        uri = buffers[index].uri
        if uri is None:
            data = self.doc.binary_blob()
            if data is None:
                raise SwatchError(
                    "has no binary chunk for its buffer", path=self.path, fix=FIX_BROKEN
                )
        elif not isinstance(uri, str):
            raise SwatchError(
                f"buffer {index} has a uri that is not text", path=self.path, fix=FIX_BROKEN
            )
        elif uri.startswith("data:"):
            data = _data_uri(uri, self.path)
        else:
            file = contained(urllib.parse.unquote(uri), self.path, what="a buffer")
            if not file.is_file():
                raise SwatchError(
                    f"its buffer {uri} is missing",
                    path=self.path,
                    fix="keep the .bin file beside the .gltf",
                )
            data = file.read_bytes()
        self._buffers[index] = bytes(data)
        return self._buffers[index]

    def image(self, index: int) -> tuple[Path, str, bool]:
        """A file holding image ``index``, its label, and whether it is a temporary copy."""
        if index in self._images:
            return self._images[index]
        images = self.doc.images or []
        if _index(index, images) is None:
            raise SwatchError(
                f"refers to image {excerpt(index)}, which it lacks",
                path=self.path,
                fix=FIX_BROKEN,
            )
        img = images[index]
        name = str(img.name or f"image{index}")
        if img.uri is not None and not isinstance(img.uri, str):
            raise SwatchError(
                f"image {index} has a uri that is not text", path=self.path, fix=FIX_BROKEN
            )
        if img.uri is not None and not img.uri.startswith("data:"):
            rel = urllib.parse.unquote(img.uri)
            result = (contained(rel, self.path, what="an image"), rel, False)
        else:
            if img.uri is not None:
                data = _data_uri(img.uri, self.path)
                mime = img.uri[5:].split(";")[0].split(",")[0] or img.mimeType
            else:
                if img.bufferView is None:
                    raise SwatchError(f"image {index} has no data", path=self.path, fix=FIX_BROKEN)
                if _index(img.bufferView, self.doc.bufferViews) is None:
                    raise SwatchError(
                        f"image {index} refers to buffer view {excerpt(img.bufferView)}, which "
                        "the file lacks",
                        path=self.path,
                        fix=FIX_BROKEN,
                    )
                view = self.doc.bufferViews[img.bufferView]
                blob = self.buffer(view.buffer)
                start, length = view.byteOffset or 0, view.byteLength
                if not all(isinstance(v, int) and v >= 0 for v in (start, length)):
                    raise SwatchError(
                        f"image {index} has a broken buffer view", path=self.path, fix=FIX_BROKEN
                    )
                data = blob[start : start + length]
                if len(data) != length:
                    raise SwatchError(
                        "is truncated (an image runs past its buffer)",
                        path=self.path,
                        fix=FIX_BROKEN,
                    )
                mime = img.mimeType
            suffix = _SUFFIX.get(str(mime), ".png")
            file = self.tmp / f"image{index}{suffix}"
            file.write_bytes(data)
            result = (file, f"{self.path.name}#{name}", True)
        self._images[index] = result
        return result

    # ------------------------------------------------------------------ textures
    def texture(
        self, info: Any, what: str, channel: str, colorspace: str, **kw: Any
    ) -> Texture | None:
        if info is None:
            return None
        index = _get(info, "index")
        textures = self.doc.textures or []
        if _index(index, textures) is None:
            raise SwatchError(
                f"{what} refers to texture {excerpt(index)}, which it lacks",
                path=self.path,
                fix=FIX_BROKEN,
            )
        tex = textures[index]
        source = tex.source
        ext = _get(tex, "extensions", {}) or {}
        if source is None and "EXT_texture_webp" in ext:
            source = ext["EXT_texture_webp"].get("source")
        if source is None:
            kinds = ", ".join(ext) or "none"
            raise SwatchError(
                f"{what} texture has no PNG/JPEG/WebP source (extensions: {kinds})",
                path=self.path,
                fix="re-export the glTF with PNG or JPEG textures",
            )
        file, label, embedded = self.image(source)
        extensions = _get(info, "extensions", {}) or {}
        if TRANSFORM in extensions:
            self.warnings.append(
                f"{what}: {TRANSFORM} is not applied (the texture is read untransformed)"
            )
        if _get(info, "texCoord", 0) != 0:
            self.warnings.append(
                f"{what}: uses texture coordinates {_get(info, 'texCoord')}; read as stored"
            )
        shown = Path(label) if embedded else None
        return Texture(file, label, channel=channel, colorspace=colorspace, shown=shown, **kw)

    # ------------------------------------------------------------------ material
    def describe(self) -> MaterialDesc:
        materials = self.doc.materials or []
        if not materials:
            raise SwatchError(
                "glTF file has no material",
                path=self.path,
                fix="export the mesh with its material, or pass the texture folder",
            )
        mat = materials[0]
        label = f"'{mat.name}'" if mat.name else "0"
        choices = []
        if len(materials) > 1:
            choices.append(f"{len(materials)} materials in the file: the first ({label}) is read")
        ext = _get(mat, "extensions", {}) or {}
        for key, why in (
            ("occlusionTexture", "ambient occlusion is not used"),
            ("emissiveTexture", "emission is not used"),
        ):
            if _get(mat, key) is not None:
                self.ignored.append((key, why))
        if SPEC_GLOSS in ext:
            desc = self._spec_gloss(mat, ext[SPEC_GLOSS])
        else:
            desc = self._metal_rough(mat, ext)
        normal = _get(mat, "normalTexture")
        desc.normal = self.texture(normal, "normalTexture", "RGB", "linear")
        desc.normal_scale = float(_get(normal, "scale", 1.0)) if normal is not None else 1.0
        desc.normal_stated, desc.normal_stated_by = "gl", "glTF spec"
        desc.choices = choices + desc.choices
        desc.warnings = self.warnings
        desc.ignored = self.ignored
        return desc

    def _metal_rough(self, mat: Any, ext: dict[str, Any]) -> MaterialDesc:
        pbr = _get(mat, "pbrMetallicRoughness")
        base_factor = tuple(float(x) for x in _get(pbr, "baseColorFactor", [1, 1, 1, 1])[:3])
        color = Slot(
            self.texture(_get(pbr, "baseColorTexture"), "baseColorTexture", "RGB", "sRGB"),
            base_factor,
            "baseColorFactor",
        )
        mr = _get(pbr, "metallicRoughnessTexture")
        rough = Slot(
            self.texture(mr, "metallicRoughnessTexture", "G", "linear"),
            (float(_get(pbr, "roughnessFactor", 1.0)),),
            "roughnessFactor",
        )
        metal = Slot(
            self.texture(mr, "metallicRoughnessTexture", "B", "linear"),
            (float(_get(pbr, "metallicFactor", 1.0)),),
            "metallicFactor",
        )
        spec: Slot | None = None
        f0 = f0_from_ior(float(_get(ext.get(IOR), "ior", 1.5))) if IOR in ext else None
        if SPECULAR in ext:
            s = ext[SPECULAR]
            base_f0 = 0.04 if f0 is None else f0
            weight = float(_get(s, "specularFactor", 1.0))
            colour = [float(x) for x in _get(s, "specularColorFactor", [1, 1, 1])[:3]]
            factor = tuple(base_f0 * c * weight for c in colour)
            tex = self.texture(
                _get(s, "specularColorTexture"), "specularColorTexture", "RGB", "sRGB"
            )
            strength = self.texture(_get(s, "specularTexture"), "specularTexture", "A", "linear")
            if tex is None and strength is not None:
                tex = strength
            elif strength is not None:
                self.warnings.append(
                    "specularTexture is not applied (specularColorTexture is read; both together are not supported)"
                )
            spec = Slot(tex, factor, SPECULAR)
        elif f0 is not None and not math.isclose(f0, 0.04):
            spec = Slot(None, (f0, f0, f0), f"{IOR}")
        return MaterialDesc(
            path=self.path,
            layout="glTF",
            model="metal-rough",
            color=color,
            roughness=rough,
            metallic=metal,
            specular=spec,
        )

    def _spec_gloss(self, mat: Any, sg: dict[str, Any]) -> MaterialDesc:
        diffuse_factor = tuple(float(x) for x in _get(sg, "diffuseFactor", [1, 1, 1, 1])[:3])
        spec_factor = tuple(float(x) for x in _get(sg, "specularFactor", [1, 1, 1])[:3])
        gloss = float(_get(sg, "glossinessFactor", 1.0))
        sg_info = _get(sg, "specularGlossinessTexture")
        rough_tex = self.texture(
            sg_info, "specularGlossinessTexture", "A", "linear", scale=gloss, invert=True
        )
        return MaterialDesc(
            path=self.path,
            layout="glTF (spec-gloss)",
            model="diffuse-specular",
            color=Slot(
                self.texture(_get(sg, "diffuseTexture"), "diffuseTexture", "RGB", "sRGB"),
                diffuse_factor,
                "diffuseFactor",
            ),
            roughness=Slot(
                rough_tex, (1.0,) if rough_tex else (1 - gloss,), "1 − glossinessFactor"
            ),
            specular=Slot(
                self.texture(sg_info, "specularGlossinessTexture", "RGB", "sRGB"),
                spec_factor,
                "specularFactor",
            ),
            choices=[f"{SPEC_GLOSS}: diffuse + specular used directly, roughness = 1 − gloss"],
        )


def describe(path: str | Path, tmp: str | Path) -> MaterialDesc:
    """The :class:`~swatch.readers.assemble.MaterialDesc` of a ``.glb``/``.gltf`` file.

    Args:
        path: the glTF file.
        tmp: a folder for embedded images; it must live until the material is assembled.
    """
    return _Reader(Path(path), Path(tmp)).describe()


def read(path: Path, size: int | None, normal_convention: str) -> tuple[Svbrdf, MaterialReport]:
    """Read a ``.glb`` or ``.gltf`` material (embedded images go to a temporary folder).

    Args:
        path: the document.
        size: resample to this many pixels on the long side; None keeps the colour map's size.
        normal_convention: ``"auto"``, ``"gl"`` or ``"dx"``.
    """
    with (
        tempfile.TemporaryDirectory(prefix="swatch-gltf-") as tmp,
        errors_name(Path(tmp), f"{path}#"),
        reader_errors(path, "glTF"),
    ):
        return assemble(describe(path, tmp), size, normal_convention)
