"""``swatch capture`` and ``swatch transfer``: the on-site workflow, photos and exemplars in,
material folders out (:func:`transfer_config_from_cli` parses a transfer's options alone)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import typer

from swatch.choices import Init, Method, NormalConvention, Switch
from swatch.cli.options import NORMAL_CONVENTION_HELP, deprecated, parse_size_m
from swatch.cli.progress import progress_bar
from swatch.cli.root import INVOCATION, app, flag_text
from swatch.defaults import DEFAULT_ITERATIONS
from swatch.errors import SwatchError

# The regions palette (swatch.regions.PALETTE, kept equal by the tests), written out so that
# the help needs no import of torch.
_PALETTE_HELP = (
    "1 red #e6194b, 2 green #3cb44b, 3 blue #0082c8, 4 yellow #ffe119, 5 orange #f58230, "
    "6 purple #911eb4, 7 cyan #46f0f0, 8 magenta #f032e6, 9 lime #d2f53c, 10 pink #fabed4, "
    "11 teal #008080, 12 brown #aa6e28"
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
            help="Exemplars' " + NORMAL_CONVENTION_HELP[0].lower() + NORMAL_CONVENTION_HELP[1:],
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
    real_size = parse_size_m(size_m) if size_m is not None else None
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
    with progress_bar() as bar:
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
        "command": shlex.join(["swatch", *INVOCATION]) if INVOCATION else None,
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
        deprecated("--ev", "--exposure")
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
