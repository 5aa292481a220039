"""``swatch run``: the jobs of a job file, one progress line, then a summary table."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from swatch.cli.progress import progress_bar
from swatch.cli.root import app
from swatch.errors import SwatchError


@app.command("run")
def run_cmd(
    job_file: Annotated[
        Path,
        typer.Argument(help="Job file (.toml or .yaml): jobs of photos, exemplars and exports."),
    ],
    workers: Annotated[
        int,
        typer.Option(
            "-j",
            "--workers",
            help="Workers of the local dask cluster; 0 runs the jobs here, one after another.",
        ),
    ] = 1,
    cluster: Annotated[
        str | None,
        typer.Option(help="Address of a running dask scheduler (tcp://HOST:8786) to run on."),
    ] = None,
    threads: Annotated[
        bool,
        typer.Option(
            "--threads", help="Local workers are threads of this process (quicker to start)."
        ),
    ] = False,
) -> None:
    """Run the jobs of a job file on a dask cluster: one progress line, then a summary table.

    A job that fails is one line in the table and the others still run; the exit code is 1 when
    any job failed. The job file's keys are documented in docs/api.md (swatch.jobs).
    """
    from swatch.extras import installed
    from swatch.jobs import load_jobs, run_jobs

    jobs = load_jobs(job_file)  # every key checked before anything runs
    if workers < 0:
        raise SwatchError(f"--workers must be ≥ 0, got {workers}", fix="use --workers 1")
    if (workers or cluster) and not installed("distributed"):
        raise SwatchError(
            "a dask cluster needs the Python package 'distributed', which is not installed",
            fix="pip install 'swatch[jobs]', or pass --workers 0 to run the jobs here",
        )
    with progress_bar() as bar:
        task = bar.add_task("jobs", total=len(jobs), extra="")
        finished = []

        def on_done(result) -> None:
            finished.append(result)
            state = "done" if result.ok else "FAILED"
            bar.update(task, completed=len(finished), extra=f"{result.name} {state}")

        results = run_jobs(
            jobs, workers=workers, cluster=cluster, processes=not threads, on_done=on_done
        )
    _print_job_summary(results)
    failed = [r for r in results if not r.ok]
    if failed:
        typer.echo(f"{len(failed)} of {len(results)} jobs failed", err=True)
        raise typer.Exit(1)


def _print_job_summary(results) -> None:
    """A table on stdout: each job's status, time and outputs (or its one-line error)."""
    from rich.console import Console
    from rich.table import Table

    table = Table(title="swatch run")
    for column in ("job", "status", "time", "outputs / error"):
        table.add_column(column, overflow="fold")
    for r in results:
        what = "\n".join(r.outputs) if r.ok else (r.error or "")
        table.add_row(r.name, "ok" if r.ok else "failed", f"{r.seconds:.0f} s", what)
    Console(width=max(100, Console().width), soft_wrap=False).print(table)
