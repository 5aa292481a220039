"""docs/api.md runs as written: every ``python`` block, in order, in one namespace, in an empty
folder, with the shipped weights."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

import pytest

import swatch

API_MD = Path(__file__).resolve().parents[1] / "docs" / "api.md"
BLOCK = re.compile(r"^```python\n(.*?)^```", re.S | re.M)
# ``print(x)  # 96 96``: what the page says the line prints.
SAYS = re.compile(r"^print\((.*)\)\s+#\s+(.+)$")

pytestmark = pytest.mark.usefixtures("single_thread")


def _blocks() -> list[str]:
    return BLOCK.findall(API_MD.read_text(encoding="utf-8"))


def test_the_page_has_its_examples():
    text = "\n".join(_blocks())
    for call in ("swatch.transfer(", "swatch.transfer_many(", "export_material(", "capture("):
        assert call in text
    assert "load_material(" in text and "save_material(" in text and "run_jobs(" in text


def test_every_block_runs_and_prints_what_it_says(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    for i, block in enumerate(_blocks(), start=1):
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            exec(compile(block, f"docs/api.md block {i}", "exec"), namespace)  # noqa: S102
        printed = out.getvalue().splitlines()
        claims = [m[2] for m in map(SAYS.match, block.splitlines()) if m]
        for claim in claims:
            # The comment may explain after a colon: "256: the capture's working size".
            assert claim.split(": ")[0] in printed, (i, claim, printed)
    assert (tmp_path / "batch" / "photo1" / "material.json").is_file()
    assert (tmp_path / "jobs" / "pair" / "photo2" / "material.json").is_file()
    assert (tmp_path / "jobs" / "wall_export" / "gltf" / "wall.glb").is_file()


def test_the_top_level_names_exist():
    for name in ("transfer", "transfer_many", "load_material", "save_material", "export_material"):
        assert callable(getattr(swatch, name)), name
    with pytest.raises(AttributeError):
        swatch.no_such_name  # noqa: B018
