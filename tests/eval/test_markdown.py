"""The report's Markdown pages: means over materials, the better init in bold."""

from swatch.eval.curves import curves_by_init
from swatch.eval.markdown import curve_table, prior_vs_random_markdown


def _row(step, v):
    return {
        "step": step,
        "normal": v,
        "diffuse": v,
        "roughness": v,
        "specular": v,
        "render_rmse": v,
    }


def test_curve_tables_average_and_mark_the_better_init():
    curves = {
        "a": {"prior": [_row(0, 0.4), _row(10, 0.2)], "random": [_row(0, 0.9), _row(10, 0.1)]},
        "b": {"prior": [_row(0, 0.2), _row(10, 0.4)], "random": [_row(0, 0.7), _row(10, 0.5)]},
    }
    lines = curve_table(curves).splitlines()
    assert lines[2].startswith("| 0 | **0.3000** | 0.8000 |")
    assert lines[3].startswith("| 10 | **0.3000** | **0.3000** |")  # a tie marks both
    # the older layout (one list per material, prior init) still reads
    assert curves_by_init({"a": [_row(0, 0.1)]}) == {"a": {"prior": [_row(0, 0.1)]}}
    assert "(random)" not in curve_table({"a": [_row(0, 0.1)]})
    doc = {
        "config": {"iterations": 10},
        "convergence": curves,
        "per_material": {
            "a": {"ours": _row(10, 0.2), "random_init": _row(10, 0.1)},
            "b": {"ours": _row(10, 0.4), "random_init": _row(10, 0.5)},
        },
    }
    md = prior_vs_random_markdown(doc)
    assert "| a | 0.2000 / **0.1000** |" in md and "| b | **0.4000** / 0.5000 |" in md
