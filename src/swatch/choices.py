"""The fixed value sets of the command line's options, as string enums.

Each member *is* its string (:class:`enum.StrEnum`), so a member passes straight to the library
functions that take the plain names (``export_material(..., ExportFormat.GLTF)`` is
``export_material(..., "gltf")``). The command line parses them case-insensitively and lists
them in ``--help``.

The sets are written out here, not derived from the library's tuples, so that starting the
command line loads no network, renderer or exporter; ``tests/test_choices.py`` checks that each
set matches the library's.
"""

from __future__ import annotations

from enum import StrEnum


class ExportFormat(StrEnum):
    """Targets of ``swatch export`` (:data:`swatch.export.FORMATS`, :data:`~swatch.export.OPTIONAL_FORMATS`, then ``all``); one line each."""

    GLTF = "gltf"
    MTLX = "mtlx"
    USD = "usd"
    USDZ = "usdz"
    UNREAL = "unreal"
    UNITY = "unity"
    HDRP = "hdrp"
    BLENDER = "blender"
    BLEND = "blend"
    ALL = "all"


class TextureFormat(StrEnum):
    """Texture files of an export (:data:`swatch.export.textures.TEXTURE_FORMATS`)."""

    PNG = "png"
    JPG = "jpg"
    EXR = "exr"


class Method(StrEnum):
    """Transfer methods (:data:`swatch.methods.METHODS`)."""

    PATCH = "patch"
    NET = "net"
    LOOKUP = "lookup"


class Init(StrEnum):
    """Starting weights of fine-tuning: the shipped prior, or random (an ablation)."""

    PRIOR = "prior"
    RANDOM = "random"


class Switch(StrEnum):
    """``auto``, ``on`` or ``off`` (``--keep-pretrained-normals``)."""

    AUTO = "auto"
    ON = "on"
    OFF = "off"


class NormalConvention(StrEnum):
    """How a normal map's green channel is read: measured/named (auto), OpenGL or DirectX."""

    AUTO = "auto"
    GL = "gl"
    DX = "dx"


class NormalOut(StrEnum):
    """The normal-map convention an export writes: OpenGL (+Y up) or DirectX (+Y down)."""

    GL = "gl"
    DX = "dx"


class Scene(StrEnum):
    """Input scenes of the networks (``swatch render``)."""

    AMBIENT = "ambient"
    FLASH = "flash"


class Lighting(StrEnum):
    """Lightings of the simulated photo in ``swatch evaluate`` (swatch.eval.protocol)."""

    AMBIENT = "ambient"
    MIXED = "mixed"
    RAKING = "raking"
    OVERCAST = "overcast"
    SOFT = "soft"


class ExemplarSource(StrEnum):
    """Where ``swatch evaluate`` takes its exemplars: ground-truth crops or a capture."""

    GT = "gt"
    CAPTURE = "capture"


class Family(StrEnum):
    """Procedural material families (:data:`swatch.synth.procedural.FAMILIES`)."""

    STONE = "stone"
    COBBLES = "cobbles"
    TILES = "tiles"
    BRICKS = "bricks"
    PLANKS = "planks"
    WOOD = "wood"
    BRUSHED_METAL = "brushed_metal"
    SCRATCHED_METAL = "scratched_metal"
    RUSTY_METAL = "rusty_metal"
    PAINTED_METAL = "painted_metal"
    TERRAZZO = "terrazzo"
    FABRIC = "fabric"
    CRACKED = "cracked"
    LEATHER = "leather"
    CONCRETE = "concrete"
    PAINTED_WALL = "painted_wall"
    GRAVEL = "gravel"
    BARK = "bark"
