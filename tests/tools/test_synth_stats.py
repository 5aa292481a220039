"""``python -m tools.synth_stats``: generated against real statistics as one table."""

from __future__ import annotations

from tools.synth_stats import main


def test_prints_the_generated_column(capsys, single_thread):
    assert main(["--generated", "2", "--size", "64"]) == 0
    out = capsys.readouterr().out
    assert "| statistic |" in out and "generated" in out and "real" not in out.split("\n")[0]


def test_a_folder_without_materials_is_exit_code_2(tmp_path, capsys):
    assert main(["--real", str(tmp_path), "--generated", "1", "--size", "64"]) == 2
    assert "no readable material" in capsys.readouterr().err
