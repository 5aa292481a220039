import json

from swatch.cli import main


def test_evaluate_tiny_material_writes_report(tmp_path, tiny_weights, single_thread):
    from swatch.materials import save_material
    from swatch.synth.procedural import generate

    save_material(generate(2, size=128), tmp_path / "gt")
    out = tmp_path / "report"
    args = [
        "evaluate",
        str(tmp_path / "gt"),
        "-o",
        str(out),
        "--photo-size",
        "160",
        "--iterations",
        "1",
        "--conditions",
        "pretrained,ours,mean,lookup",
        "--convergence",
        "0,1",
        "--weights",
        str(tiny_weights()),
    ]
    assert main(args) == 0
    doc = json.loads((out / "metrics.json").read_text())
    assert set(doc["summary"]) == {"pretrained", "ours", "mean", "lookup"}
    assert doc["summary"]["mean"]["render_rmse"] > 0
    assert (out / "table.md").read_text().startswith("| | pretrained | ours | mean | lookup |")
    assert (out / "convergence.png").exists() and list(out.glob("grid_*.png"))
    assert main(args) == 2  # no overwrite without --force
