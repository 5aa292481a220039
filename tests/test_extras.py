"""Optional dependencies: a command that needs an extra's package says which extra, in one line;
the core does not import them."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from swatch.cli import main
from swatch.errors import SwatchError
from swatch.extras import installed, require

ROOT = Path(__file__).resolve().parents[1]


def test_require_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # as if not installed
    assert not installed("matplotlib")
    with pytest.raises(SwatchError, match=r"matplotlib.*not installed") as err:
        require("matplotlib", "eval", "The plots")
    assert "pip install 'swatch[eval]'" in str(err.value)
    assert require("json", "eval", "JSON") is sys.modules["json"]


def test_require_names_the_package_and_the_file(monkeypatch, tmp_path):
    """Where the package's name differs from its import name, the line names the package; a
    reader names the file it was reading; a fix may replace the extra's."""
    monkeypatch.setitem(sys.modules, "pxr", None)
    with pytest.raises(SwatchError) as err:
        require("pxr", "export", "reading USD", package="usd-core", path=tmp_path / "m.usda")
    assert str(err.value) == (
        f"{tmp_path / 'm.usda'}: reading USD needs the Python package 'usd-core', which is not "
        "installed — pip install 'swatch[export]'"
    )
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)
    with pytest.raises(SwatchError, match=r"^writing MP4 .*'imageio-ffmpeg'.* — or a \.gif$"):
        require(
            "imageio_ffmpeg", "export", "writing MP4", package="imageio-ffmpeg", fix="or a .gif"
        )


def test_swatch_run_on_a_cluster_without_dask_is_one_line(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "distributed", None)
    (tmp_path / "ex").mkdir()
    jobs = tmp_path / "jobs.toml"
    jobs.write_text('[[jobs]]\nphotos = ["p.png"]\nexemplars = ["ex"]\noutput = "out"\n')
    (tmp_path / "p.png").write_bytes(b"")
    assert main(["run", str(jobs), "--workers", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "pip install 'swatch[jobs]'" in err and "--workers 0" in err


def test_evaluate_convergence_without_matplotlib_is_one_line(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    args = ["evaluate", str(tmp_path), "-o", str(tmp_path / "ev")]
    assert main([*args, "--convergence", "0,10"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "pip install 'swatch[eval]'" in err


def test_transfer_and_export_code_import_no_extra():
    code = (
        "import sys, swatch.pipeline, swatch.export, swatch.export.previews, "
        "swatch.methods.lookup, swatch.jobs, swatch.cli; "
        "print([m for m in ('matplotlib', 'scipy', 'imageio', 'dask', 'distributed') "
        "if m in sys.modules])"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]"


def test_core_dependencies_leave_the_extras_out():
    import tomllib

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    core = " ".join(project["dependencies"])
    for name in ("matplotlib", "scipy", "imageio", "dask"):
        assert name not in core, name
    extras = project["optional-dependencies"]
    assert "matplotlib" in " ".join(extras["eval"]) and "dask" in " ".join(extras["jobs"])
    assert any("usd-core==" in d for d in extras["export"])
    assert any(d.startswith("pytorch-msssim==") for d in project["dependencies"])
