"""The ``swatch`` command line (docs/design.md §8).

Every command keeps its body small and calls into the library. ``main`` turns any
:class:`SwatchError` into one line on stderr and a non-zero exit — never a traceback; a
:class:`ParameterError` names a Python parameter, which that line names by its flag.
"""

from __future__ import annotations

import math
import re
import sys
from pathlib import Path
from typing import Annotated

import typer

from swatch.defaults import DEFAULT_ITERATIONS
from swatch.errors import ParameterError, SwatchError

app = typer.Typer(
    name="swatch",
    help="Exemplar-guided SVBRDF capture and design of large planar surfaces.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)


def _print_version(value: bool) -> None:
    if value:
        from swatch import __version__

        typer.echo(f"swatch {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool,
        typer.Option(
            "--version",
            callback=_print_version,
            is_eager=True,
            help="Print the version and exit.",
        ),
    ] = False,
) -> None:
    """Exemplar-guided SVBRDF capture and design of large planar surfaces."""


EXIT_USER_ERROR = 2
EXIT_INTERRUPTED = 130
# The arguments of the running main() call, for the provenance in material.json.
_INVOCATION: list[str] = []


def _parse_vec3(text: str, what: str) -> tuple[float, float, float]:
    try:
        parts = tuple(float(p) for p in text.split(","))
    except ValueError:
        parts = ()
    if len(parts) != 3:
        raise SwatchError(
            f"{what} must be three comma-separated numbers like 0,0,2.2, got {text!r}"
        )
    return parts  # type: ignore[return-value]


@app.command()
def render(
    material: Annotated[
        Path, typer.Argument(help="Material folder (any layout `swatch info` reads).")
    ],
    output: Annotated[Path, typer.Option("-o", "--output", help="Output PNG (sRGB).")],
    scene: Annotated[
        str, typer.Option(help="ambient (the transfer net's input scene) or flash.")
    ] = "ambient",
    light: Annotated[
        str | None,
        typer.Option(help="Point light position X,Y,Z (overrides the scene's random light)."),
    ] = None,
    seed: Annotated[
        int, typer.Option(help="Seed of the scene's random light, noise and exposure.")
    ] = 0,
    size: Annotated[
        int | None, typer.Option(help="Resample the material to this many pixels on its long side.")
    ] = None,
    force: Annotated[bool, typer.Option(help="Overwrite an existing output.")] = False,
) -> None:
    """Render a material under the light the networks see."""
    import torch

    from swatch.color import linear_to_srgb
    from swatch.materials import load_material
    from swatch.outputs import write_image
    from swatch.render import PointLight, render_flash_input, render_input, render_point_light
    from swatch.render.scenes import INPUT_LIGHT_INTENSITY, SKY_DOME_FACTOR, sensor

    if scene not in ("ambient", "flash"):
        raise SwatchError(f"unknown --scene {scene!r} — use ambient or flash")
    svbrdf = load_material(material, size=size)
    generator = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        if light is not None:
            pos = torch.tensor(_parse_vec3(light, "--light")).view(1, 1, 3)
            point = PointLight(pos, torch.full((1, 1, 1), INPUT_LIGHT_INTENSITY))
            # The ambient scene adds the sky-dome term ρd + 0.15·ρs; a flash scene has none.
            boost = SKY_DOME_FACTOR if scene == "ambient" else 0.0
            image = sensor(render_point_light(svbrdf, point, diffuse_boost=boost)[:, 0], generator)
        elif scene == "ambient":
            image = render_input(svbrdf, generator)
        else:
            image = render_flash_input(svbrdf, generator)
    write_image(linear_to_srgb(image[0]), output, force=force)
    typer.echo(f"wrote {output} ({svbrdf.width}x{svbrdf.height}, scene {scene}, seed {seed})")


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
    from swatch.train.pretrain import PretrainConfig
    from swatch.train.pretrain import pretrain as run_pretrain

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
        with _progress() as bar:
            task = bar.add_task(f"pretrain {cfg.scene}", total=cfg.steps, extra="")

            def on_step(done: int, total: int, loss: float, rate: float) -> None:
                bar.update(task, completed=done, extra=f"loss {loss:.4f}, {rate:.2f} step/s")

            result = run_pretrain(cfg, on_step=on_step, **kwargs)
    typer.echo(f"run folder: {result.run} (step {result.step})")


@app.command()
def synth(
    output: Annotated[
        Path, typer.Option("-o", "--output", help="Output folder (one sub-folder per material).")
    ],
    count: Annotated[int, typer.Option(help="Number of materials.")] = 16,
    size: Annotated[int, typer.Option(help="Side of each material in pixels.")] = 512,
    seed: Annotated[int, typer.Option(help="Seed of the first material (then seed+1, ...).")] = 0,
    family: Annotated[
        str | None, typer.Option(help="Only this family (default: a weighted draw per seed).")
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


_NORMAL_CONVENTION_HELP = (
    "Normal maps' green channel: auto (file name or document, else measured from the map), "
    "gl (OpenGL, +Y up) or dx (DirectX, +Y down)."
)


def _normal_convention(value: str) -> str:
    if value.lower() not in ("auto", "gl", "dx"):
        raise SwatchError(
            f"--normal-convention must be auto, gl or dx, got {value!r}",
            fix="use --normal-convention gl for OpenGL maps or dx for DirectX ones",
        )
    return value.lower()


@app.command()
def info(
    material: Annotated[
        Path, typer.Argument(help="Material folder (any layout) or Deschaintre strip image.")
    ],
    size: Annotated[
        int | None,
        typer.Option(help="Resample to this many pixels on the long side while checking (faster)."),
    ] = None,
    normal_convention: Annotated[
        str, typer.Option(help=_NORMAL_CONVENTION_HELP, metavar="auto|gl|dx")
    ] = "auto",
) -> None:
    """Show which file became which map: sizes, bit depths, colour spaces, normal convention.

    Reads material folders, .glb/.gltf, .mtlx, .usd/.usda/.usdc/.usdz, .zip archives of any of
    them, `swatch export` folders and Deschaintre strips.
    """
    import logging

    from swatch.materials import load_exemplars_with_report

    # The report lists every warning; keep the loader's log records from printing them twice.
    quiet = logging.NullHandler()
    log = logging.getLogger("swatch")
    log.addHandler(quiet)
    try:
        _, report = load_exemplars_with_report(
            material, size=size, normal_convention=_normal_convention(normal_convention)
        )
    finally:
        log.removeHandler(quiet)
    typer.echo(report.format())
    if any("normal_convention=" in w for w in report.warnings):
        typer.echo("hint: pass --normal-convention gl or dx to override the normal convention")


@app.command("export")
def export_cmd(
    material: Annotated[
        Path, typer.Argument(help="Material folder (any layout `swatch info` reads).")
    ],
    fmt: Annotated[
        str, typer.Option("--format", "-f", help="gltf, mtlx, usd, unreal, unity or blender.")
    ],
    output: Annotated[
        Path, typer.Option("-o", "--output", help="Output folder (gltf: a .glb file or a folder).")
    ],
    normal: Annotated[
        str | None,
        typer.Option(
            help="Normal map convention gl or dx (default: the target's own; glTF is always gl)."
        ),
    ] = None,
    size: Annotated[
        int | None, typer.Option(help="Resample to this many pixels on the long side.")
    ] = None,
    texture_format: Annotated[
        str,
        typer.Option(
            "--texture-format",
            "--image-format",
            help="Texture files: png, jpg or exr (glTF: png or jpg).",
        ),
    ] = "png",
    bits: Annotated[
        int | None, typer.Option(help="Bits per channel: 8 or 16 (PNG), 8 (JPEG), 16 or 32 (EXR).")
    ] = None,
    tileable: Annotated[
        bool,
        typer.Option(
            "--tileable", help="Make the material seamless for use as a repeating texture."
        ),
    ] = False,
    height: Annotated[
        bool, typer.Option("--height/--no-height", help="Derive a height map from the normals.")
    ] = True,
    ao: Annotated[
        bool, typer.Option("--ao", help="Derive ambient occlusion from the height.")
    ] = False,
    name: Annotated[
        str | None,
        typer.Option(help="Material name in files and nodes (default: the folder name)."),
    ] = None,
    force: Annotated[bool, typer.Option(help="Replace an existing output.")] = False,
) -> None:
    """Export a material as glTF (.glb), MaterialX, USD, or an Unreal/Unity/Blender texture set."""
    from swatch.export import check_export_options, export_material
    from swatch.export.prepare import safe_name
    from swatch.materials import load_material

    label = safe_name(name or material.resolve().name)
    check_export_options(
        fmt,
        output,
        name=label,
        normal=normal,
        texture_format=texture_format,
        bits=bits,
        force=force,
    )  # fail on bad options before reading the material
    svbrdf = load_material(material, size=size)
    out = export_material(
        svbrdf,
        output,
        fmt,
        name=label,
        normal=normal,
        texture_format=texture_format,
        bits=bits,
        tileable=tileable,
        height=height,
        ao=ao,
        force=force,
    )
    typer.echo(
        f"wrote {out} ({fmt}, {svbrdf.width}x{svbrdf.height}{', tileable' if tileable else ''})"
    )


@app.command()
def view(
    material: Annotated[
        Path, typer.Argument(help="Material folder (any layout `swatch info` reads).")
    ],
    output: Annotated[
        Path | None,
        typer.Option("-o", "--output", help="Output page (default: MATERIAL/viewer.html)."),
    ] = None,
    size: Annotated[int, typer.Option(help="Longest side of the textures in the page.")] = 1024,
    exposure: Annotated[float, typer.Option(help="Initial exposure in EV.")] = 0.0,
    open_browser: Annotated[
        bool, typer.Option("--open/--no-open", help="Open the page in the default browser.")
    ] = True,
    force: Annotated[bool, typer.Option(help="Overwrite an existing page.")] = False,
) -> None:
    """Write a self-contained relightable WebGL viewer (viewer.html) and open it."""
    from swatch.export.viewer import read_overlays, write_viewer
    from swatch.materials import load_material

    svbrdf = load_material(material, size=size)
    target = output if output is not None else material / "viewer.html"
    write_viewer(
        svbrdf,
        target,
        force=force,
        name=material.resolve().name,
        max_size=size,
        exposure=exposure,
        overlays=read_overlays(material),
    )
    typer.echo(f"wrote {target} ({svbrdf.width}x{svbrdf.height})")
    if open_browser:
        import webbrowser

        webbrowser.open(target.resolve().as_uri())


@app.command()
def preview(
    material: Annotated[
        Path, typer.Argument(help="Material folder (any layout `swatch info` reads).")
    ],
    output: Annotated[Path, typer.Option("-o", "--output", help="Animation file: .gif or .mp4.")],
    sheet: Annotated[
        Path | None, typer.Option(help="Contact sheet PNG (default: OUTPUT with _sheet.png).")
    ] = None,
    no_sheet: Annotated[bool, typer.Option("--no-sheet", help="Skip the contact sheet.")] = False,
    size: Annotated[int, typer.Option(help="Longest side of the frames in pixels.")] = 256,
    frames: Annotated[int, typer.Option(help="Frames per orbit of the light.")] = 48,
    fps: Annotated[int, typer.Option(help="Frames per second.")] = 24,
    exposure: Annotated[float, typer.Option(help="Exposure in EV.")] = 0.0,
    force: Annotated[bool, typer.Option(help="Overwrite existing outputs.")] = False,
) -> None:
    """Render an orbiting-light animation and a still contact sheet of a material."""
    from swatch.export.previews import write_animation, write_contact_sheet
    from swatch.materials import load_material
    from swatch.outputs import check_output_path

    sheet_path = None if no_sheet else (sheet or output.with_name(f"{output.stem}_sheet.png"))
    check_output_path(output, force)  # fail before rendering anything
    if sheet_path is not None:
        check_output_path(sheet_path, force)
    svbrdf = load_material(material, size=size)
    write_animation(svbrdf, output, frames=frames, fps=fps, exposure=exposure, force=force)
    typer.echo(f"wrote {output} ({frames} frames, {svbrdf.width}x{svbrdf.height})")
    if sheet_path is not None:
        write_contact_sheet(svbrdf, sheet_path, force=force, exposure=exposure)
        typer.echo(f"wrote {sheet_path}")


class _PlainProgress:
    """Progress as plain lines on stderr, for logs and CI where a live bar would print nothing.

    Same ``add_task``/``update`` calls as :class:`rich.progress.Progress`; prints at most one line
    every ``every_s`` seconds per task, plus the line that completes it.
    """

    def __init__(self, every_s: float = 5.0) -> None:
        self.every_s = every_s
        self._tasks: dict[int, dict] = {}

    def __enter__(self) -> _PlainProgress:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def add_task(self, description: str, total: float | None = None, **fields) -> int:
        import time

        task_id = len(self._tasks)
        self._tasks[task_id] = {
            "description": description,
            "total": total,
            "completed": 0,
            "fields": fields,
            "start": time.monotonic(),
            "printed": float("-inf"),
            "finished": False,
        }
        return task_id

    def update(self, task_id: int, completed: float | None = None, total=None, **fields) -> None:
        import time

        t = self._tasks[task_id]
        if total is not None:
            t["total"] = total
        if completed is not None:
            t["completed"] = completed
        t["fields"].update(fields)
        now = time.monotonic()
        # The rate is taken from the first update on: a task may wait for another to finish
        # (tiles after the fine-tune) before its first step.
        t.setdefault("first", (now, t["completed"]))
        done = bool(t["total"]) and t["completed"] >= t["total"]
        if t["finished"] or (not done and now - t["printed"] < self.every_s):
            return
        t["printed"], t["finished"] = now, done
        elapsed = now - t["start"]
        line = f"{t['description']}: {t['completed']:.0f}"
        if t["total"]:
            line += f"/{t['total']:.0f}"
        extra = t["fields"].get("extra")
        if extra:
            line += f", {extra}"
        line += f", {_duration(elapsed)} elapsed"
        first_time, first_done = t["first"]
        if t["total"] and first_done < t["completed"] < t["total"]:
            rate = (t["completed"] - first_done) / max(now - first_time, 1e-9)
            line += f", ETA {_duration((t['total'] - t['completed']) / rate)}"
        print(line, file=sys.stderr, flush=True)


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    return f"{seconds // 60}m{seconds % 60:02d}s" if seconds >= 60 else f"{seconds}s"


def _progress():
    """A rich progress bar on stderr when it is a terminal, else plain progress lines."""
    if not sys.stderr.isatty():
        return _PlainProgress()
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[extra]}"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=Console(stderr=True),
        transient=False,
    )


@app.command()
def transfer(
    photo: Annotated[
        Path, typer.Argument(help="Photo of the large surface (PNG/JPEG/TIFF/EXR, any size).")
    ],
    exemplar: Annotated[
        list[Path],
        typer.Option(
            "-e",
            "--exemplar",
            help="Exemplar material folder or Deschaintre strip PNG (repeatable).",
        ),
    ],
    output: Annotated[Path, typer.Option("-o", "--output", help="Output material folder.")],
    iterations: Annotated[
        int, typer.Option(help="Fine-tuning steps (default from the measured convergence curve).")
    ] = DEFAULT_ITERATIONS,
    seed: Annotated[
        int,
        typer.Option(help="Seed of fine-tuning (same seed, same weights) or of --method patch."),
    ] = 0,
    tile: Annotated[int, typer.Option(help="Tile size in pixels (multiple of 256).")] = 512,
    overlap: Annotated[int, typer.Option(help="Tile overlap in pixels.")] = 256,
    tile_batch: Annotated[int, typer.Option(help="Tiles per forward pass.")] = 1,
    device: Annotated[str, typer.Option(help="cpu or cuda.")] = "cpu",
    no_finetune: Annotated[
        bool,
        typer.Option("--no-finetune", help="Use the network as loaded (pre-trained or --weights)."),
    ] = False,
    no_augment: Annotated[
        bool, typer.Option("--no-augment", help="Ablation: plain exemplar crops, no mixing.")
    ] = False,
    keep_pretrained_normals: Annotated[
        str,
        typer.Option(
            "--keep-pretrained-normals",
            help="Take normals from the pre-trained net: auto (when every exemplar has flat "
            "normals), on, or off.",
        ),
    ] = "auto",
    normal_convention: Annotated[
        str,
        typer.Option(
            help="Exemplars' " + _NORMAL_CONVENTION_HELP[0].lower() + _NORMAL_CONVENTION_HELP[1:],
            metavar="auto|gl|dx",
        ),
    ] = "auto",
    exemplar_scale: Annotated[
        float,
        typer.Option(
            help="Known photo/exemplar pixel-scale ratio; centres the random scale range."
        ),
    ] = 1.0,
    crop_size: Annotated[
        int,
        typer.Option(
            help="Fine-tune crop in pixels (multiple of 256). 512 fits exemplars of 512 px and "
            "more: better maps per step at ≈ 3.3× the time per step (weights/MODEL_CARD.md)."
        ),
    ] = 256,
    exposure: Annotated[
        str, typer.Option(help="auto (match the exemplars), none, or a number of EV.")
    ] = "auto",
    init: Annotated[
        str, typer.Option(help="prior (shipped pre-trained net) or random (ablation).")
    ] = "prior",
    method: Annotated[
        str,
        typer.Option(
            help="net (guided fine-tuning), lookup (instant nearest-colour preview) or patch "
            "(patch-based image analogy, no network; seconds to a minute per megapixel)."
        ),
    ] = "net",
    weights: Annotated[
        Path | None,
        typer.Option(help="Network weights (.safetensors); default: the shipped ambient prior."),
    ] = None,
    save_finetuned: Annotated[
        Path | None,
        typer.Option(
            help="Also save the fine-tuned weights here, to reuse with --weights W --no-finetune."
        ),
    ] = None,
    gamma: Annotated[
        float | None,
        typer.Option(
            help="Decode the photo with x^gamma instead of sRGB (2.2 reproduces the paper)."
        ),
    ] = None,
    bits: Annotated[int, typer.Option(help="Bits per channel of the written maps: 8 or 16.")] = 8,
    regions: Annotated[
        Path | None,
        typer.Option(
            help="Which exemplar goes where: an image with exemplar k's region in palette "
            "colour k (1 red, 2 green, 3 blue, 4 yellow, … as in assignment.png) and black "
            "where swatch decides; soft edges blend."
        ),
    ] = None,
    mask: Annotated[
        list[Path] | None,
        typer.Option(
            "--mask",
            help="Grayscale mask of one exemplar (white: that exemplar); repeat once per -e, "
            "in the same order.",
        ),
    ] = None,
    force: Annotated[
        bool, typer.Option(help="Replace an existing output folder / weights file.")
    ] = False,
) -> None:
    """Transfer exemplar reflectance onto a photo of a large surface: writes a material folder."""
    import json
    import shlex
    import time

    from swatch.materials import save_material
    from swatch.methods.patch import PatchConfig
    from swatch.net.weights import save_weights
    from swatch.outputs import check_output_path, staged_folder
    from swatch.pipeline import run_transfer
    from swatch.regions import write_region_outputs
    from swatch.report import write_previews
    from swatch.train.finetune import FinetuneConfig

    if bits not in (8, 16):
        raise SwatchError(f"--bits must be 8 or 16, got {bits}")
    normal_convention = _normal_convention(normal_convention)
    if keep_pretrained_normals.lower() not in ("auto", "on", "off"):
        raise SwatchError(
            f"--keep-pretrained-normals must be auto, on or off, got {keep_pretrained_normals!r}"
        )
    cfg = FinetuneConfig().updated(
        iterations=iterations,
        seed=seed,
        crop_size=crop_size,
        augment=not no_augment,
        exemplar_scale=exemplar_scale,
    )
    check_output_path(output, force, what="folder")  # fail before minutes of work, not after
    if save_finetuned is not None:
        check_output_path(save_finetuned, force)
    t0 = time.perf_counter()
    with _progress() as bar:
        net = method == "net"
        steps = bar.add_task(
            "fine-tune", total=iterations if net and not no_finetune else 0, extra=""
        )
        tiles = bar.add_task("tiles" if net else method, total=None, extra="")

        def on_step(step: int, loss: float) -> None:
            bar.update(steps, completed=step, extra=f"loss {loss:.3f}")

        def on_tile(done: int, total: int) -> None:
            bar.update(tiles, completed=done, total=total)

        result = run_transfer(
            photo,
            exemplar,
            finetune_config=cfg,
            do_finetune=not no_finetune,
            tile=tile,
            overlap=overlap,
            tile_batch=tile_batch,
            device=device,
            keep_pretrained_normals=keep_pretrained_normals,
            normal_convention=normal_convention,
            exposure=exposure,
            init=init,
            method=method,
            weights=weights,
            gamma=gamma,
            on_step=on_step,
            on_tile=on_tile,
            patch_config=PatchConfig(seed=seed),
            on_progress=on_tile,
            regions=regions,
            masks=mask or None,
        )
    info = result.info
    # The arguments main() received, so `python -m swatch` and in-process calls record the
    # command too (sys.argv[0] is not `swatch` there, and under pytest sys.argv is pytest's).
    info["command"] = shlex.join(["swatch", *_INVOCATION]) if _INVOCATION else None
    info["photo"] = str(photo)
    info["exemplar_paths"] = [str(e) for e in exemplar]
    info["seed"] = seed
    with staged_folder(output, force) as staged:
        save_material(result.svbrdf, staged, bits=bits, metadata=info)
        info["previews"] = write_previews(staged, result.photo, result.svbrdf)
        info["regions"]["files"] = write_region_outputs(
            staged, result.assignment, result.confidence
        )
        info["timings"]["total_s"] = time.perf_counter() - t0
        meta_path = staged / "material.json"
        doc = json.loads(meta_path.read_text())
        doc["metadata"] = info
        meta_path.write_text(json.dumps(doc, indent=2, default=str))
    if save_finetuned is not None and result.model is not None:
        save_weights(
            result.model,
            save_finetuned,
            metadata={
                "finetuned_on": info["exemplar_paths"],
                "photo": str(photo),
                "finetune": info.get("finetune"),
            },
        )
    if "hint" in info:
        typer.echo(f"hint: {flag_text(info['hint'])}", err=True)
    for notice in info.get("notices", []):
        typer.echo(f"note: {notice}", err=True)
    t = info["timings"]
    if method == "net":
        work = (
            f"fine-tune {t.get('finetune_s', 0):.0f} s, inference {t.get('inference_s', 0):.0f} s"
        )
    else:
        work = f"{method} {t.get(f'{method}_s', 0):.0f} s"
    typer.echo(
        f"wrote {output} ({info['photo_size'][0]}x{info['photo_size'][1]}, exposure gain {info['exposure']['gain']:.3f}, "
        f"{work}, total {t['total_s']:.0f} s)"
    )


@app.command()
def demo(
    output: Annotated[Path, typer.Option("-o", "--output", help="Output folder for the demo.")],
    iterations: Annotated[int, typer.Option(help="Fine-tuning steps.")] = DEFAULT_ITERATIONS,
    seed: Annotated[int, typer.Option(help="Seed of the scene and of fine-tuning.")] = 0,
    weights: Annotated[
        Path | None, typer.Option(help="Network weights; default: the shipped ambient prior.")
    ] = None,
    force: Annotated[bool, typer.Option(help="Replace an existing output folder.")] = False,
) -> None:
    """Bundled example end to end: a procedural wall, its photo, exemplars, and the transfer."""
    from swatch.demo import format_summary, run_demo
    from swatch.outputs import check_output_path

    check_output_path(output, force, what="folder")
    with _progress() as bar:
        steps = bar.add_task("fine-tune", total=iterations, extra="")
        tiles = bar.add_task("tiles", total=None, extra="")
        summary = run_demo(
            output,
            iterations=iterations,
            seed=seed,
            weights=weights,
            force=force,
            on_step=lambda s, loss: bar.update(steps, completed=s, extra=f"loss {loss:.3f}"),
            on_tile=lambda d, t: bar.update(tiles, completed=d, total=t),
        )
    typer.echo(format_summary(summary))
    typer.echo(
        f"wrote {output} (photo.png, exemplars/, truth/, pretrained/, finetuned/, summary.json)"
    )


@app.command()
def capture(
    photo: Annotated[
        Path, typer.Argument(help="Close-up flash photo of the surface (flash near the centre).")
    ],
    output: Annotated[
        Path, typer.Option("-o", "--output", help="Exemplar material folder to write.")
    ],
    refine: Annotated[
        bool,
        typer.Option(
            "--refine", help="Optimise the maps by differentiable rendering against the photo."
        ),
    ] = False,
    refine_steps: Annotated[int, typer.Option(help="Adam steps of --refine.")] = 300,
    weights: Annotated[
        Path | None, typer.Option(help="Flash network weights; default: the shipped flash prior.")
    ] = None,
    size: Annotated[
        int,
        typer.Option(
            help="Working size (multiple of 256); the photo is centre-cropped to a square."
        ),
    ] = 256,
    ev: Annotated[float, typer.Option(help="Exposure correction of the photo in EV.")] = 0.0,
    gamma: Annotated[
        float | None, typer.Option(help="Decode with x^gamma instead of sRGB.")
    ] = None,
    force: Annotated[bool, typer.Option(help="Replace an existing output folder.")] = False,
) -> None:
    """On-site workflow, step 1: turn a flash photo into an exemplar folder for `swatch transfer`."""
    from swatch.capture import capture as run_capture
    from swatch.materials import save_material
    from swatch.outputs import check_output_path, staged_folder
    from swatch.report import write_previews

    check_output_path(output, force, what="folder")
    if refine and refine_steps < 1:
        raise SwatchError(
            f"--refine-steps must be ≥ 1, got {refine_steps}", fix="use --refine-steps 300"
        )
    result = run_capture(
        photo,
        weights=weights,
        refine_steps=refine_steps if refine else 0,
        size=size,
        gamma=gamma,
        ev=ev,
    )
    info = {**result.info, "photo": str(photo), "workflow": "capture"}
    with staged_folder(output, force) as staged:
        save_material(result.svbrdf, staged, metadata=info)
        write_previews(staged, None, result.svbrdf)
    msg = f"wrote {output}: flash re-render RMSE {info['photo_rmse_network']:.4f}"
    if "photo_rmse_refined" in info:
        msg += f" → {info['photo_rmse_refined']:.4f} after {info['refine_steps']} refinement steps"
    typer.echo(msg)


@app.command()
def evaluate(
    materials: Annotated[
        list[Path],
        typer.Argument(help="Ground-truth material folders (any layout the loader reads)."),
    ],
    output: Annotated[Path, typer.Option("-o", "--output", help="Report folder.")],
    photo_size: Annotated[int, typer.Option(help="Long side of the simulated large photo.")] = 1024,
    lighting: Annotated[
        str,
        typer.Option(
            help="ambient (the training scene); unseen: mixed (area lights, sky, gradient), "
            "raking (a grazing warm lamp) or overcast (a tilted sky alone)."
        ),
    ] = "ambient",
    exemplars: Annotated[
        str,
        typer.Option(
            "--exemplar-source",
            "--exemplars",
            help="gt (ground-truth crops) or capture (flash net on a simulated flash photo).",
        ),
    ] = "gt",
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
    ] = "pretrained,random_init,no_augment,ours,mean,lookup",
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
    from swatch.eval.protocol import CONDITIONS
    from swatch.eval.report import EvalConfig
    from swatch.eval.report import evaluate as run_evaluate
    from swatch.outputs import check_output_path

    def ints(text: str, what: str) -> list[int]:
        try:
            return [int(x) for x in text.split(",") if x.strip()]
        except ValueError:
            raise SwatchError(f"{what} must be comma-separated integers, got {text!r}") from None

    conds = [c.strip() for c in conditions.split(",") if c.strip()]
    bad = [c for c in conds if c not in CONDITIONS]
    if bad:
        raise SwatchError(f"unknown condition(s) {bad}", fix=f"choose from {','.join(CONDITIONS)}")
    from swatch.eval.protocol import LIGHTINGS

    if lighting not in LIGHTINGS:
        raise SwatchError(f"--lighting must be one of {', '.join(LIGHTINGS)}, got {lighting!r}")
    if exemplars not in ("gt", "capture"):
        raise SwatchError(f"--exemplar-source must be gt or capture, got {exemplars!r}")
    if iterations < 0 or k < 1:
        raise SwatchError("--iterations must be ≥ 0 and -k ≥ 1")
    if jobs < 1:
        raise SwatchError(f"--jobs must be ≥ 1, got {jobs}", fix="pass --jobs 1 to run in-process")
    check_output_path(output, force, what="folder")
    steps = ints(convergence, "--convergence")
    cfg = EvalConfig(
        photo_size=photo_size,
        lighting=lighting,
        exemplar_source=exemplars,
        k=k,
        iterations=iterations,
        seeds=ints(seeds, "--seeds"),
        conditions=conds,
        convergence=bool(steps),
        convergence_steps=steps or [0],
        weights=None if weights is None else str(weights),
        flash_weights=None if flash_weights is None else str(flash_weights),
        jobs=jobs,
    )
    doc = run_evaluate(materials, output, cfg, force=force, log=lambda m: typer.echo(m, err=True))
    typer.echo((output / "table.md").read_text())
    typer.echo(f"wrote {output} in {doc['seconds']:.0f} s")


# Parameters whose flag is not ``--`` + the name with dashes.
_FLAGS = {"exemplars": "--exemplar", "masks": "--mask"}
# ``name=value`` in a library message (``use tile_batch=1``, ``device='cpu'``).
_ASSIGNMENT = re.compile(r"\b([a-z][a-z0-9_]*)=(['\"]?)([^\s,'\"]*)\2")


def flag(parameter: str) -> str:
    """The flag of a Python parameter: ``tile_batch`` → ``--tile-batch``."""
    return _FLAGS.get(parameter, "--" + parameter.replace("_", "-"))


def flag_text(text: str) -> str:
    """A library message in flags: ``use tile_batch=1`` → ``use --tile-batch 1``."""
    return _ASSIGNMENT.sub(lambda m: f"{flag(m[1])} {m[3]}", text)


def parameter_error_line(e: ParameterError) -> str:
    """``error: --flag problem — fix`` for a library error that names a Python parameter."""
    line = f"{flag(e.parameter)} {flag_text(e.problem)}"
    return f"error: {line} — {flag_text(e.fix)}" if e.fix else f"error: {line}"


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the app, mapping user errors to one line and exit code 2."""
    _INVOCATION[:] = [str(a) for a in (sys.argv[1:] if argv is None else argv)]
    try:
        code = app(args=argv, standalone_mode=False)
        # Typer turns Ctrl-C into Exit(130), which standalone_mode=False *returns* instead of
        # raising: without this check an interrupted run would exit 0.
        if code == EXIT_INTERRUPTED:
            raise KeyboardInterrupt
    except ParameterError as e:
        print(parameter_error_line(e), file=sys.stderr)
        return EXIT_USER_ERROR
    except SwatchError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USER_ERROR
    except KeyboardInterrupt:
        print("interrupted: no output was written", file=sys.stderr)
        return EXIT_INTERRUPTED
    except typer.Exit as e:
        return e.exit_code
    except Exception as e:  # click usage errors arrive here with standalone_mode=False
        try:
            from click.exceptions import ClickException
        except ImportError:  # typer >= 0.2x vendors click as typer._click (no click package)
            from typer._click.exceptions import ClickException

        if isinstance(e, ClickException):
            e.show()
            return e.exit_code
        if isinstance(e, typer.Abort):  # click's Abort in older typers, typer's own in newer
            print("interrupted: no output was written", file=sys.stderr)
            return EXIT_INTERRUPTED
        raise
    # Also returned, not raised: an explicit typer.Exit(n) inside a command.
    return code if isinstance(code, int) and not isinstance(code, bool) else 0


if __name__ == "__main__":
    sys.exit(main())
