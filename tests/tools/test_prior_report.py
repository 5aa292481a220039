"""``python -m tools.prior_report``: the prior report's tables on the command line."""

from __future__ import annotations

from tools.prior_report import main


def test_cli_prints_the_family_table(tiny_weights, single_thread, capsys):
    main(
        [
            "--weights",
            str(tiny_weights()),
            "--scene",
            "ambient",
            "--count",
            "2",
            "--size",
            "256",
            "--by-family",
        ]
    )
    out = capsys.readouterr().out
    assert "| network |" in out and "| family | n | normal net / mean |" in out
