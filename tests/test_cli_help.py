"""What ``swatch --help`` shows, and the spellings every command shares (--exposure, --size)."""

from __future__ import annotations

import re

import numpy as np
import pytest
from PIL import Image

from swatch.cli import app, main
from swatch.cli.root import COMMAND_ORDER
from swatch.materials import save_material
from swatch.synth.procedural import generate

USER_ORDER = [
    "transfer",
    "capture",
    "view",
    "app",
    "export",
    "run",
    "info",
    "render",
    "preview",
    "demo",
    "evaluate",
    "synth",
    "pretrain",
]


def _help_commands(capsys) -> list[str]:
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    block = out[out.index("Commands") :]
    return re.findall(r"^\W*([a-z]+)\s{2,}", block, flags=re.M)


def test_help_lists_commands_in_the_order_a_user_needs_them(capsys):
    assert _help_commands(capsys) == USER_ORDER


def test_every_registered_command_has_a_place_in_the_order():
    registered = {c.name or c.callback.__name__ for c in app.registered_commands}
    assert registered == set(COMMAND_ORDER)


def test_a_command_missing_from_the_order_is_listed_last(capsys, monkeypatch):
    monkeypatch.setattr(
        "swatch.cli.root.COMMAND_ORDER", tuple(n for n in USER_ORDER if n != "view")
    )
    assert _help_commands(capsys) == [n for n in USER_ORDER if n != "view"] + ["view"]


@pytest.mark.parametrize("command", ["transfer", "capture", "view", "preview"])
def test_exposure_is_one_spelling_in_ev(capsys, monkeypatch, command):
    monkeypatch.setenv("COLUMNS", "400")
    assert main([command, "--help"]) == 0
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if " --exposure " in x)
    assert "EV" in line, line
    assert " --ev " not in out  # the old capture spelling is hidden


@pytest.mark.parametrize("command", ["info", "render", "export", "view", "preview", "synth"])
def test_size_is_the_long_side_everywhere(capsys, monkeypatch, command):
    monkeypatch.setenv("COLUMNS", "400")
    assert main([command, "--help"]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if " --size " in x)
    assert "long side" in line.lower(), line


def test_capture_ev_still_works_with_a_warning(tmp_path, capsys):
    rc = main(["capture", str(tmp_path / "missing.png"), "-o", str(tmp_path / "ex"), "--ev", "1"])
    err = capsys.readouterr().err.splitlines()
    assert err[0] == "warning: --ev is deprecated and will be removed; use --exposure"
    assert rc == 2 and "missing.png" in err[1]


def test_capture_exposure_errors_name_the_new_flag(tmp_path, capsys):
    photo = tmp_path / "p.png"
    Image.fromarray(np.random.default_rng(0).integers(0, 255, (64, 64, 3), np.uint8)).save(photo)
    rc = main(["capture", str(photo), "-o", str(tmp_path / "ex"), "--exposure", "99"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and err.startswith("error: --exposure ") and "within ±16" in err, err


def test_view_without_output_writes_to_the_current_folder(tmp_path, monkeypatch, capsys):
    material = save_material(generate(3, 32), tmp_path / "Wall Paint")
    before = sorted(p.name for p in material.iterdir())
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    assert main(["view", str(material), "--no-open", "--size", "32"]) == 0
    assert (work / "Wall_Paint_viewer.html").is_file()
    assert sorted(p.name for p in material.iterdir()) == before
    assert "Wall_Paint_viewer.html" in capsys.readouterr().out
