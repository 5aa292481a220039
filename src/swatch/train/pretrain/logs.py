"""A run's logs: ``train.csv`` and ``val.csv`` (truncated to the step a run resumes from) and
``loss_curve.png``."""

from __future__ import annotations

import csv
from pathlib import Path


def plot_curves(run: Path) -> None:
    """Loss-curve PNG from train.csv and val.csv (matplotlib, headless)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for name, col, axis in (("train.csv", "loss_ema", ax[0]), ("val.csv", "total", ax[0])):
        p = run / name
        if p.exists():
            rows = list(csv.DictReader(p.open()))
            if rows:
                axis.plot(
                    [int(r["step"]) for r in rows],
                    [float(r[col]) for r in rows],
                    label=f"{name[:-4]} {col}",
                )
    p = run / "val.csv"
    if p.exists():
        rows = list(csv.DictReader(p.open()))
        for key in ("rmse_normal", "rmse_diffuse", "rmse_roughness", "rmse_specular"):
            if rows and key in rows[0]:
                ax[1].plot([int(r["step"]) for r in rows], [float(r[key]) for r in rows], label=key)
    for a, t in zip(ax, ("loss", "validation RMSE"), strict=True):
        a.set_xlabel("step")
        a.set_title(t)
        if a.get_legend_handles_labels()[0]:  # a run without validation has nothing to label
            a.legend()
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(run / "loss_curve.png", dpi=90)
    plt.close(fig)


def append_csv(path: Path, row: dict) -> None:
    new = not path.exists()
    with path.open("a", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(row))
        if new:
            w.writeheader()
        w.writerow(row)


def truncate_csv(path: Path, step: int) -> None:
    """Drop rows logged after the checkpoint we resume from (they will be logged again)."""
    if not path.exists():
        return
    rows = list(csv.DictReader(path.open()))
    keep = [r for r in rows if int(r["step"]) <= step]
    if len(keep) == len(rows):
        return
    with path.open("w", newline="") as f:
        if keep:
            w = csv.DictWriter(f, fieldnames=list(keep[0]))
            w.writeheader()
            w.writerows(keep)
