"""``swatch demo`` and ``swatch evaluate``: transfers scored against a known truth."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from swatch.choices import ExemplarSource, Lighting, Method
from swatch.cli.progress import progress_bar
from swatch.cli.root import app
from swatch.defaults import DEFAULT_ITERATIONS
from swatch.errors import SwatchError


@app.command()
def demo(
    output: Annotated[Path, typer.Option("-o", "--output", help="Output folder for the demo.")],
    iterations: Annotated[int, typer.Option(help="Fine-tuning steps.")] = DEFAULT_ITERATIONS,
    seed: Annotated[int, typer.Option(help="Seed of the scene and of fine-tuning.")] = 0,
    weights: Annotated[
        Path | None, typer.Option(help="Network weights; default: the shipped ambient prior.")
    ] = None,
    force: Annotated[bool, typer.Option(help="Replace an existing output folder.")] = False,
    method: Annotated[
        Method,
        typer.Option(
            case_sensitive=False,
            help="patch (default; compared with lookup and the mean material) or net (the "
            "paper's fine-tune, compared with the pre-trained network alone; minutes).",
        ),
    ] = Method.PATCH,
) -> None:
    """Bundled example end to end: a procedural wall, its photo, exemplars, and the transfer."""
    from swatch.demo import format_summary, run_demo
    from swatch.outputs import check_output_path

    check_output_path(output, force, what="folder")
    net = method == Method.NET
    with progress_bar() as bar:
        steps = bar.add_task("fine-tune", total=iterations if net else 0, extra="")
        tiles = bar.add_task("tiles" if net else "bands", total=None, extra="")

        def progress(done: int, total: int) -> None:
            bar.update(tiles, completed=done, total=total)

        summary = run_demo(
            output,
            iterations=iterations,
            seed=seed,
            weights=weights,
            force=force,
            on_step=lambda s, loss: bar.update(steps, completed=s, extra=f"loss {loss:.3f}"),
            on_tile=progress,
            method=method.value,
            on_progress=progress,
        )
    typer.echo(format_summary(summary))
    folders = "pretrained/, finetuned/" if net else f"lookup/, {method.value}/"
    typer.echo(f"wrote {output} (photo.png, exemplars/, truth/, {folders}, summary.json)")


@app.command()
def evaluate(
    materials: Annotated[
        list[Path],
        typer.Argument(help="Ground-truth material folders (any layout the loader reads)."),
    ],
    output: Annotated[Path, typer.Option("-o", "--output", help="Report folder.")],
    photo_size: Annotated[int, typer.Option(help="Long side of the simulated large photo.")] = 1024,
    lighting: Annotated[
        Lighting,
        typer.Option(
            case_sensitive=False,
            help="ambient (the training scene); unseen: mixed (area lights, sky, gradient), "
            "raking (a grazing warm lamp), overcast (a tilted sky alone) or soft (five soft "
            "coloured lamps, sky and a gradient).",
        ),
    ] = Lighting.AMBIENT,
    exemplars: Annotated[
        ExemplarSource,
        typer.Option(
            "--exemplar-source",
            "--exemplars",
            case_sensitive=False,
            help="gt (ground-truth crops) or capture (flash net on a simulated flash photo).",
        ),
    ] = ExemplarSource.GT,
    k: Annotated[int, typer.Option("-k", help="Exemplars per material.")] = 1,
    iterations: Annotated[
        int, typer.Option(help="Fine-tune steps of the fine-tuned conditions.")
    ] = DEFAULT_ITERATIONS,
    seeds: Annotated[
        str, typer.Option(help="Comma-separated seeds (crop positions, photo light, fine-tuning).")
    ] = "0",
    conditions: Annotated[
        str,
        typer.Option(
            help="Comma-separated subset of "
            + ",".join(
                ("pretrained", "random_init", "no_augment", "ours", "mean", "lookup", "patch")
            )
        ),
    ] = "patch,pretrained,random_init,no_augment,ours,mean,lookup",
    convergence: Annotated[
        str,
        typer.Option(
            help="Comma-separated fine-tune steps for the convergence curves of ours and "
            "random_init, recorded in the same fine-tune as their table row ('' to skip)."
        ),
    ] = "0,50,100,250,500,1000",
    weights: Annotated[
        Path | None, typer.Option(help="Ambient weights (default: shipped).")
    ] = None,
    flash_weights: Annotated[
        Path | None, typer.Option(help="Flash weights for --exemplars capture (default: shipped).")
    ] = None,
    jobs: Annotated[
        int,
        typer.Option(
            "-j",
            "--jobs",
            help="Worker processes (one thread each) for the materials × seeds; the report is "
            "the same, only wall times change.",
        ),
    ] = 1,
    force: Annotated[bool, typer.Option(help="Replace an existing report folder.")] = False,
) -> None:
    """The paper's Table 1 protocol: conditions × materials → metrics.json, table.md, plots.

    A killed run resumes: run the same command again (finished cases wait in .OUTPUT.cases/).
    """
    from swatch.eval.config import EvalConfig
    from swatch.eval.runner import evaluate as run_evaluate
    from swatch.outputs import check_output_path

    def ints(text: str, what: str) -> list[int]:
        try:
            return [int(x) for x in text.split(",") if x.strip()]
        except ValueError:
            raise SwatchError(f"{what} must be comma-separated integers, got {text!r}") from None

    steps = ints(convergence, "--convergence")
    cfg = EvalConfig(
        photo_size=photo_size,
        lighting=lighting.value,
        exemplar_source=exemplars.value,
        k=k,
        iterations=iterations,
        seeds=ints(seeds, "--seeds"),
        conditions=[c.strip() for c in conditions.split(",") if c.strip()],
        convergence=bool(steps),
        convergence_steps=steps or [0],
        weights=None if weights is None else str(weights),
        flash_weights=None if flash_weights is None else str(flash_weights),
        jobs=jobs,
    )
    check_output_path(output, force, what="folder")
    if steps:  # fail now, not after hours of fine-tuning
        from swatch.extras import require

        require("matplotlib", "eval", "--convergence's plot")
    doc = run_evaluate(materials, output, cfg, force=force, log=lambda m: typer.echo(m, err=True))
    typer.echo((output / "table.md").read_text())
    typer.echo(f"wrote {output} in {doc['seconds']:.0f} s")
