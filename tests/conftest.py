"""Shared fixtures: the real test materials in ``../shared/data``, synthetic material folders and
an in-memory material with relief."""

from __future__ import annotations

import json
import math
import os
import shutil
import struct
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import settings
from PIL import Image

# The sample materials live beside the repository (they are not redistributed with it), or
# wherever SWATCH_TEST_DATA points; a test that needs one skips and says so.
SHARED_DATA = Path(
    os.environ.get("SWATCH_TEST_DATA")
    or Path(__file__).resolve().parents[1] / ".." / "shared" / "data"
)

# Property tests run derandomized by default, so the suite gives the same verdict on every run;
# `HYPOTHESIS_PROFILE=explore python -m pytest tests/test_properties.py` searches afresh.
settings.register_profile("default", derandomize=True, database=None)
settings.register_profile("explore", derandomize=False, max_examples=500)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))


@pytest.fixture
def single_thread():
    """Run a test on one torch thread (restored afterwards).

    The I/O tests do many small tensor operations; on a busy 2-core machine extra intra-op
    threads only add contention (a strip loads 20x slower with 2 threads than with 1 there).
    """
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``../shared/data`` next to the repository, or skip the test when it is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip(
            f"shared test data not found at {SHARED_DATA} — put the sample materials at ../shared/data beside the repository (or set SWATCH_TEST_DATA)"
        )
    return SHARED_DATA.resolve()


# Adam7: (first column, first row, column step, row step) of the seven passes.
_ADAM7 = ((0, 0, 8, 8), (4, 0, 8, 8), (0, 4, 4, 8), (2, 0, 4, 4), (0, 2, 2, 4), (1, 0, 2, 2))
_ADAM7 = (*_ADAM7, (0, 1, 1, 2))


def _filtered_rows(raw: np.ndarray, bpp: int, filters: tuple[int, ...]) -> bytes:
    """PNG scanlines of ``raw`` (rows of bytes), row i with filter ``filters[i % len]``."""
    x = raw.astype(np.int32)
    left = np.zeros_like(x)
    left[:, bpp:] = x[:, :-bpp]
    up = np.zeros_like(x)
    up[1:] = x[:-1]
    upleft = np.zeros_like(x)
    upleft[1:, bpp:] = x[:-1, :-bpp]
    p = left + up - upleft
    pa, pb, pc = np.abs(p - left), np.abs(p - up), np.abs(p - upleft)
    paeth = np.where((pa <= pb) & (pa <= pc), left, np.where(pb <= pc, up, upleft))
    predictors = [0 * x, left, up, (left + up) // 2, paeth]
    out = bytearray()
    for i in range(x.shape[0]):
        f = filters[i % len(filters)]
        out.append(f)
        out += ((x[i] - predictors[f][i]) % 256).astype(np.uint8).tobytes()
    return bytes(out)


def _png16(a: np.ndarray, filters: tuple[int, ...], interlace: bool) -> bytes:
    """A 16-bit PNG written independently of the codec under test: any filters, Adam7."""

    def chunk(tag: bytes, payload: bytes) -> bytes:
        crc = struct.pack(">I", zlib.crc32(tag + payload))
        return struct.pack(">I", len(payload)) + tag + payload + crc

    h, w, c = a.shape
    passes = _ADAM7 if interlace else ((0, 0, 1, 1),)
    body = b""
    for x0, y0, dx, dy in passes:
        sub = a[y0::dy, x0::dx]
        if sub.size:
            raw = sub.astype(">u2").view(np.uint8).reshape(sub.shape[0], -1)
            body += _filtered_rows(raw, 2 * c, filters)
    ihdr = struct.pack(">IIBBBBB", w, h, 16, {1: 0, 2: 4, 3: 2, 4: 6}[c], 0, 0, int(interlace))
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", ihdr)
        + chunk(b"IDAT", zlib.compress(body))
        + chunk(b"IEND", b"")
    )


@pytest.fixture(scope="session")
def reference_png16() -> Callable[[np.ndarray, tuple[int, ...], bool], bytes]:
    """A 16-bit PNG writer independent of swatch's codec: ``(uint16 H×W×C, filters, interlace)``.

    Row i uses PNG filter ``filters[i % len(filters)]`` (0 None … 4 Paeth); ``interlace`` writes
    Adam7. Files from other software use all of these, swatch's own writer only "Sub".
    """
    return _png16


# Which file (and channel) must become which map, for every PBR folder in ../shared/data.
# Written by hand from MANIFEST.md, not from the loader's output.
EXPECTED_MAPS: dict[str, dict[str, tuple[str | None, str | None]]] = {
    "ambientcg_via_renderer_rs/Bricks102_1K-JPG": {
        "basecolor": ("Bricks102_1K-JPG_Color.jpg", "RGB"),
        "normal": ("Bricks102_1K-JPG_NormalGL.jpg", "RGB"),
        "roughness": ("Bricks102_1K-JPG_Roughness.jpg", "gray"),
        "metallic": (None, None),
    },
    "ambientcg_via_renderer_rs/Ground054_1K-JPG": {
        "basecolor": ("Ground054_1K-JPG_Color.jpg", "RGB"),
        "normal": ("Ground054_1K-JPG_NormalGL.jpg", "RGB"),
        "roughness": ("Ground054_1K-JPG_Roughness.jpg", "gray"),
        "metallic": (None, None),
    },
    "ambientcg_via_renderer_rs/Metal049A_1K-JPG": {
        "basecolor": ("Metal049A_1K-JPG_Color.jpg", "RGB"),
        "normal": ("Metal049A_1K-JPG_NormalGL.jpg", "RGB"),
        "roughness": ("Metal049A_1K-JPG_Roughness.jpg", "gray"),
        "metallic": ("Metal049A_1K-JPG_Metalness.jpg", "gray"),
    },
    "ambientcg_via_simonwadsack/bark": {
        "basecolor": ("albedo.jpg", "RGB"),
        "normal": ("normal.jpg", "RGB"),
        "roughness": ("roughness.jpg", "gray"),
        "metallic": (None, None),
    },
    "ambientcg_via_simonwadsack/facade": {
        "basecolor": ("albedo.jpg", "RGB"),
        "normal": ("normal.jpg", "RGB"),
        "roughness": ("roughness.jpg", "gray"),
        "metallic": ("metallic.jpg", "gray"),
    },
    "ambientcg_via_simonwadsack/metal": {
        "basecolor": ("albedo.jpg", "RGB"),
        "normal": ("normal.jpg", "RGB"),
        "roughness": ("roughness.jpg", "gray"),
        "metallic": ("metallic.jpg", "gray"),
    },
    "ambientcg_via_simonwadsack/mossyrock": {
        "basecolor": ("albedo.jpg", "RGB"),
        "normal": ("normal.jpg", "RGB"),
        "roughness": ("roughness.jpg", "gray"),
        "metallic": (None, None),
    },
    "ambientcg_via_simonwadsack/onyx": {
        "basecolor": ("albedo.jpg", "RGB"),
        "normal": ("normal.jpg", "RGB"),
        "roughness": ("roughness.jpg", "gray"),
        "metallic": (None, None),
    },
    "polyhaven_via_edward_h26_personalwebsite/cliff_side": {
        "basecolor": ("cliff_side_diff_2k.jpg", "RGB"),
        "normal": ("cliff_side_nor_gl_2k.jpg", "RGB"),
        "roughness": ("cliff_side_arm_2k.jpg", "G"),
        "metallic": ("cliff_side_arm_2k.jpg", "B"),
    },
    "polyhaven_via_liminal/interior_concrete_wall_001": {
        "basecolor": ("interior_concrete_wall_001_diff_1k.jpg", "RGB"),
        "normal": ("interior_concrete_wall_001_nor_gl_1k.jpg", "RGB"),
        "roughness": ("interior_concrete_wall_001_rough_1k.jpg", "mean of RGB (gray)"),
        "metallic": (None, None),
    },
    "polyhaven_via_robotlocomotion_models/rosewood_veneer1": {
        "basecolor": ("rosewood_veneer1_diff_1k.jpg", "RGB"),
        "normal": ("rosewood_veneer1_nor_gl_1k.png", "RGB"),
        "roughness": ("rosewood_veneer1_rough_1k.png", "G"),
        "metallic": (None, None),
    },
    "polyhaven_via_wirehouse/metal_plate_02": {
        "basecolor": ("metal_plate_02_diff_1k.jpg", "RGB"),
        "normal": ("metal_plate_02_nor_gl_1k.jpg", "RGB"),
        "roughness": ("metal_plate_02_rough_1k.jpg", "gray"),
        "metallic": (None, None),
    },
    "polyhaven_via_wirehouse/rusty_metal_05": {
        "basecolor": ("rusty_metal_05_diff_1k.jpg", "RGB"),
        "normal": ("rusty_metal_05_nor_gl_1k.jpg", "RGB"),
        "roughness": ("rusty_metal_05_rough_1k.jpg", "gray"),
        "metallic": (None, None),
    },
}
STRIP = "deschaintre2020_guided_finetuning/crane1/crane1_example.png"


def pytest_generate_tests(metafunc: pytest.Metafunc) -> None:
    """Tests that take ``expected_folder`` run once per entry of :data:`EXPECTED_MAPS`."""
    if "expected_folder" in metafunc.fixturenames:
        metafunc.parametrize("expected_folder", sorted(EXPECTED_MAPS))


@pytest.fixture(scope="session")
def expected_maps() -> dict[str, dict[str, tuple[str | None, str | None]]]:
    """Folder (relative to shared data) → map → (expected file name, expected channels)."""
    return EXPECTED_MAPS


@pytest.fixture(scope="session")
def shared_material_folders(shared_data: Path) -> list[str]:
    """Every folder in the shared data with PBR maps (ambientCG / Poly Haven sources), relative."""
    out = []
    for pattern in ("ambientcg_via_*/*", "polyhaven_via_*/*"):
        out.extend(
            str(p.relative_to(shared_data)) for p in sorted(shared_data.glob(pattern)) if p.is_dir()
        )
    return out


@pytest.fixture(scope="session")
def crane_strip(shared_data: Path) -> Path:
    """The Deschaintre 2020 exemplar strip ``crane1_example.png`` (2 rows of 4 tiles), or skip."""
    path = shared_data / STRIP
    if not path.is_file():
        pytest.skip(
            f"{STRIP} not in the shared data — put the sample materials at ../shared/data beside the repository (or set SWATCH_TEST_DATA)"
        )
    return path


# ---------------------------------------------------------------------- synthetic folders
@dataclass
class SyntheticMaterial:
    """A material folder written by :func:`tmp_material` and the 8-bit arrays in its files."""

    path: Path
    arrays: dict[str, np.ndarray]  # role -> uint8 H x W x C as written
    files: dict[str, str]  # role -> file name


_LAYOUT_NAMES = {
    "ambientcg": {
        "color": "{n}_1K-PNG_Color{e}",
        "normal": "{n}_1K-PNG_NormalGL{e}",
        "roughness": "{n}_1K-PNG_Roughness{e}",
        "metallic": "{n}_1K-PNG_Metalness{e}",
        "ao": "{n}_1K-PNG_AmbientOcclusion{e}",
        "preview": "{n}{e}",
    },
    "polyhaven": {
        "color": "{n}_diff_1k{e}",
        "normal": "{n}_nor_gl_1k{e}",
        "arm": "{n}_arm_1k{e}",
        "disp": "{n}_disp_1k{e}",
    },
    "generic": {
        "color": "albedo{e}",
        "normal": "normal{e}",
        "roughness": "roughness{e}",
        "metallic": "metallic{e}",
    },
    "gltf": {
        "color": "{n}_baseColor{e}",
        "normal": "{n}_normal{e}",
        "metal_rough": "{n}_metallicRoughness{e}",
    },
    "swatch": {
        "diffuse": "diffuse{e}",
        "specular": "specular{e}",
        "normal": "normal{e}",
        "roughness": "roughness{e}",
    },
}


def _synthetic_arrays(h: int, w: int, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    # A smooth height field gives a plausible, tilted-but-outward normal map.
    height = 0.15 * np.sin(2 * np.pi * x / max(w, 2)) * np.cos(2 * np.pi * y / max(h, 2))
    gy, gx = np.gradient(height)
    n = np.stack([-gx * 8, gy * 8, np.ones_like(gx)], -1)  # OpenGL: +y up, rows grow downwards
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    color = np.clip(0.2 + 0.6 * rng.random((h, w, 3)), 0, 1)
    rough = np.clip(0.2 + 0.6 * x / max(w - 1, 1), 0, 1)[..., None]
    metal = (x > w / 2).astype(np.float64)[..., None]
    ao = np.full((h, w, 1), 0.9)

    def u8(a: np.ndarray) -> np.ndarray:
        return np.round(np.clip(a, 0, 1) * 255).astype(np.uint8)

    return {
        "color": u8(color),
        "diffuse": u8(color * 0.8),
        "specular": u8(np.full((h, w, 3), 0.25)),
        "normal": u8((n + 1) / 2),
        "roughness": u8(rough),
        "metallic": u8(metal),
        "ao": u8(ao),
        "preview": u8(rng.random((h, w, 3))),
        "disp": u8(np.clip(height + 0.5, 0, 1)[..., None]),
        "arm": np.concatenate([u8(ao), u8(rough), u8(metal)], -1),
        "metal_rough": np.concatenate([u8(np.ones_like(ao)), u8(rough), u8(metal)], -1),
    }


@pytest.fixture
def tmp_material(tmp_path: Path) -> Callable[..., SyntheticMaterial]:
    """Factory: ``tmp_material(layout, size=(w, h), ext=".png", name="Test", omit=(), seed=0)``.

    Writes a small synthetic material folder in one of the layouts ``ambientcg``, ``polyhaven``,
    ``generic``, ``gltf`` or ``swatch`` with Pillow (independent of the code under test) and
    returns the folder, the arrays written and the file names.
    """
    counter = {"n": 0}

    def make(
        layout: str,
        size: tuple[int, int] = (32, 24),
        ext: str = ".png",
        name: str = "Test",
        omit: tuple[str, ...] = (),
        seed: int = 0,
    ) -> SyntheticMaterial:
        counter["n"] += 1
        folder = tmp_path / f"{layout}_{counter['n']}"
        folder.mkdir()
        w, h = size
        arrays = _synthetic_arrays(h, w, seed)
        written: dict[str, np.ndarray] = {}
        files: dict[str, str] = {}
        for role, pattern in _LAYOUT_NAMES[layout].items():
            if role in omit:
                continue
            fname = pattern.format(n=name, e=ext)
            a = arrays[role]
            Image.fromarray(a[..., 0] if a.shape[2] == 1 else a).save(folder / fname, quality=100)
            written[role] = a
            files[role] = fname
        if layout == "swatch":
            (folder / "material.json").write_text(
                json.dumps(
                    {
                        "format": "swatch-material",
                        "format_version": 1,
                        "normal_convention": "opengl",
                    }
                )
            )
        (folder / "README.txt").write_text("not an image\n")
        return SyntheticMaterial(folder, written, files)

    return make


@pytest.fixture(scope="session")
def tiny_weights(tmp_path_factory) -> Callable[[str], Path]:
    """Weights files of an untrained ngf=4 net (fast), tagged with a scene like the shipped ones."""
    from swatch.net.unet import NetConfig, SvbrdfUNet
    from swatch.net.weights import save_weights

    root = tmp_path_factory.mktemp("weights")

    def make(scene: str = "ambient") -> Path:
        path = root / f"{scene}.safetensors"
        if not path.exists():
            torch.manual_seed(0)
            save_weights(SvbrdfUNet(NetConfig(ngf=4)), path, metadata={"scene": scene, "steps": 0})
        return path

    return make


def relief_material(h: int = 48, w: int = 64, *, fits: bool = True, seed: int = 0):
    """Relief that varies along both axes (so its normal convention is measurable), colour and
    roughness gradients, a metal half (``fits``) or a coloured specular that metal-rough cannot
    reproduce (``fits=False``: the glTF specular extension / MaterialX IOR graph path)."""
    from swatch.export.height import normals_from_height
    from swatch.maps import Svbrdf, metal_rough_to_diffuse_specular

    g = torch.Generator().manual_seed(seed)
    y, x = torch.meshgrid(torch.linspace(0, 1, h), torch.linspace(0, 1, w), indexing="ij")
    bumps = 2.5 * torch.sin(2 * math.pi * 3 * x) * torch.cos(2 * math.pi * 2 * y)
    bumps = bumps + 0.3 * torch.randn(h, w, generator=g)
    normal = normals_from_height(bumps[None, None], periodic=False)
    base = torch.stack([0.2 + 0.6 * x, 0.3 + 0.3 * y, 0.6 - 0.4 * x])[None]
    rough = (0.15 + 0.7 * y)[None, None]
    if fits:
        metal = (x > 0.5).float()[None, None]
        diffuse, specular = metal_rough_to_diffuse_specular(base, metal)
    else:
        diffuse = base
        specular = torch.stack([0.08 + 0.2 * y, 0.06 + 0.1 * x, 0.05 + 0 * x])[None]
    return Svbrdf(normal, diffuse, rough, specular).validate()


@pytest.fixture
def make_relief() -> Callable:
    """Factory: :func:`relief_material` (``h``, ``w``, ``fits``, ``seed``)."""
    return relief_material


NODE_TOOLS = Path(__file__).resolve().parent / "export" / "node"
GLTF_VALIDATOR = NODE_TOOLS / "node_modules" / "gltf-validator"


@pytest.fixture(scope="session")
def gltf_validator() -> list[str]:
    """The command that runs the Khronos glTF-Validator (npm ``gltf-validator``), or skip.

    Installed by ``npm ci --prefix tests/export/node`` (``.ci/run`` does this).
    """
    node = shutil.which("node")
    if node is None or not GLTF_VALIDATOR.is_dir():
        pytest.skip("glTF validator not installed (npm ci --prefix tests/export/node)")
    return [node, str(NODE_TOOLS / "validate_gltf.mjs")]
