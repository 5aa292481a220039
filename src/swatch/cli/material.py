"""The commands that take one material: ``info``, ``render``, ``preview``, ``view`` and
``export``."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from swatch.choices import ExportFormat, NormalConvention, NormalOut, Scene, TextureFormat
from swatch.cli.options import NORMAL_CONVENTION_HELP, SIZE_HELP, parse_size_m
from swatch.cli.root import app
from swatch.errors import SwatchError


def _material_name(material: Path) -> str:
    """A file-name-safe name of a material: its folder's name, or a document's stem."""
    from swatch.export.prepare import safe_name

    path = material.resolve()
    return safe_name(path.stem if path.is_file() else path.name)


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
    size: Annotated[int | None, typer.Option(help=SIZE_HELP)] = None,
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
def info(
    material: Annotated[
        Path, typer.Argument(help="Material folder (any layout) or Deschaintre strip image.")
    ],
    size: Annotated[
        int | None, typer.Option(help=SIZE_HELP + " Checking a smaller material is faster.")
    ] = None,
    normal_convention: Annotated[
        NormalConvention, typer.Option(case_sensitive=False, help=NORMAL_CONVENTION_HELP)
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
    size: Annotated[int | None, typer.Option(help=SIZE_HELP)] = None,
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

    real_size = parse_size_m(size_m) if size_m is not None else read_size_m(material)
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
