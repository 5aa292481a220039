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
from typer.core import TyperGroup

from swatch.choices import (
    ExemplarSource,
    ExportFormat,
    Family,
    Init,
    Lighting,
    Method,
    NormalConvention,
    NormalOut,
    Scene,
    Switch,
    TextureFormat,
)
from swatch.defaults import DEFAULT_ITERATIONS
from swatch.errors import ParameterError, SwatchError

# `swatch --help` lists the commands in the order a user needs them, not in the order this file
# defines them; a command missing here is listed last (tests/test_cli_help.py asks for each).
COMMAND_ORDER = (
    "transfer",
    "capture",
    "view",
    "app",
    "export",
    "run",
    "info",
    "render",
    "preview",
    "demo",
    "evaluate",
    "synth",
    "pretrain",
)


class _OrderedGroup(TyperGroup):
    """The command group, listing its commands in :data:`COMMAND_ORDER`."""

    def list_commands(self, ctx) -> list[str]:
        names = list(super().list_commands(ctx))
        rank = {name: i for i, name in enumerate(COMMAND_ORDER)}
        return sorted(names, key=lambda n: (rank.get(n, len(rank)), names.index(n)))


app = typer.Typer(
    name="swatch",
    cls=_OrderedGroup,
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


# `--size` has one meaning in every command: pixels on the long side of what the command works
# on or writes (synth's materials and capture's crop are square, so there it is their side).
_SIZE_HELP = "Resample the material to this many pixels on its long side."


def _deprecated(old: str, new: str) -> None:
    """One line on stderr for an old spelling that still works."""
    typer.echo(f"warning: {old} is deprecated and will be removed; use {new}", err=True)


def _material_name(material: Path) -> str:
    """A file-name-safe name of a material: its folder's name, or a document's stem."""
    from swatch.export.prepare import safe_name

    path = material.resolve()
    return safe_name(path.stem if path.is_file() else path.name)


def _parse_size_m(text: str) -> tuple[float, float]:
    """``--size-m WIDTHxHEIGHT`` in metres."""
    from swatch.realsize import parse_size_m

    try:
        return parse_size_m(text)
    except ValueError as e:
        raise SwatchError(f"--size-m {e}", fix="pass --size-m 2.4x1.2 (metres)") from None


def _parse_crop(text: str) -> tuple[int, int, int, int]:
    """``--tile-crop X,Y,W,H`` in pixels."""
    try:
        parts = tuple(int(p) for p in text.split(","))
    except ValueError:
        parts = ()
    if len(parts) != 4 or min(parts) < 0:
        raise SwatchError(
            f"--tile-crop must be four non-negative integers X,Y,W,H, got {text!r}",
            fix="pass --tile-crop 0,0,512,512",
        )
    return parts  # type: ignore[return-value]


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
        Scene,
        typer.Option(
            case_sensitive=False, help="ambient (the transfer net's input scene) or flash."
        ),
    ] = Scene.AMBIENT,
    light: Annotated[
        str | None,
        typer.Option(help="Point light position X,Y,Z (overrides the scene's random light)."),
    ] = None,
    seed: Annotated[
        int, typer.Option(help="Seed of the scene's random light, noise and exposure.")
    ] = 0,
    size: Annotated[int | None, typer.Option(help=_SIZE_HELP)] = None,
    force: Annotated[bool, typer.Option(help="Overwrite an existing output.")] = False,
) -> None:
    """Render a material under the light the networks see."""
    import torch

    from swatch.color import linear_to_srgb
    from swatch.outputs import write_image
    from swatch.readers import load_material
    from swatch.render.scenes import render_scene_photo

    if scene not in ("ambient", "flash"):
        raise SwatchError(f"unknown --scene {scene!r} — use ambient or flash")
    svbrdf = load_material(material, size=size)
    position = None if light is None else _parse_vec3(light, "--light")
    generator = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        image = render_scene_photo(svbrdf, scene, generator, light_position=position)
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


_NORMAL_CONVENTION_HELP = (
    "Normal maps' green channel: auto (file name or document, else measured from the map), "
    "gl (OpenGL, +Y up) or dx (DirectX, +Y down)."
)


# The regions palette (swatch.regions.PALETTE, kept equal by the tests), written out so that
# the help needs no import of torch.
_PALETTE_HELP = (
    "1 red #e6194b, 2 green #3cb44b, 3 blue #0082c8, 4 yellow #ffe119, 5 orange #f58230, "
    "6 purple #911eb4, 7 cyan #46f0f0, 8 magenta #f032e6, 9 lime #d2f53c, 10 pink #fabed4, "
    "11 teal #008080, 12 brown #aa6e28"
)


@app.command()
def info(
    material: Annotated[
        Path, typer.Argument(help="Material folder (any layout) or Deschaintre strip image.")
    ],
    size: Annotated[
        int | None, typer.Option(help=_SIZE_HELP + " Checking a smaller material is faster.")
    ] = None,
    normal_convention: Annotated[
        NormalConvention, typer.Option(case_sensitive=False, help=_NORMAL_CONVENTION_HELP)
    ] = NormalConvention.AUTO,
) -> None:
    """Show which file became which map: sizes, bit depths, colour spaces, normal convention.

    Reads material folders, .glb/.gltf, .mtlx, .usd/.usda/.usdc/.usdz, .zip archives of any of
    them, `swatch export` folders and Deschaintre strips.
    """
    import logging

    from swatch.readers import load_exemplars_with_report

    # The report lists every warning; keep the loader's log records from printing them twice.
    quiet = logging.NullHandler()
    log = logging.getLogger("swatch")
    log.addHandler(quiet)
    try:
        _, report = load_exemplars_with_report(
            material, size=size, normal_convention=normal_convention.value
        )
    finally:
        log.removeHandler(quiet)
    typer.echo(report.format())
    if any("normal_convention=" in w for w in report.warnings):
        typer.echo("hint: pass --normal-convention gl or dx to override the normal convention")


# A full-size export holds every map as float32 plus the exporter's copies: about this many
# bytes per pixel (measured peaks of 8K exports are below it).
_EXPORT_BYTES_PER_PX = 120


def _check_full_size_export(material: Path, size: int | None) -> None:
    """Refuse a full-size export of a swatch material that cannot fit in the free memory."""
    import json

    sidecar = material / "material.json"
    if size is not None or not sidecar.is_file():
        return
    try:
        doc = json.loads(sidecar.read_text())
        w, h = int(doc["width"]), int(doc["height"])
        with open("/proc/meminfo", encoding="ascii") as fh:
            avail = next(int(x.split()[1]) * 1024 for x in fh if x.startswith("MemAvailable:"))
    except (OSError, ValueError, KeyError, TypeError, StopIteration):
        return
    need = w * h * _EXPORT_BYTES_PER_PX
    if need > avail:
        raise SwatchError(
            f"is {w}x{h} px: a full-size export needs about {need / 2**30:.0f} GiB of memory, "
            f"{avail / 2**30:.0f} GiB are free",
            path=material,
            fix="pass --size 8192 (or smaller) to export a resampled copy",
        )


@app.command("export")
def export_cmd(
    material: Annotated[
        Path, typer.Argument(help="Material folder (any layout `swatch info` reads).")
    ],
    fmt: Annotated[
        ExportFormat,
        typer.Option(
            "--format",
            case_sensitive=False,
            help="Target format; blend: the blender set plus a .blend (needs the blender extra);"
            " all writes every format but blend into OUT/<format>/.",
        ),
    ],
    output: Annotated[
        Path,
        typer.Option(
            "-o",
            "--output",
            help="Output folder (gltf: a .glb or .gltf file or a folder; usdz: a .usdz file).",
        ),
    ],
    normal: Annotated[
        NormalOut | None,
        typer.Option(
            case_sensitive=False,
            help="Normal map convention (default: the target's own; glTF is always gl).",
        ),
    ] = None,
    size: Annotated[int | None, typer.Option(help=_SIZE_HELP)] = None,
    texture_format: Annotated[
        TextureFormat,
        typer.Option(
            "--texture-format",
            "--image-format",
            case_sensitive=False,
            help="Texture files (glTF, USDZ: png or jpg).",
        ),
    ] = TextureFormat.PNG,
    bits: Annotated[
        int | None, typer.Option(help="Bits per channel: 8 or 16 (PNG), 8 (JPEG), 16 or 32 (EXR).")
    ] = None,
    tileable: Annotated[
        bool,
        typer.Option(
            "--tileable",
            help="Make the material seamless for use as a repeating texture (with --tile-crop: "
            "a minimum-error cut across an overlap beyond the crop; without: an offset blend).",
        ),
    ] = False,
    tile_crop: Annotated[
        str | None,
        typer.Option(
            "--tile-crop",
            help="Export only the region X,Y,W,H (pixels of the material as loaded, after "
            "--size), e.g. a swatch to tile with --tileable.",
        ),
    ] = None,
    height: Annotated[
        bool,
        typer.Option(
            "--height/--no-height",
            help="Export a height map: the folder's own displacement, else derived from the normals.",
        ),
    ] = True,
    ao: Annotated[
        bool,
        typer.Option(
            "--ao", help="Derive ambient occlusion from the height (the folder's own AO is kept)."
        ),
    ] = False,
    name: Annotated[
        str | None,
        typer.Option(
            help="Material name; files are NAME_<Map>.<ext> (default: the material's folder or file name)."
        ),
    ] = None,
    size_m: Annotated[
        str | None,
        typer.Option(
            "--size-m",
            help="Real-world size WIDTHxHEIGHT in metres (default: the one the material records "
            "in material.json, export.json, a .mtlx or vendor metadata; else unknown).",
        ),
    ] = None,
    force: Annotated[bool, typer.Option(help="Replace an existing output.")] = False,
) -> None:
    """Export a material as glTF, MaterialX, USD/USDZ, .blend, or an Unreal/Unity/HDRP/Blender texture set.

    AO, displacement and opacity maps in the material folder are passed through.
    """
    from swatch.export import (
        ALL,
        check_export_options,
        export_material,
        export_sources,
        format_sources,
    )
    from swatch.export.prepare import safe_name
    from swatch.outputs import check_not_an_input
    from swatch.readers import load_material
    from swatch.readers.vendor import read_vendor_maps
    from swatch.realsize import read_size_m

    real_size = _parse_size_m(size_m) if size_m is not None else read_size_m(material)
    crop = _parse_crop(tile_crop) if tile_crop is not None else None
    label = safe_name(name or (material.stem if material.is_file() else material.resolve().name))
    options = {"normal": normal, "texture_format": texture_format, "bits": bits, "force": force}
    check_not_an_input(output, [material])
    check_export_options(fmt, output, name=label, **options)  # before reading the material
    _check_full_size_export(material, size)
    svbrdf = load_material(material, size=size)
    vendor = read_vendor_maps(material, svbrdf.height, svbrdf.width)
    typer.echo(f"maps: {format_sources(export_sources(fmt, vendor, height=height, ao=ao))}")
    out = export_material(
        svbrdf,
        output,
        fmt,
        name=label,
        tileable=tileable,
        height=height,
        ao=ao,
        vendor=vendor,
        size_m=real_size,
        tile_crop=crop,
        **options,
    )
    shown = (crop[2], crop[3]) if crop is not None else (svbrdf.width, svbrdf.height)
    size_text = f"{shown[0]}x{shown[1]}{', tileable' if tileable else ''}"
    if real_size is not None:
        w_m, h_m = real_size
        if crop is not None:
            w_m, h_m = w_m * crop[2] / svbrdf.width, h_m * crop[3] / svbrdf.height
        size_text += f", {w_m:g}x{h_m:g} m"
    if fmt == ALL:
        from swatch.readers.export_folder import read_manifest

        for each, rel in read_manifest(out)["targets"].items():
            typer.echo(f"wrote {out / rel} ({each}, {size_text})")
    else:
        typer.echo(f"wrote {out} ({fmt}, {size_text})")


def _largest_image_side(material: Path) -> int:
    """The longest side among a material folder's images, read from their headers (0 for a
    document or archive, whose maps are read whole)."""
    import warnings

    from PIL import Image

    if not material.is_dir():
        return 0
    longest = 0
    for path in material.iterdir():
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", Image.DecompressionBombWarning)
                with Image.open(path) as im:
                    longest = max(longest, *im.size)
        except Image.DecompressionBombError:
            return sys.maxsize  # far above any cap
        except (OSError, ValueError):
            continue
    return longest


@app.command()
def view(
    material: Annotated[
        Path, typer.Argument(help="Material folder (any layout `swatch info` reads).")
    ],
    output: Annotated[
        Path | None,
        typer.Option(
            "-o",
            "--output",
            help="Output page (default: ./NAME_viewer.html in the current folder; the material "
            "folder is left as it is).",
        ),
    ] = None,
    size: Annotated[
        int | None,
        typer.Option(
            help="Long side of the textures in the page (default: the material's own size, "
            "downsampled above 4096)."
        ),
    ] = None,
    exposure: Annotated[float, typer.Option(help="Initial display exposure in EV.")] = 0.0,
    open_browser: Annotated[
        bool, typer.Option("--open/--no-open", help="Open the page in the default browser.")
    ] = True,
    force: Annotated[bool, typer.Option(help="Overwrite an existing page.")] = False,
) -> None:
    """Write a self-contained relightable WebGL viewer (viewer.html) and open it."""
    from swatch.export.viewer import DEFAULT_MAX_SIZE, read_overlays, write_viewer
    from swatch.outputs import check_output_path
    from swatch.readers import load_material

    target = output if output is not None else Path(f"{_material_name(material)}_viewer.html")
    check_output_path(target, force)  # fail before reading the material
    if size is not None and size < 2:
        raise SwatchError(f"--size must be at least 2, got {size}")
    if size is None:  # the material's own size; maps above the cap are box-filtered on reading
        size = DEFAULT_MAX_SIZE
        read_size = size if _largest_image_side(material) > size else None
    else:
        read_size = size
    svbrdf = load_material(material, size=read_size)
    name = material.resolve().name
    write_viewer(
        svbrdf,
        target,
        force=force,
        name=name,
        max_size=size,
        exposure=exposure,
        overlays=read_overlays(material),
    )
    typer.echo(f"wrote {target} ({svbrdf.width}x{svbrdf.height})")
    if open_browser:
        import webbrowser

        webbrowser.open(target.resolve().as_uri())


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
    size: Annotated[int, typer.Option(help="Long side of the frames in pixels.")] = 256,
    frames: Annotated[int, typer.Option(help="Frames per orbit of the light.")] = 48,
    fps: Annotated[int, typer.Option(help="Frames per second.")] = 24,
    exposure: Annotated[float, typer.Option(help="Display exposure in EV.")] = 0.0,
    force: Annotated[bool, typer.Option(help="Overwrite existing outputs.")] = False,
) -> None:
    """Render an orbiting-light animation and a still contact sheet of a material."""
    from swatch.export.previews import write_animation, write_contact_sheet
    from swatch.outputs import check_output_path
    from swatch.readers import load_material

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
        list[Path],
        typer.Argument(
            help="Photo(s) of the large surface (PNG/JPEG/TIFF/EXR, any size); several share one "
            "fine-tune.",
            show_default=False,
        ),
    ],
    exemplar: Annotated[
        list[Path],
        typer.Option(
            "-e",
            "--exemplar",
            help="Exemplar material folder or Deschaintre strip PNG (repeatable).",
        ),
    ],
    output: Annotated[
        Path,
        typer.Option(
            "-o",
            "--output",
            help="Output material folder; with several photos, the folder of their materials.",
        ),
    ],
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
    runtime: Annotated[
        str,
        typer.Option(
            help="Inference runtime: auto (ONNX Runtime on the CPU when installed), torch or onnx."
        ),
    ] = "auto",
    no_finetune: Annotated[
        bool,
        typer.Option("--no-finetune", help="Use the network as loaded (pre-trained or --weights)."),
    ] = False,
    no_augment: Annotated[
        bool, typer.Option("--no-augment", help="Ablation: plain exemplar crops, no mixing.")
    ] = False,
    keep_pretrained_normals: Annotated[
        Switch,
        typer.Option(
            "--keep-pretrained-normals",
            case_sensitive=False,
            help="Take normals from the pre-trained net: auto (when every exemplar has flat "
            "normals), on, or off.",
        ),
    ] = Switch.AUTO,
    normal_convention: Annotated[
        NormalConvention,
        typer.Option(
            case_sensitive=False,
            help="Exemplars' " + _NORMAL_CONVENTION_HELP[0].lower() + _NORMAL_CONVENTION_HELP[1:],
        ),
    ] = NormalConvention.AUTO,
    exemplar_scale: Annotated[
        str,
        typer.Option(
            help="Photo pixels per exemplar pixel (0.5 for exemplars that are 2x close-ups): "
            "patch resamples the exemplars by it, net centres its random scale range on it. "
            "auto (patch only): each exemplar's scale is chosen by matching."
        ),
    ] = "1",
    crop_size: Annotated[
        int,
        typer.Option(
            help="Fine-tune crop in pixels (multiple of 256). 512 fits exemplars of 512 px and "
            "more: better maps per step at ≈ 3.3× the time per step (weights/MODEL_CARD.md)."
        ),
    ] = 256,
    photo_lighting: Annotated[
        float,
        typer.Option(
            help="Share of fine-tune steps rendered under a random photo lighting (coloured "
            "lamps, sky, gradient) instead of the input scene. 0.25 for photos under raking, "
            "coloured or mixed light; off by default (costs some roughness under even light, "
            "docs/decisions.md)."
        ),
    ] = 0.0,
    exposure: Annotated[
        str, typer.Option(help="auto (match the exemplars), none, or a number of EV.")
    ] = "auto",
    init: Annotated[
        Init,
        typer.Option(
            case_sensitive=False, help="prior (shipped pre-trained net) or random (ablation)."
        ),
    ] = Init.PRIOR,
    method: Annotated[
        Method,
        typer.Option(
            case_sensitive=False,
            help="patch (patch-based image analogy: the best measured, seconds per megapixel), "
            "net (the paper's guided fine-tuning of the network; minutes) or lookup (instant "
            "nearest-colour preview).",
        ),
    ] = Method.PATCH,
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
            f"colour k ({_PALETTE_HELP}; as in assignment.png and its legend.png) or an "
            "editor's colour of that name (pure red, green, blue, …), black where swatch "
            "decides; soft edges blend. Which colour became which exemplar is printed first."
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
    size_m: Annotated[
        str | None,
        typer.Option(
            "--size-m",
            help="Real-world size of the photographed surface, WIDTHxHEIGHT in metres (2.4x1.2): "
            "recorded in material.json and written by every export that has a place for it.",
        ),
    ] = None,
    force: Annotated[
        bool, typer.Option(help="Replace an existing output folder / weights file.")
    ] = False,
) -> None:
    """Transfer exemplar reflectance onto photos of a large surface: writes material folders.

    With one photo, -o is the material folder. With several, the method is prepared once (the
    network fine-tuned once with --method net) and each photo's material is written to
    OUTPUT/<photo file stem>/.
    """
    import time

    from swatch.outputs import check_output_path
    from swatch.pipeline import iter_transfer, save_transfer

    if bits not in (8, 16):
        raise SwatchError(f"--bits must be 8 or 16, got {bits}")
    real_size = _parse_size_m(size_m) if size_m is not None else None
    config = _transfer_config(
        iterations=iterations,
        seed=seed,
        tile=tile,
        overlap=overlap,
        tile_batch=tile_batch,
        device=device,
        runtime=runtime,
        no_finetune=no_finetune,
        no_augment=no_augment,
        keep_pretrained_normals=keep_pretrained_normals,
        normal_convention=normal_convention,
        exemplar_scale=exemplar_scale,
        crop_size=crop_size,
        photo_lighting=photo_lighting,
        exposure=exposure,
        init=init,
        method=method,
        weights=weights,
        gamma=gamma,
    )
    inputs = [*photo, *exemplar, regions, *(mask or [])]
    targets = _transfer_targets(photo, output, force, inputs)  # fail before minutes of work
    if save_finetuned is not None:
        check_output_path(save_finetuned, force)
    t0 = time.perf_counter()
    written: list[tuple[Path, dict]] = []
    with _progress() as bar:
        net = method == Method.NET
        fine_tunes = net and config.do_finetune
        steps = bar.add_task(
            "fine-tune", total=config.finetune.iterations if fine_tunes else 0, extra=""
        )
        tiles_name = "tiles" if net else method.value
        tiles = [bar.add_task(tiles_name, total=None, extra="")]

        def on_photo(index: int, count: int) -> None:
            if index > 0:  # a fresh task per photo: a finished one prints no more lines
                tiles.append(
                    bar.add_task(f"{tiles_name} {photo[index].stem}", total=None, extra="")
                )

        def on_tile(done: int, total: int) -> None:
            bar.update(tiles[-1], completed=done, total=total)

        results = iter_transfer(
            photo,
            exemplar,
            config,
            on_step=lambda step, loss: bar.update(steps, completed=step, extra=f"loss {loss:.3f}"),
            on_tile=on_tile,
            on_progress=on_tile,
            on_photo=on_photo,
            regions=regions,
            masks=mask or None,
            on_regions=lambda r: _report_regions(r, exemplar),
        )
        model = None
        for source, target, result in zip(photo, targets, results, strict=True):
            meta = _transfer_provenance(source, exemplar, seed)
            meta["size_m"] = list(real_size) if real_size is not None else None
            save_transfer(result, target, bits=bits, force=force, metadata=meta, started=t0)
            written.append((target, result.info))
            model = result.model
    if save_finetuned is not None and model is not None:
        _save_finetuned(model, save_finetuned, photo, written[0][1])
    _report_transfer(written, method)


def _transfer_config(
    *,
    iterations: int,
    seed: int,
    tile: int,
    overlap: int,
    tile_batch: int,
    device: str,
    runtime: str,
    no_finetune: bool,
    no_augment: bool,
    keep_pretrained_normals: str,
    normal_convention: str,
    exemplar_scale: str,
    crop_size: int,
    photo_lighting: float,
    exposure: str,
    init: str,
    method: str,
    weights: Path | None,
    gamma: float | None,
):
    """The :class:`~swatch.transfer_config.TransferConfig` of `swatch transfer`'s options (the
    command's parameters of the same names; the others name files)."""
    from swatch.pipeline import STREAM_PIXELS
    from swatch.transfer_config import TransferConfig

    return TransferConfig(
        method=str(method),
        do_finetune=not no_finetune,
        weights=None if weights is None else str(weights),
        init=str(init),
        keep_pretrained_normals=str(keep_pretrained_normals),
        tile=tile,
        overlap=overlap,
        tile_batch=tile_batch,
        device=device,
        runtime=runtime,
        normal_convention=str(normal_convention),
        exposure=exposure,
        gamma=gamma,
        stream_pixels=STREAM_PIXELS,
    ).updated(
        iterations=iterations,
        seed=seed,
        crop_size=crop_size,
        augment=not no_augment,
        photo_lighting=photo_lighting,
        exemplar_scale=_parse_exemplar_scale(exemplar_scale),
    )


def transfer_config_from_cli(args: list[str]):
    """The :class:`~swatch.transfer_config.TransferConfig` that ``swatch transfer ARGS`` runs,
    parsed and checked without running anything.

    Raises:
        ParameterError: a bad option (naming its Python field).
    """
    import inspect

    from typer.main import get_command

    command = get_command(app).get_command(None, "transfer")  # type: ignore[attr-defined]
    ctx = command.make_context("swatch transfer", list(args))
    names = inspect.signature(_transfer_config).parameters
    return _transfer_config(**{name: ctx.params[name] for name in names})


def _transfer_targets(
    photos: list[Path], output: Path, force: bool, inputs: list[Path | None]
) -> list[Path]:
    """The material folder of each photo: ``output`` itself for one, ``output/<stem>`` for more.

    An output that is, holds or lies inside an input is refused, ``--force`` or not; ``--force``
    replaces only a material folder swatch wrote.
    """
    from swatch.outputs import check_not_an_input, check_output_path

    seen: dict[str, Path] = {}
    for p in photos:
        if p.stem in seen:
            raise SwatchError(
                f"photos {seen[p.stem]} and {p} have the same file stem {p.stem!r}, so their "
                f"materials would both be {output / p.stem}",
                fix="rename one, or transfer them in separate commands",
            )
        seen[p.stem] = p
    check_not_an_input(output, inputs)
    targets = [output] if len(photos) == 1 else [output / p.stem for p in photos]
    for target in targets:
        check_output_path(target, force, what="folder", inputs=inputs, replaces="material.json")
    return targets


def _transfer_provenance(photo: Path, exemplars: list[Path], seed: int) -> dict:
    """What material.json records about the command that made the material."""
    import shlex

    return {
        # The arguments main() received, so `python -m swatch` and in-process calls record the
        # command too (sys.argv[0] is not `swatch` there, and under pytest sys.argv is pytest's).
        "command": shlex.join(["swatch", *_INVOCATION]) if _INVOCATION else None,
        "photo": str(photo),
        "exemplar_paths": [str(e) for e in exemplars],
        "seed": seed,
    }


def _save_finetuned(model, path: Path, photos: list[Path], info: dict) -> None:
    from swatch.net.weights import save_weights

    meta = {"finetuned_on": info["exemplar_paths"], "finetune": info.get("finetune")}
    if len(photos) == 1:
        meta["photo"] = str(photos[0])
    else:
        meta["photos"] = [str(p) for p in photos]
    save_weights(model, path, metadata=meta)


def _report_regions(regions, exemplars: list[Path]) -> None:
    """One line on stderr, before the run: which colour of the regions image became which
    exemplar."""
    line = regions.describe([e.name for e in exemplars])
    if line:
        typer.echo(f"regions: {regions.sources[0]}: {line}", err=True)


def _parse_exemplar_scale(text: str) -> float | None:
    """``--exemplar-scale``: a positive number, or ``auto`` (None)."""
    if text.strip().lower() == "auto":
        return None
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not (math.isfinite(value) and value > 0):
        raise SwatchError(
            f"--exemplar-scale must be a positive number or auto, got {text!r}",
            fix="use --exemplar-scale 1 when the photo and the exemplars share a pixel scale",
        )
    return value


def _report_transfer(written: list[tuple[Path, dict]], method: Method) -> None:
    """Hints and notes once on stderr, then one ``wrote`` line per material on stdout."""
    first = written[0][1]
    if "hint" in first:
        typer.echo(f"hint: {flag_text(first['hint'])}", err=True)
    for notice in first.get("notices", []):
        typer.echo(f"note: {notice}", err=True)
    for output, info in written:
        t = info["timings"]
        if method == Method.NET:
            work = (
                f"fine-tune {t.get('finetune_s', 0):.0f} s, "
                f"inference {t.get('inference_s', 0):.0f} s"
            )
        else:
            work = f"{method.value} {t.get(f'{method.value}_s', 0):.0f} s"
        w, h = info["photo_size"]
        typer.echo(
            f"wrote {output} ({w}x{h}, exposure gain {info['exposure']['gain']:.3f}, "
            f"{work}, total {t['total_s']:.0f} s)"
        )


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
    with _progress() as bar:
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
    with _progress() as bar:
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
            help="Long side of the working crop (multiple of 256); the photo is centre-cropped "
            "to a square."
        ),
    ] = 256,
    exposure: Annotated[float, typer.Option(help="Exposure correction of the photo in EV.")] = 0.0,
    ev: Annotated[
        float | None, typer.Option("--ev", hidden=True, help="Deprecated spelling of --exposure.")
    ] = None,
    gamma: Annotated[
        float | None, typer.Option(help="Decode with x^gamma instead of sRGB.")
    ] = None,
    force: Annotated[bool, typer.Option(help="Replace an existing output folder.")] = False,
) -> None:
    """On-site workflow, step 1: turn a flash photo into an exemplar folder for `swatch transfer`."""
    from swatch.capture import capture as run_capture
    from swatch.materials import save_material
    from swatch.outputs import check_output_path, staged_folder
    from swatch.result_previews import write_previews

    if ev is not None:
        _deprecated("--ev", "--exposure")
        exposure = ev
    check_output_path(output, force, what="folder", inputs=[photo], replaces="material.json")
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
        ev=exposure,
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
        Lighting,
        typer.Option(
            case_sensitive=False,
            help="ambient (the training scene); unseen: mixed (area lights, sky, gradient), "
            "raking (a grazing warm lamp) or overcast (a tilted sky alone).",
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


# Parameters whose flag is not ``--`` + the name with dashes.
_FLAGS = {
    "exemplars": "--exemplar",
    "k": "-k",
    "convergence_steps": "--convergence",
    "ev": "--exposure",
    "fmt": "--format",
    "masks": "--mask",
    "crop": "--tile-crop",
}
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


def usage_error_line(e) -> str:
    """``error: Missing option '-o' / '--output'. — see swatch transfer -h`` for a usage error.

    One line like every other error; a bad choice lists the choices (typer's message says
    ``Value error, 'x' is not one of ...``: the ``Value error,`` is dropped).
    """
    message = " ".join(e.format_message().replace("Value error, ", "").split())
    command = e.ctx.command_path if e.ctx is not None else "swatch"
    return f"error: {message} — see {command} -h"


def _click_exit_code(e: Exception) -> int | None:
    """The exit code of a click exception, after printing it; ``None`` for any other error."""
    # typer >= 0.2x vendors click as typer._click and raises its exceptions even when a
    # click package is installed too (dask.distributed brings one); older typers use click.
    try:
        from typer._click.exceptions import ClickException, UsageError
    except ImportError:
        from click.exceptions import ClickException, UsageError

    if isinstance(e, UsageError):
        print(usage_error_line(e), file=sys.stderr)
        return e.exit_code
    if isinstance(e, ClickException):
        e.show()
        return e.exit_code
    if isinstance(e, typer.Abort):  # click's Abort in older typers, typer's own in newer
        print("interrupted: no output was written", file=sys.stderr)
        return EXIT_INTERRUPTED
    return None


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the app, mapping user errors to one line and exit code 2."""
    _INVOCATION[:] = [str(a) for a in (sys.argv[1:] if argv is None else argv)]
    try:
        code = app(args=argv, prog_name="swatch", standalone_mode=False)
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
        code = _click_exit_code(e)
        if code is None:
            raise
        return code
    # Also returned, not raised: an explicit typer.Exit(n) inside a command.
    return code if isinstance(code, int) and not isinstance(code, bool) else 0


if __name__ == "__main__":
    sys.exit(main())
