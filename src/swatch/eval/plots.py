"""The images of a report: one error grid per case and ``convergence.png``."""

from __future__ import annotations

from pathlib import Path

import torch

from swatch.eval.curves import CURVE_KEYS, curves_by_init, mean_curve
from swatch.eval.protocol import Case


def write_error_grid(case: Case, preds: dict, path: Path) -> None:
    """GT and each condition (render under the first novel light) with |error| heat-maps."""
    from swatch.eval.metrics import novel_renders
    from swatch.outputs import write_image

    gt = novel_renders(case.gt, 256)[0]
    tiles = [torch.cat([gt, torch.zeros_like(gt)], 1)]
    for pred in preds.values():
        r = novel_renders(pred, 256)[0]
        err = (r - gt).abs().mean(0, keepdim=True).clamp(0, 0.25) * 4
        heat = torch.cat([err, 1 - (2 * err - 1).abs(), 1 - err], 0)  # red = large error
        tiles.append(torch.cat([r, heat], 1))
    write_image(torch.cat(tiles, 2), path, force=True)


def plot_convergence(curves: dict[str, dict[str, list[dict]]], path: Path) -> None:
    """RMSE vs fine-tune steps (log x), mean over materials: one line per map (left) and the
    re-render (right); solid for the prior init, dashed for the random init."""
    from swatch.extras import require

    matplotlib = require("matplotlib", "eval", "The evaluation's plots")
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curves = curves_by_init(curves)
    inits = [i for i in ("prior", "random") if any(i in c for c in curves.values())]
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    colours = dict(zip(CURVE_KEYS, plt.rcParams["axes.prop_cycle"].by_key()["color"], strict=False))
    steps: set[int] = set()
    for init in inits:
        for k in CURVE_KEYS:
            means = mean_curve(curves, init, k)
            if not means:
                continue
            steps |= set(means)
            (ax[0] if k != "render_rmse" else ax[1]).plot(
                list(means),
                list(means.values()),
                marker="o",
                linestyle="-" if init == "prior" else "--",
                color=colours.get(k),
                label=f"{k} ({init} init)",
            )
    positive = [s for s in steps if s > 0]
    for a, title in zip(ax, ("map RMSE", "re-rendering RMSE"), strict=True):
        # Log x beyond the first positive step, linear below it, so step 0 is drawn at 0.
        a.set_xscale("symlog", linthresh=min(positive) if positive else 1)
        a.set_xticks(sorted(steps), [str(s) for s in sorted(steps)])
        a.set_xlabel("fine-tune steps (log scale; 0 at the origin)")
        a.set_title(f"{title}, mean over {len(curves)} material(s)")
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
