"""The option choices (swatch.choices) match the library's sets, parse case-insensitively and are
listed in ``--help``."""

from __future__ import annotations

import re

import pytest

from swatch import choices
from swatch.cli import main
from swatch.eval.protocol import LIGHTINGS
from swatch.export import ALL, FORMATS, OPTIONAL_FORMATS
from swatch.export.textures import TEXTURE_FORMATS
from swatch.materials import save_material
from swatch.methods import METHODS
from swatch.synth.procedural import FAMILIES, generate


@pytest.mark.parametrize(
    ("enum", "library"),
    [
        (choices.ExportFormat, (*FORMATS, *OPTIONAL_FORMATS, ALL)),
        (choices.TextureFormat, TEXTURE_FORMATS),
        (choices.Method, METHODS),
        (choices.Lighting, LIGHTINGS),
        (choices.Family, FAMILIES),
    ],
)
def test_every_library_value_is_a_choice(enum, library):
    # Same set: a format the exporter gains without a member here could not be asked for.
    assert {m.value for m in enum} == set(library)


def test_members_are_their_strings():
    assert choices.ExportFormat.GLTF == "gltf" and f"{choices.Method.PATCH}" == "patch"


@pytest.fixture
def material(tmp_path):
    return save_material(generate(3, 32), tmp_path / "mat")


@pytest.mark.parametrize("spelling", ["GLTF", "gltf", "Gltf"])
def test_export_format_is_case_insensitive(tmp_path, material, capsys, spelling):
    out = tmp_path / f"{spelling}.glb"
    assert main(["export", str(material), "--format", spelling, "-o", str(out)]) == 0
    assert out.is_file()
    assert "(gltf," in capsys.readouterr().out


def test_texture_format_and_normal_are_case_insensitive(tmp_path, material):
    out = tmp_path / "unreal"
    args = ["export", str(material), "--format", "Unreal", "-o", str(out)]
    assert main([*args, "--texture-format", "JPG", "--normal", "DX"]) == 0
    assert any(p.suffix == ".jpg" for p in out.iterdir())


def test_format_has_no_short_f(tmp_path, material, capsys):
    # -f means force in most tools; here it is no alias of --format any more.
    rc = main(["export", str(material), "-f", "gltf", "-o", str(tmp_path / "x.glb")])
    err = capsys.readouterr().err
    assert rc == 2 and "No such option: -f" in err
    assert not (tmp_path / "x.glb").exists()


def test_a_bad_choice_is_one_line_listing_the_choices(tmp_path, material, capsys):
    rc = main(["export", str(material), "--format", "fbx", "-o", str(tmp_path / "x")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1, err
    assert err.startswith("error: Invalid value for '--format'") and "'gltf'" in err
    assert err.endswith("see swatch export -h")


@pytest.mark.parametrize(
    ("command", "flag", "values"),
    [
        (
            "export",
            "--format",
            ["gltf", "mtlx", "usd", "usdz", "unreal", "unity", "hdrp", "blender", "blend", "all"],
        ),
        ("export", "--texture-format", ["png", "jpg", "exr"]),
        ("export", "--normal", ["gl", "dx"]),
        ("transfer", "--method", ["patch", "net", "lookup"]),
        ("transfer", "--init", ["prior", "random"]),
        ("transfer", "--keep-pretrained-normals", ["auto", "on", "off"]),
        ("transfer", "--normal-convention", ["auto", "gl", "dx"]),
        ("info", "--normal-convention", ["auto", "gl", "dx"]),
        ("render", "--scene", ["ambient", "flash"]),
        ("evaluate", "--lighting", ["ambient", "mixed", "raking", "overcast", "soft"]),
        ("evaluate", "--exemplar-source", ["gt", "capture"]),
    ],
)
def test_help_lists_the_choices(capsys, monkeypatch, command, flag, values):
    monkeypatch.setenv("COLUMNS", "400")  # one line per option, no wrapping inside the list
    assert main([command, "--help"]) == 0
    line = next(
        x for x in capsys.readouterr().out.splitlines() if re.match(rf"^[│\s*]*{flag}[ ,]", x)
    )
    assert "|".join(values) in line, line


@pytest.mark.parametrize(
    "args",
    [
        ["transfer", "p.png", "-e", "ex", "-o", "out", "--method", "LOOKUP", "--bits", "3"],
        ["transfer", "p.png", "-e", "ex", "-o", "out", "--init", "Random", "--bits", "3"],
        ["transfer", "p.png", "-e", "ex", "-o", "out", "--keep-pretrained-normals", "ON"],
    ],
)
def test_transfer_choices_parse_case_insensitively(tmp_path, monkeypatch, capsys, args):
    monkeypatch.chdir(tmp_path)
    rc = main([*args, "--bits", "3"])
    err = capsys.readouterr().err
    # Parsed: the command's own check of --bits answers, not the parser.
    assert rc == 2 and "--bits must be 8 or 16" in err, err
