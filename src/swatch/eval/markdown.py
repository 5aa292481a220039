"""The Markdown pages of a report: ``table.md`` (laid out like the paper's Table 1),
``convergence.md`` and ``prior_vs_random.md``."""

from __future__ import annotations

from swatch.eval.curves import CURVE_KEYS, curves_by_init, mean_curve
from swatch.eval.metrics import MAP_KEYS

ROW_KEYS = (*MAP_KEYS, "render_rmse", "render_ssim", "seam_ratio", "seconds")
ROW_NAMES = {
    "normal": "Normals",
    "diffuse": "Diffuse",
    "roughness": "Roughness",
    "specular": "Specular",
    "render_rmse": "Renderings",
    "render_ssim": "Render SSIM ↑",
    "seam_ratio": "Seam ratio (≤ 1.1)",
    "seconds": "Wall time (s)",
}


def curve_table(
    curves: dict[str, dict[str, list[dict]]],
    inits: tuple[str, ...] = ("prior", "random"),
    keys: tuple[str, ...] = CURVE_KEYS,
) -> str:
    """Markdown: one row per recorded step, one column per metric × init (mean over materials);
    the better init of each pair in bold."""
    curves = curves_by_init(curves)
    inits = tuple(i for i in inits if any(i in c for c in curves.values()))
    if not inits:
        return "_no convergence curves_"
    means = {(k, i): mean_curve(curves, i, k) for k in keys for i in inits}
    steps = sorted({st for m in means.values() for st in m})
    cols = [(k, i) for k in keys for i in inits]
    lines = [
        "| steps | " + " | ".join(f"{ROW_NAMES.get(k, k)} ({i})" for k, i in cols) + " |",
        "|---|" + "---|" * len(cols),
    ]
    for st in steps:
        cells = []
        for k, i in cols:
            v = means[(k, i)].get(st)
            others = [means[(k, j)].get(st) for j in inits]
            # Compared as printed, so a tie on screen is bold on both sides.
            best = len(inits) > 1 and None not in others and round(v, 4) == round(min(others), 4)
            cells.append("" if v is None else (f"**{v:.4f}**" if best else f"{v:.4f}"))
        lines.append(f"| {st} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def prior_vs_random_markdown(doc: dict, with_curves: bool = True) -> str:
    """The value of the prior: RMSE of ``ours`` (prior init) and ``random_init`` at every
    recorded step (mean over materials; left out without ``with_curves``) and per material at
    ``iterations``."""
    iterations = doc["config"]["iterations"]
    curves = curves_by_init(doc.get("convergence", {}))
    both = {n: c for n, c in curves.items() if "prior" in c and "random" in c}
    parts = ["# Prior vs random initialisation", ""]
    if both and with_curves:
        parts += [
            f"RMSE after N fine-tune steps, mean over {len(both)} material(s):",
            "",
            curve_table(both),
            "",
        ]
    rows = {n: r for n, r in doc["per_material"].items() if "ours" in r and "random_init" in r}
    parts += [f"Per material after {iterations} steps (prior / random):", ""]
    head = " | ".join(f"{ROW_NAMES.get(k, k)}" for k in CURVE_KEYS)
    parts += [f"| material | {head} |", "|---|" + "---|" * len(CURVE_KEYS)]
    for name, r in rows.items():
        cells = []
        for k in CURVE_KEYS:
            a, b = r["ours"][k], r["random_init"][k]
            cells.append(f"**{a:.4f}** / {b:.4f}" if a <= b else f"{a:.4f} / **{b:.4f}**")
        parts.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(parts) + "\n"


def markdown_table(summary: dict[str, dict[str, float]], conditions: list[str]) -> str:
    head = "| | " + " | ".join(conditions) + " |"
    lines = [head, "|---|" + "---|" * len(conditions)]
    for k in ROW_KEYS:
        vals = [summary.get(c, {}).get(k) for c in conditions]
        if all(v is None for v in vals):
            continue
        best = None
        numeric = [v for v in vals if v is not None]
        if k in MAP_KEYS or k == "render_rmse":
            best = min(numeric)
        elif k == "render_ssim":
            best = max(numeric)
        cells = []
        for v in vals:
            if v is None:
                cells.append("")
            else:
                s = f"{v:.1f}" if k == "seconds" else f"{v:.4f}"
                cells.append(f"**{s}**" if best is not None and v == best else s)
        lines.append(f"| {ROW_NAMES[k]} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
