"""``swatch synth`` and ``swatch pretrain``: the procedural data and the pre-training."""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Annotated

import typer

from swatch.choices import Family
from swatch.cli.progress import progress_bar
from swatch.cli.root import app
from swatch.errors import SwatchError


@app.command()
def synth(
    output: Annotated[
        Path, typer.Option("-o", "--output", help="Output folder (one sub-folder per material).")
    ],
    count: Annotated[int, typer.Option(help="Number of materials.")] = 16,
    size: Annotated[
        int, typer.Option(help="Long side of each material in pixels (they are square).")
    ] = 512,
    seed: Annotated[int, typer.Option(help="Seed of the first material (then seed+1, ...).")] = 0,
    family: Annotated[
        Family | None,
        typer.Option(
            case_sensitive=False, help="Only this family (default: a weighted draw per seed)."
        ),
    ] = None,
    tileable: Annotated[bool, typer.Option(help="Make the maps tile seamlessly.")] = False,
    force: Annotated[bool, typer.Option(help="Overwrite an existing output folder.")] = False,
) -> None:
    """Write procedural materials (the pre-training data) and a contact sheet to judge them."""
    import torch

    from swatch.materials import save_material
    from swatch.outputs import staged_folder
    from swatch.synth.procedural import FAMILIES, generate, sample_family
    from swatch.synth.stats import contact_sheet, save_png

    if count < 1 or size < 8:
        raise SwatchError(f"--count must be >= 1 and --size >= 8, got {count} and {size}")
    if family is not None and family not in FAMILIES:
        raise SwatchError(f"unknown --family {family!r} — use one of: {', '.join(FAMILIES)}")
    family = None if family is None else family.value  # plain text in the YAML provenance
    with staged_folder(output, force) as tmp:
        tmp.mkdir()
        thumbs = []
        for i in range(count):
            s = seed + i
            m = generate(s, size, family=family, tileable=tileable)
            fam = family or sample_family(s)
            prov = {"command": "swatch synth", "family": fam, "seed": s, "size": size}
            meta = {"provenance": {**prov, "tileable": tileable}}
            save_material(m, tmp / f"{i:04d}_{fam}_s{s}", force=False, bits=8, metadata=meta)
            thumbs.append(m.resize(128, 128) if size > 128 else m)
        with torch.no_grad():
            save_png(contact_sheet(thumbs, thumb=128, seed=seed), tmp / "contact_sheet.png")
    typer.echo(f"wrote {count} materials and contact_sheet.png to {output}")


@app.command()
def pretrain(
    config: Annotated[Path, typer.Argument(help="YAML file of a PretrainConfig (see configs/).")],
    resume: Annotated[
        bool, typer.Option(help="Continue from the run folder's last checkpoint.")
    ] = False,
    max_steps: Annotated[
        int | None,
        typer.Option(help="Stop (with a checkpoint) after this many steps in this call."),
    ] = None,
    max_minutes: Annotated[
        float | None,
        typer.Option(help="Stop (with a checkpoint) after this many minutes of training."),
    ] = None,
    no_progress: Annotated[
        bool, typer.Option("--no-progress", help="Log lines instead of a progress bar.")
    ] = False,
) -> None:
    """Pre-train the ambient (transfer) or flash (capture) prior; works under torchrun."""
    from swatch.train.pretrain.config import PretrainConfig
    from swatch.train.pretrain.loop import pretrain as run_pretrain

    cfg = PretrainConfig.from_yaml(config)
    if max_minutes is not None and not (math.isfinite(max_minutes) and max_minutes > 0):
        raise SwatchError(
            f"--max-minutes must be a positive number, got {max_minutes}",
            fix="leave it out to train to the config's step count",
        )
    kwargs = {
        "resume": resume,
        "max_steps": max_steps,
        "max_seconds": None if max_minutes is None else 60 * max_minutes,
    }
    # A live bar needs a terminal; in a log, the loop's own plain lines show life.
    if no_progress or not sys.stderr.isatty():
        result = run_pretrain(cfg, **kwargs)
    else:
        with progress_bar() as bar:
            task = bar.add_task(f"pretrain {cfg.scene}", total=cfg.steps, extra="")

            def on_step(done: int, total: int, loss: float, rate: float) -> None:
                bar.update(task, completed=done, extra=f"loss {loss:.4f}, {rate:.2f} step/s")

            result = run_pretrain(cfg, on_step=on_step, **kwargs)
    typer.echo(f"run folder: {result.run} (step {result.step})")
