"""Fuzzing the readers: mutated documents end in a result or one line, quickly, touching nothing.

Small valid documents of every format (``.gltf``, ``.glb``, ``.mtlx``, ``.usda``, ``.usdz``,
``.zip``, a ``swatch export`` folder, TOML and YAML job files) are mutated by hypothesis —
truncated, bit-flipped, spliced, repeated (huge counts), values swapped for wrong types, huge
numbers, self-references (cycles) and paths that escape the document — and handed to
``swatch info``, the exemplar loader or the job-file loader. Every case must end in

* a result, or one :class:`~swatch.errors.SwatchError` line (``swatch info``: exit 2, one
  ``error:`` line, no traceback) — never another exception;
* within :data:`TIME_BOUND` seconds;
* without opening the planted file outside the document (an audit hook sees every open), and
  without writing anywhere but the temporary folder, which is empty again afterwards.

The normal suite runs a short, seeded campaign (:data:`EXAMPLES` cases per format, a few
seconds in all). A longer one: ``SWATCH_FUZZ_EXAMPLES=2000 HYPOTHESIS_PROFILE=explore pytest
tests/readers/test_fuzz.py``.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
import shutil
import sys
import tempfile
import time
import warnings
import zipfile
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from PIL import Image

from swatch.cli import main
from swatch.errors import SwatchError

pytestmark = pytest.mark.usefixtures("single_thread")

EXAMPLES = int(os.environ.get("SWATCH_FUZZ_EXAMPLES", "8"))
TIME_BOUND = 20.0  # seconds per case; a hostile file must not push a reader past it
_SETTINGS = settings(
    max_examples=EXAMPLES,
    deadline=None,  # the time bound is checked below, after the first case's imports
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


# ---------------------------------------------------------------------- what a case may touch
class _Watch:
    """Files opened while a case runs (an audit hook: Python-level opens, Pillow's included)."""

    active: _Watch | None = None

    def __init__(self) -> None:
        self.opened: list[tuple[str, str]] = []


def _audit(event: str, args: tuple) -> None:
    watch = _Watch.active
    if watch is None or event != "open":
        return
    path, mode = args[0], args[1]
    if isinstance(path, str | bytes | os.PathLike):
        watch.opened.append((os.fsdecode(path), str(mode or "r")))


sys.addaudithook(_audit)  # cheap while no case runs; hooks cannot be removed


@contextlib.contextmanager
def _watched() -> Iterator[_Watch]:
    watch = _Watch()
    _Watch.active = watch
    try:
        yield watch
    finally:
        _Watch.active = None


def _png_bytes(value: int = 120, side: int = 8) -> bytes:
    rng = np.random.default_rng(value)
    buf = io.BytesIO()
    Image.fromarray(rng.integers(0, 256, (side, side, 3), dtype=np.uint8)).save(buf, "PNG")
    return buf.getvalue()


# ---------------------------------------------------------------------- seeds
_MTLX = """<?xml version="1.0"?>
<materialx version="1.38">
  <standard_surface name="S" type="surfaceshader">
    <input name="base_color" type="color3" nodename="mix1" />
    <input name="specular_roughness" type="float" nodename="rough" />
    <input name="normal" type="vector3" nodename="nmap" />
  </standard_surface>
  <surfacematerial name="M" type="material">
    <input name="surfaceshader" type="surfaceshader" nodename="S" />
  </surfacematerial>
  <multiply name="mix1" type="color3">
    <input name="in1" type="color3" nodename="color" />
    <input name="in2" type="color3" value="1, 1, 1" />
  </multiply>
  <image name="color" type="color3">
    <input name="file" type="filename" value="c.png" colorspace="srgb_texture" />
  </image>
  <extract name="rough" type="float">
    <input name="in" type="color3" nodename="color" />
    <input name="index" type="integer" value="1" />
  </extract>
  <normalmap name="nmap" type="vector3">
    <input name="in" type="vector3" nodename="ntex" />
  </normalmap>
  <image name="ntex" type="vector3">
    <input name="file" type="filename" value="n.png" />
  </image>
</materialx>
"""

_USDA = """#usda 1.0
def Material "M"
{
    token outputs:surface.connect = </M/S.outputs:surface>
    def Shader "S"
    {
        uniform token info:id = "UsdPreviewSurface"
        color3f inputs:diffuseColor.connect = </M/T.outputs:rgb>
        float inputs:roughness.connect = </M/T.outputs:g>
        float inputs:metallic = 0.25
        float inputs:ior = 1.5
        token outputs:surface
    }
    def Shader "T"
    {
        uniform token info:id = "UsdUVTexture"
        asset inputs:file = @c.png@
        token inputs:sourceColorSpace = "sRGB"
        float3 outputs:rgb
        float outputs:g
    }
}
"""

_TOML = """[defaults]
exemplars = ["ex"]
iterations = 3
method = "lookup"

[[jobs]]
name = "a"
photos = ["p.png"]
output = "out/a"
export = ["gltf"]
"""

_YAML = """defaults: &d
  exemplars: [ex]
  iterations: 3
jobs:
  - name: a
    photos: [p.png]
    output: out/a
  - <<: *d
    name: b
    photos: [q.png]
    output: out/b
"""


def _gltf_doc() -> dict:
    return {
        "asset": {"version": "2.0"},
        "materials": [
            {
                "pbrMetallicRoughness": {
                    "baseColorTexture": {"index": 0},
                    "metallicRoughnessTexture": {"index": 1},
                    "baseColorFactor": [1, 1, 1, 1],
                    "roughnessFactor": 0.8,
                },
                "normalTexture": {"index": 0, "scale": 1.0},
            }
        ],
        "textures": [{"source": 0}, {"source": 1}],
        "images": [{"uri": "c.png"}, {"bufferView": 0, "mimeType": "image/png"}],
        "buffers": [{"uri": "b.bin", "byteLength": 0}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 0}],
    }


@pytest.fixture(scope="module")
def seeds(tmp_path_factory) -> dict[str, Path]:
    """One folder per format, each holding a small valid document (the key's file) and what
    it refers to; a secret image lies beside them, outside every document."""
    from swatch.export import export_material
    from swatch.materials import save_material
    from swatch.synth.procedural import generate

    root = tmp_path_factory.mktemp("fuzz")
    (root / "secret.png").write_bytes(_png_bytes(7))
    out: dict[str, Path] = {}

    def folder(name: str) -> Path:
        (root / name).mkdir()
        return root / name

    d = folder("gltf")
    png = _png_bytes()
    (d / "c.png").write_bytes(png)
    (d / "b.bin").write_bytes(png)
    doc = _gltf_doc()
    doc["buffers"][0]["byteLength"] = doc["bufferViews"][0]["byteLength"] = len(png)
    (d / "wall.gltf").write_text(json.dumps(doc))
    out["gltf"] = d / "wall.gltf"
    material = generate(3, 16)
    out["glb"] = export_material(material, folder("glb") / "wall.glb", "gltf", name="wall")
    d = folder("mtlx")
    (d / "c.png").write_bytes(png)
    (d / "n.png").write_bytes(_png_bytes(3))
    (d / "wall.mtlx").write_text(_MTLX)
    out["mtlx"] = d / "wall.mtlx"
    d = folder("usda")
    (d / "c.png").write_bytes(png)
    (d / "wall.usda").write_text(_USDA)
    out["usda"] = d / "wall.usda"
    d = folder("usdz")
    with zipfile.ZipFile(d / "wall.usdz", "w") as z:
        z.writestr("wall.usda", _USDA)
        z.writestr("c.png", png)
    out["usdz"] = d / "wall.usdz"
    mat = save_material(material, root / "mat")
    d = folder("zip")
    with zipfile.ZipFile(d / "wall.zip", "w", zipfile.ZIP_DEFLATED) as z:
        for f in sorted(mat.iterdir()):
            z.write(f, f"Wall_1K/{f.name}")
    out["zip"] = d / "wall.zip"
    exp = export_material(material, root / "export" / "ue", "unreal", name="wall")
    out["export"] = exp / "export.json"
    d = folder("jobs")
    (d / "jobs.toml").write_text(_TOML)
    (d / "jobs.yaml").write_text(_YAML)
    out["toml"], out["yaml"] = d / "jobs.toml", d / "jobs.yaml"
    return out


# ---------------------------------------------------------------------- mutations
def _escapes(secret: Path) -> list[str]:
    return [
        "../secret.png",
        "../../secret.png",
        str(secret),
        "c.png/../../secret.png",
        "%2e%2e/secret.png",
        "file://" + str(secret),
        "",
        "a\x00b",
        "data:image/png;base64,!!!!",
        "x" * 5000,
    ]


def _hostile_values(secret: Path) -> st.SearchStrategy:
    return st.one_of(
        st.none(),
        st.booleans(),
        st.integers(-(2**63), 2**63),
        st.sampled_from([-1, 0, 1, 7, 10**9, 10**12, 2**31]),
        st.floats(allow_nan=True, allow_infinity=True),
        st.text(max_size=12),
        st.sampled_from(_escapes(secret)),
        st.lists(st.integers(-3, 3), max_size=4),
        st.dictionaries(st.text(max_size=4), st.integers(), max_size=2),
    )


def _bytes_mutation(data: bytes, draw: Callable) -> bytes:
    kind = draw(st.sampled_from(["truncate", "flip", "splice", "repeat"]))
    n = len(data)
    if kind == "truncate":
        return data[: draw(st.integers(0, max(n - 1, 0)))]
    if kind == "flip":
        b = bytearray(data)
        for i in draw(st.lists(st.integers(0, n - 1), min_size=1, max_size=16)):
            b[i] ^= 1 << draw(st.integers(0, 7))
        return bytes(b)
    at = draw(st.integers(0, n))
    if kind == "splice":
        return data[:at] + draw(st.binary(min_size=1, max_size=64)) + data[at:]
    end = min(n, at + draw(st.integers(1, 32)))
    return data[:at] + data[at:end] * draw(st.integers(2, 2000)) + data[end:]


def _json_paths(node, prefix=()) -> list[tuple]:
    paths = [prefix]
    if isinstance(node, dict):
        for k, v in node.items():
            paths += _json_paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            paths += _json_paths(v, (*prefix, i))
    return paths


def _json_mutation(text: str, draw: Callable, secret: Path) -> str:
    doc = json.loads(text)
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p in _json_paths(doc) if p]
        path = draw(st.sampled_from(paths))
        parent = doc
        for key in path[:-1]:
            parent = parent[key]
        if draw(st.booleans()) and isinstance(parent, list):
            parent.extend([parent[path[-1]]] * draw(st.integers(1, 50)))  # huge counts
        else:
            parent[path[-1]] = draw(_hostile_values(secret))
    return json.dumps(doc)


def _text_mutation(text: str, draw: Callable, secret: Path) -> str:
    kind = draw(st.sampled_from(["value", "cycle", "bytes", "lines"]))
    if kind == "value":
        spans = [m.span(1) for m in re.finditer(r"@([^@\n]*)@", text)]
        spans += [m.span(1) for m in re.finditer(r'"([^"\n]*)"', text)]
        if spans:
            a, b = draw(st.sampled_from(spans))
            new = draw(st.one_of(st.sampled_from(_escapes(secret)), st.text(max_size=12)))
            new = new.replace('"', "").replace("@", "").replace("\x00", "")
            return text[:a] + new + text[b:]
    if kind == "cycle":  # make a node feed itself, or a later node feed an earlier one
        names = re.findall(r'<\w+ name="([^"]+)"', text)
        refs = list(re.finditer(r'nodename="([^"]+)"', text))
        if names and refs:
            m = draw(st.sampled_from(refs))
            return text[: m.start(1)] + draw(st.sampled_from(names)) + text[m.end(1) :]
    if kind == "lines":
        lines = text.splitlines(keepends=True)
        i = draw(st.integers(0, len(lines) - 1))
        return "".join(lines[:i] + lines[i : i + 1] * draw(st.integers(0, 200)) + lines[i + 1 :])
    return _bytes_mutation(text.encode(), draw).decode("utf-8", "replace")


def _zip_mutation(path: Path, draw: Callable, secret: Path) -> bytes:
    with zipfile.ZipFile(path) as z:
        members = [(i.filename, z.read(i)) for i in z.infolist()]
    kind = draw(st.sampled_from(["rename", "many", "member", "bytes"]))
    if kind == "bytes":
        return _bytes_mutation(path.read_bytes(), draw)
    i = draw(st.integers(0, len(members) - 1))
    name, data = members[i]
    if kind == "rename":
        members[i] = (
            draw(
                st.sampled_from(
                    [
                        "../x.png",
                        "/abs.png",
                        "a/../../b.png",
                        "a" * 300 + ".png",
                        "C:/x.png",
                        "dir/",
                    ]
                )
            ),
            data,
        )
    elif kind == "many":
        members += [(f"m{k}/{name}", data[:8]) for k in range(draw(st.integers(1, 300)))]
    elif name.endswith((".usda", ".gltf")):
        members[i] = (name, _text_mutation(data.decode(), draw, secret).encode())
    else:
        members[i] = (name, _bytes_mutation(data, draw))
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for n, d in members:
            with contextlib.suppress(ValueError):  # zipfile refuses a few names itself
                z.writestr(n, d)
    return buf.getvalue()


# ---------------------------------------------------------------------- the property
def _case(seeds: dict[str, Path], kind: str, mutate: Callable[[Path], bytes], entry: str) -> None:
    """Copy ``kind``'s seed folder, mutate its document, read it through ``entry``."""
    secret = seeds["gltf"].parent.parent / "secret.png"
    with tempfile.TemporaryDirectory(prefix="fuzzcase-") as case_name:
        case = Path(case_name)
        work, sandbox = case / "work", case / "tmp"
        sandbox.mkdir()
        src = seeds[kind]
        folder = src.parent
        shutil.copytree(folder, work / folder.name)
        doc = work / folder.name / src.name
        doc.write_bytes(mutate(doc))
        before = sorted(p for p in work.rglob("*"))
        old_tmp = tempfile.tempdir
        tempfile.tempdir = str(sandbox)
        t0 = time.perf_counter()
        try:
            with _watched() as watch:
                _read(entry, doc)
        finally:
            tempfile.tempdir = old_tmp
        elapsed = time.perf_counter() - t0
        assert elapsed < TIME_BOUND, f"{kind} via {entry} took {elapsed:.1f} s"
        read = [p for p, _ in watch.opened]
        assert str(secret) not in read and not any(p.endswith("secret.png") for p in read), read
        writes = [p for p, mode in watch.opened if set(mode) & set("wax+")]
        outside = [p for p in writes if not Path(p).resolve().is_relative_to(sandbox.resolve())]
        assert outside == [], outside
        assert list(sandbox.iterdir()) == [], "temporary files were left behind"
        assert sorted(p for p in work.rglob("*")) == before, "the input folder changed"


def _read(entry: str, doc: Path) -> None:
    target = doc.parent if doc.name == "export.json" else doc
    if entry == "jobs":
        from swatch.jobs import load_jobs

        with contextlib.suppress(SwatchError):
            load_jobs(doc)
        return
    if entry == "exemplars":
        from swatch.readers import load_exemplars_with_report

        try:
            load_exemplars_with_report(target, size=16)
        except SwatchError as e:
            assert "\n" not in str(e) and len(str(e)) <= 600, str(e)
        return
    err = io.StringIO()
    with (
        warnings.catch_warnings(record=True) as caught,
        contextlib.redirect_stdout(io.StringIO()),
        contextlib.redirect_stderr(err),
    ):
        warnings.simplefilter("always")
        rc = main(["info", str(target)])
    text = err.getvalue()
    # A third-party parser's warning would reach the user's terminal as noise.
    noise = [f"{w.category.__name__}: {w.message}" for w in caught if "site-packages" in w.filename]
    assert noise == [], noise
    assert rc in (0, 2), text
    assert "Traceback" not in text and "Warning:" not in text, text
    errors = [line for line in text.splitlines() if line.startswith("error: ")]
    assert len(errors) == (1 if rc == 2 else 0), text
    assert all(len(line) <= 620 for line in errors), errors


_ENTRIES = st.sampled_from(["info", "exemplars"])


@pytest.mark.parametrize("kind", ["gltf", "export"])
@_SETTINGS
@given(data=st.data(), entry=_ENTRIES)
def test_fuzz_json_documents(seeds, kind, data, entry):
    secret = seeds["gltf"].parent.parent / "secret.png"
    mutate = data.draw(st.sampled_from(["json", "bytes"]))

    def mutation(doc: Path) -> bytes:
        text = doc.read_text()
        if mutate == "json":
            return _json_mutation(text, data.draw, secret).encode()
        return _bytes_mutation(text.encode(), data.draw)

    _case(seeds, kind, mutation, entry)


@pytest.mark.parametrize("kind", ["mtlx", "usda"])
@_SETTINGS
@given(data=st.data(), entry=_ENTRIES)
def test_fuzz_text_documents(seeds, kind, data, entry):
    pytest.importorskip("MaterialX" if kind == "mtlx" else "pxr")
    secret = seeds["gltf"].parent.parent / "secret.png"
    _case(
        seeds, kind, lambda doc: _text_mutation(doc.read_text(), data.draw, secret).encode(), entry
    )


@pytest.mark.parametrize("kind", ["glb", "zip", "usdz"])
@_SETTINGS
@given(data=st.data(), entry=_ENTRIES)
def test_fuzz_binary_documents(seeds, kind, data, entry):
    pytest.importorskip("pxr" if kind == "usdz" else "pygltflib")
    secret = seeds["gltf"].parent.parent / "secret.png"

    def mutation(doc: Path) -> bytes:
        if kind == "glb":
            return _bytes_mutation(doc.read_bytes(), data.draw)
        return _zip_mutation(doc, data.draw, secret)

    _case(seeds, kind, mutation, entry)


@pytest.mark.parametrize("kind", ["toml", "yaml"])
@_SETTINGS
@given(data=st.data())
def test_fuzz_job_files(seeds, kind, data):
    secret = seeds["gltf"].parent.parent / "secret.png"

    def mutation(doc: Path) -> bytes:
        text = doc.read_text()
        if kind == "yaml" and data.draw(st.booleans()):  # aliases: bombs and cycles
            depth, width = data.draw(st.integers(1, 9)), data.draw(st.integers(1, 12))
            body = 'a0: &a0 ["lol"]\n' + "".join(
                f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * width)}]\n" for i in range(1, depth)
            )
            return (body + f"jobs: *a{depth - 1}\n").encode()
        return _text_mutation(text, data.draw, secret).encode()

    _case(seeds, kind, mutation, "jobs")
