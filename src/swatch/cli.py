"""The ``swatch`` command line (DESIGN §7).

Every command keeps its body small and calls into the library. ``main`` turns any
:class:`SwatchError` into one line on stderr and a non-zero exit — never a traceback.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from swatch.errors import SwatchError

app = typer.Typer(
    name="swatch",
    help="Exemplar-guided SVBRDF capture and design of large planar surfaces.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

EXIT_USER_ERROR = 2
EXIT_INTERRUPTED = 130


def _parse_vec3(text: str, what: str) -> tuple[float, float, float]:
    try:
        parts = tuple(float(p) for p in text.split(","))
    except ValueError:
        parts = ()
    if len(parts) != 3:
        raise SwatchError(f"{what} must be three comma-separated numbers like 0,0,2.2, got {text!r}")
    return parts  # type: ignore[return-value]


@app.command()
def render(
    material: Annotated[Path, typer.Argument(help="Material folder (any layout `swatch info` reads).")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Output PNG (sRGB).")],
    scene: Annotated[str, typer.Option(help="ambient (the transfer net's input scene) or flash.")] = "ambient",
    light: Annotated[str | None, typer.Option(help="Point light position X,Y,Z (overrides the scene's random light).")] = None,
    seed: Annotated[int, typer.Option(help="Seed of the scene's random light, noise and exposure.")] = 0,
    size: Annotated[int | None, typer.Option(help="Resample the material to this many pixels on its long side.")] = None,
    force: Annotated[bool, typer.Option(help="Overwrite an existing output.")] = False,
) -> None:
    """Render a material under the light the networks see."""
    import torch

    from swatch.images import linear_to_srgb, save_image
    from swatch.materials import load_material
    from swatch.render import PointLight, render_flash_input, render_input
    from swatch.render.scenes import INPUT_LIGHT_INTENSITY

    if scene not in ("ambient", "flash"):
        raise SwatchError(f"unknown --scene {scene!r} — use ambient or flash")
    svbrdf = load_material(material, size=size)
    generator = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        if light is not None:
            pos = torch.tensor(_parse_vec3(light, "--light")).view(1, 1, 3)
            point = PointLight(pos, torch.full((1, 1, 1), INPUT_LIGHT_INTENSITY))
            boost = scene == "ambient"
            image = render_input(svbrdf, generator, light=point, augment=False) if boost else None
            if image is None:
                image = render_flash_input(svbrdf, generator, augment=False)
        elif scene == "ambient":
            image = render_input(svbrdf, generator)
        else:
            image = render_flash_input(svbrdf, generator)
    save_image(linear_to_srgb(image[0]), output, force=force)
    typer.echo(f"wrote {output} ({svbrdf.width}x{svbrdf.height}, scene {scene}, seed {seed})")


@app.command()
def pretrain(
    config: Annotated[Path, typer.Argument(help="YAML file of a PretrainConfig (see configs/).")],
    resume: Annotated[bool, typer.Option(help="Continue from the run folder's last checkpoint.")] = False,
    max_steps: Annotated[int | None, typer.Option(help="Stop (with a checkpoint) after this many steps in this call.")] = None,
    no_progress: Annotated[bool, typer.Option("--no-progress", help="Log lines instead of a progress bar.")] = False,
) -> None:
    """Pre-train the ambient (transfer) or flash (capture) prior; works under torchrun."""
    from swatch.train.pretrain import PretrainConfig
    from swatch.train.pretrain import pretrain as run_pretrain

    cfg = PretrainConfig.from_yaml(config)
    run = run_pretrain(cfg, resume=resume, progress=not no_progress, max_steps=max_steps)
    typer.echo(f"run folder: {run}")


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the app, mapping user errors to one line and exit code 2."""
    try:
        app(args=argv, standalone_mode=False)
    except SwatchError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USER_ERROR
    except KeyboardInterrupt:
        print("interrupted: no output was written", file=sys.stderr)
        return EXIT_INTERRUPTED
    except typer.Exit as e:
        return e.exit_code
    except Exception as e:  # click usage errors arrive here with standalone_mode=False
        import click

        if isinstance(e, click.exceptions.ClickException):
            e.show()
            return e.exit_code
        if isinstance(e, click.exceptions.Abort):
            print("interrupted: no output was written", file=sys.stderr)
            return EXIT_INTERRUPTED
        raise
    return 0


if __name__ == "__main__":
    sys.exit(main())
