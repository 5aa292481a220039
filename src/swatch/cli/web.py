"""``swatch app``: serve the local web app until Ctrl-C."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from swatch.cli.root import app
from swatch.errors import SwatchError


@app.command("app")
def serve_app(
    work: Annotated[
        Path | None,
        typer.Option(
            help="Work folder for the workspaces' uploads, runs and exports (default: a new "
            "temporary folder); the app reads and writes nothing outside it."
        ),
    ] = None,
    port: Annotated[int, typer.Option(help="Port on 127.0.0.1 (0: any free port).")] = 0,
    max_upload_mb: Annotated[
        float, typer.Option(help="Largest file the page may upload, in MiB.")
    ] = 512.0,
    open_browser: Annotated[
        bool, typer.Option("--open/--no-open", help="Open the page in the default browser.")
    ] = True,
) -> None:
    """A local web app: drop a photo and exemplars, paint regions, run, relight, export.

    Serves on 127.0.0.1 only, until Ctrl-C. Each browser tab is a workspace of its own.
    """
    import tempfile
    import time

    from swatch.app.server import serve

    if max_upload_mb <= 0:
        raise SwatchError(f"--max-upload-mb must be positive, got {max_upload_mb}")
    folder = work if work is not None else Path(tempfile.mkdtemp(prefix="swatch-app-"))
    try:
        server = serve(folder, port=port, max_upload_mb=max_upload_mb)
    except OSError as e:
        raise SwatchError(
            f"cannot serve on port {port}: {e.strerror}", fix="pick another --port"
        ) from None
    typer.echo(f"swatch app on {server.url} (work folder {folder}); Ctrl-C stops it")
    if open_browser:
        import webbrowser

        webbrowser.open(server.url)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        typer.echo("stopping: cancelling running jobs", err=True)
    finally:
        server.shutdown_jobs()
        server.shutdown()
