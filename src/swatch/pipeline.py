"""Material transfer end to end: photo + exemplars → large SVBRDF.

1. decode the photo to linear, correct its exposure against the exemplars (``exposure``);
2. read the user's regions, if any (:mod:`swatch.regions`);
3. prepare the method on the exemplars once (:mod:`swatch.methods`: the network fine-tunes),
   then run it on each photo — whole, or band by band while the maps are written for photos
   above :data:`STREAM_PIXELS`;
4. decide which exemplar each pixel shows (``assignment.png``) and write the material folder.

The options are one :class:`~swatch.transfer_config.TransferConfig`, recorded in every
result. :func:`transfer` is the Python API; :func:`run_transfer` returns the details the CLI
writes into ``material.json``.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from swatch.defaults import MAX_PIXELS, MAX_PIXELS_LABEL
from swatch.errors import ParameterError, SwatchError
from swatch.maps import Svbrdf, luminance
from swatch.methods import MethodOptions, MethodOutput, method_class
from swatch.methods.net import keeps_pretrained_normals
from swatch.net.runtime import resolve_runtime
from swatch.regions import RegionConfig, Regions, allowed_exemplars, load_regions
from swatch.render.scenes import render_input
from swatch.train.finetune import FinetuneHistory
from swatch.transfer_config import TransferConfig, checked_exposure

if TYPE_CHECKING:
    from swatch.net.unet import SvbrdfUNet

# Below this many pixels on a side a "photo" holds no texture to transfer (a 1x1 file is a
# placeholder or a mistake, not a surface); refuse it instead of writing a 1-pixel material.
MIN_PHOTO_SIDE = 8
MAX_EXPOSURE_GAIN = 16.0
# With ``stream_pixels=STREAM_PIXELS`` (what ``swatch transfer`` passes), photos above this many
# pixels are never held whole as floats: read as stored samples, run band by band and written
# as strips (memory stays near that of a 2048² photo whatever the size).
STREAM_PIXELS = 2048 * 2048
# The long side of the photo kept for previews of a streamed transfer.
PREVIEW_PHOTO_SIDE = 1024


@dataclass
class StreamedMaps:
    """Maps too large to hold, made while they are written.

    Attributes:
        height: the maps' height.
        width: the maps' width.
        rows: ``rows(on_tile=None)`` runs the tiled inference and yields ``(y0, block)`` row
            blocks (see :func:`swatch.tiling.blend_rows`), e.g. into
            :func:`swatch.materials.save_material_rows`; it records ``inference_s`` when done.
            Without ``on_tile`` it reports to the ``on_tile`` given to :func:`iter_transfer`.
    """

    height: int
    width: int
    rows: Callable[..., Iterator[tuple[int, np.ndarray]]]


@dataclass
class TransferResult:
    svbrdf: Svbrdf | None  # None when the maps are streamed (see ``streamed``)
    info: dict = field(default_factory=dict)
    model: SvbrdfUNet | None = None
    history: FinetuneHistory | None = None
    # The linear, exposure-corrected photo the net saw (downsampled when streamed).
    photo: torch.Tensor | None = None
    streamed: StreamedMaps | None = None
    assignment: torch.Tensor | None = None  # [1, 1, H, W] int64: exemplar (0-based) per pixel
    confidence: torch.Tensor | None = None  # [1, 1, H, W] in [0, 1]: how sure the assignment is
    source: torch.Tensor | None = None  # lookup, patch: [1, 1, H, W] exemplar each pixel copied


def exemplar_reference_luminance(
    exemplars: list[Svbrdf], seed: int = 12345, lights: int = 8
) -> float:
    """Geometric-mean luminance of the exemplars rendered under the ambient input scene, averaged
    over a fixed set of lights drawn from the training distribution (no noise)."""
    g = torch.Generator().manual_seed(seed)
    logs = []
    with torch.no_grad():
        for e in exemplars:
            small = e.resize(min(e.height, 128), min(e.width, 128))
            for _ in range(lights):
                img = render_input(small, g, augment=False, noise=False, bits=None)
                logs.append(torch.log(luminance(img).clamp_min(1e-4)).mean())
    return float(torch.stack(logs).mean().exp())


def photo_luminance(photo: torch.Tensor) -> float:
    """Geometric-mean luminance of a linear photo, ignoring clipped and black pixels."""
    lum = luminance(photo[:, :, :: max(1, photo.shape[2] // 512), :: max(1, photo.shape[3] // 512)])
    valid = lum[(lum > 1e-4) & (lum < 0.99)]
    if valid.numel() == 0:
        return float(lum.clamp_min(1e-4).mean())
    return float(torch.log(valid).mean().exp())


def exposure_gain(mode: str | float, photo: torch.Tensor, exemplars: list[Svbrdf]) -> float:
    """The linear gain for ``exposure`` ``"auto"``, ``"none"`` or a number of EV.

    Raises:
        ParameterError: ``mode`` is none of these (:func:`~swatch.transfer_config.checked_exposure`).
    """
    mode = checked_exposure(mode)
    if isinstance(mode, float):
        return 2.0**mode
    if mode == "none":
        return 1.0
    gain = exemplar_reference_luminance(exemplars) / max(photo_luminance(photo), 1e-6)
    return float(min(max(gain, 1 / MAX_EXPOSURE_GAIN), MAX_EXPOSURE_GAIN))


def _as_exemplars(exemplars, normal_convention: str = "auto") -> list[Svbrdf]:
    from swatch.readers import load_exemplars

    out: list[Svbrdf] = []
    for e in exemplars:
        if isinstance(e, Svbrdf):
            out.extend(e.index(i) for i in range(e.batch))
        else:
            out.extend(load_exemplars(e, normal_convention=normal_convention))
    if not out:
        raise ParameterError(
            "exemplars",
            "holds no exemplar",
            fix="pass at least one exemplar: a material folder, a strip PNG or an Svbrdf",
        )
    return out


def _check_photo_size(height: int, width: int, path) -> None:
    if min(height, width) < MIN_PHOTO_SIDE:
        raise SwatchError(
            f"photo is {width}x{height} px, too small to hold a texture",
            path=path,
            fix=f"pass a photo of at least {MIN_PHOTO_SIDE} px on each side",
        )
    if height * width > MAX_PIXELS:
        raise SwatchError(
            f"photo is {width}x{height} px, above the limit of {MAX_PIXELS_LABEL}",
            path=path,
            fix="downscale it first",
        )


def _as_photo(photo, gamma: float | None) -> torch.Tensor:
    from swatch.images import load_photo

    t = photo if isinstance(photo, torch.Tensor) else load_photo(photo, gamma=gamma)
    if t.ndim == 3:
        t = t.unsqueeze(0)
    if t.ndim != 4 or t.shape[:2] != (1, 3):
        raise SwatchError(f"photo must be [1, 3, H, W], got {list(t.shape)}")
    _check_photo_size(t.shape[2], t.shape[3], None if isinstance(photo, torch.Tensor) else photo)
    if not torch.isfinite(t).all():
        raise SwatchError(
            "photo contains NaN or infinite values",
            path=None if isinstance(photo, torch.Tensor) else photo,
            fix="replace them with finite values",
        )
    return t


def run_transfer(
    photo, exemplars, config: TransferConfig | None = None, **kwargs
) -> TransferResult:
    """Transfer the exemplars' reflectance onto the photo; see module docstring.

    ``config`` (default: :class:`~swatch.transfer_config.TransferConfig`'s defaults) holds the
    options: ``method`` is ``patch`` (the default: patch-based image analogy), ``net``
    (fine-tune and run the network, the paper's method) or ``lookup`` (:mod:`swatch.methods`).
    The other keywords are those of :func:`iter_transfer`.

    Raises:
        ParameterError: a bad option, before any work.
    """
    return next(iter_transfer([photo], exemplars, config, **kwargs))


def iter_transfer(
    photos,
    exemplars,
    config: TransferConfig | None = None,
    *,
    regions=None,
    masks=None,
    on_step: Callable[[int, float], None] | None = None,
    on_tile: Callable[[int, int], None] | None = None,
    on_progress: Callable[[int, int], None] | None = None,
    on_photo: Callable[[int, int], None] | None = None,
    on_regions: Callable[[Regions], None] | None = None,
    **options,
) -> Iterator[TransferResult]:
    """Prepare the method once on the exemplars, then yield one :class:`TransferResult` per
    photo.

    The network is fine-tuned before the first photo's inference and reused for every photo,
    so a batch of N photos costs one fine-tune and N inferences. Each photo gets its own
    exposure correction. Options are checked, the first photo is read and the other photos'
    paths are checked before any fine-tuning.

    Args:
        photos: paths or linear ``[1, 3, H, W]`` tensors.
        exemplars: material folders, documents, strip PNGs or :class:`Svbrdf` objects.
        config: the options (default: :class:`~swatch.transfer_config.TransferConfig`'s
            defaults); a photo file above ``config.stream_pixels`` gives a result whose maps
            are :attr:`TransferResult.streamed` (made while :func:`save_transfer` writes them)
            instead of :attr:`TransferResult.svbrdf`.
        regions: which exemplar goes where on the (one) photo: a regions image,
            :class:`~swatch.regions.Regions` or ``[1, K, H, W]`` weights; or
        masks: one grayscale mask file per exemplar. Either is read and checked before any
            fine-tuning and constrains the result as ``config.regions`` says
            (:mod:`swatch.regions`); a photo with regions is never streamed.
        on_step: called with ``(step, loss)`` after each fine-tune step.
        on_tile: called with ``(done, total)`` tiles of the network's inference.
        on_progress: called with ``(done, total)`` bands of the patch method.
        on_photo: called with ``(index, count)`` before each photo's transfer.
        on_regions: called with the :class:`~swatch.regions.Regions` read, before any
            fine-tuning (its ``reading`` says which colour became which exemplar).
        options: settings applied on top of ``config`` with
            :meth:`TransferConfig.updated <swatch.transfer_config.TransferConfig.updated>`
            (``method="net"``, ``iterations=50``, ``seed=3``, ``tile=256``, ...).

    Every result carries an ``assignment`` and a ``confidence`` map (:mod:`swatch.regions`),
    and records the config in ``info["transfer_config"]`` (:meth:`TransferConfig.to_dict`).

    Raises:
        ParameterError: a bad option or an empty ``photos``, before any work.
    """
    cfg = _config(config, options)
    _check_device(cfg.device)
    runtime = resolve_runtime(cfg.runtime, cfg.device)
    photos = _checked_photos(photos)
    timings: dict[str, float] = {}
    # A method that honours regions while matching streams a photo with regions too (they are
    # read at the preview's size and resampled band by band); for the others the regions
    # correct the whole result at once, so such a photo is read whole.
    with_regions = regions is not None or bool(masks)
    kind = method_class(cfg.method)
    streams = kind.streams and (not with_regions or kind.constrains_regions)
    stream = cfg.stream_pixels if streams else None
    source = _photo_rows(photos[0], cfg.gamma, stream)
    linear, ex, info = _load_inputs(
        photos[0] if source is None else source,
        exemplars,
        cfg.exposure,
        cfg.gamma,
        timings,
        cfg.normal_convention,
    )
    t = time.perf_counter()
    if with_regions and len(photos) > 1:
        raise ParameterError(
            "regions",
            f"describe one photo, got {len(photos)} photos",
            fix="transfer each photo with its own regions in a separate call",
        )
    user = load_regions(regions, masks, n_exemplars=len(ex), size=tuple(linear.shape[-2:]))
    if user is not None:
        timings["regions_read_s"] = time.perf_counter() - t
        if on_regions is not None:
            on_regions(user)
    info["method"] = cfg.method
    info["transfer_config"] = cfg.to_dict()
    runner = method_class(cfg.method)(
        MethodOptions(
            device=cfg.device,
            settings={
                "finetune_config": cfg.finetune,
                "do_finetune": cfg.do_finetune,
                "weights": cfg.weights,
                "init": cfg.init,
                "keep_pretrained_normals": cfg.keep_pretrained_normals,
                "tile": cfg.tile,
                "overlap": cfg.overlap,
                "tile_batch": cfg.tile_batch,
                "runtime": runtime,
                "patch_config": cfg.patch,
            },
            on_step=on_step,
            on_tile=on_tile,
            on_progress=on_progress,
        )
    )
    # Recorded for every method (which exemplars are flat); the net acts on it.
    keeps_pretrained_normals(ex, cfg.keep_pretrained_normals, cfg.init, cfg.method, info)
    runner.prepare(ex, info, timings)
    if runner.history is not None and len(photos) > 1:
        info["finetune"]["shared_by_photos"] = len(photos)
    # Copied now: a caller may add to the first result's info before the next photo is read.
    shared = copy.deepcopy(
        {k: v for k, v in info.items() if k not in ("photo_size", "exposure", "streamed")}
    )
    shared_timings = {k: v for k, v in timings.items() if k != "load_s"}
    for i, photo in enumerate(photos):
        if i > 0:
            timings = dict(shared_timings)
            t = time.perf_counter()
            source = _photo_rows(photo, cfg.gamma, stream)
            linear = _as_photo(photo, cfg.gamma) if source is None else source
            linear, exposure_info = _correct_exposure(linear, ex, cfg.exposure)
            timings["load_s"] = time.perf_counter() - t
            info = {**copy.deepcopy(shared), **exposure_info}
        if on_photo is not None:
            on_photo(i, len(photos))
        info["timings"] = timings
        if source is not None:
            allowed = None
            if user is not None:  # read at the preview's size (linear is the preview)
                allowed = allowed_exemplars(user, (source.height, source.width))
            out = runner.run_streamed(source, info["exposure"]["gain"], info, timings, allowed)
            streamed = StreamedMaps(source.height, source.width, out.rows)
            result = TransferResult(None, info, runner.model, runner.history, linear, streamed)
            # The assignment of a streamed photo is made at its preview size.
            yield _finish(result, ex, user, cfg.regions, out)
            continue
        allowed = None
        if user is not None and runner.constrains_regions:
            allowed = allowed_exemplars(user)
        out = runner.run(linear, info, timings, allowed)
        result = TransferResult(out.svbrdf, info, runner.model, runner.history, linear)
        yield _finish(result, ex, user, cfg.regions, out)


def _config(config: TransferConfig | None, options: dict) -> TransferConfig:
    """``config`` (or the defaults) with ``options`` applied."""
    if config is not None and not isinstance(config, TransferConfig):
        raise ParameterError(
            "config",
            f"must be a TransferConfig, got {type(config).__name__}",
            fix="pass config=TransferConfig(...)",
        )
    base = config or TransferConfig()
    return base.updated(**options) if options else base


def _checked_photos(photos) -> list:
    """The photos as a list; a missing file after the first fails now, not after fine-tuning."""
    photos = list(photos)
    if not photos:
        raise ParameterError("photos", "holds no photo", fix="pass at least one photo")
    for p in photos[1:]:
        if not isinstance(p, torch.Tensor) and not Path(p).is_file():
            raise SwatchError("no such file", path=p, fix="check the path")
    return photos


def _finish(
    result: TransferResult,
    ex: list[Svbrdf],
    user: Regions | None,
    rcfg: RegionConfig,
    out: MethodOutput,
) -> TransferResult:
    """Constrain the result by the user's regions (unless the method did) and attach what swatch
    decided where (``assignment``, ``confidence``, ``info["regions"]``)."""
    from swatch import regions as reg

    t = time.perf_counter()
    info = result.info
    result.source = out.source
    if user is not None:
        info["regions"] = {"user": user.to_dict(), "config": rcfg.to_dict()}
        if out.constrained:
            info["regions"]["constraint"] = "matching"
        else:
            result.svbrdf, matched = reg.match_region_statistics(result.svbrdf, ex, user, rcfg)
            info["regions"] |= {"constraint": "statistics", "matched": matched}
    # Measured on the demo wall (docs/decisions.md, "How the assignment is decided"): what a
    # method copied from is truer than the result's map statistics, and for the network the
    # nearest exemplar by appearance is.
    if result.source is not None:
        index, confidence = reg.vote_assignment(result.source, len(ex))
        source = f"{info['method']} source"
    else:
        near = reg.appearance_source(result.photo, ex)
        index, confidence = reg.vote_assignment(near, len(ex), size=tuple(result.photo.shape[-2:]))
        source = "appearance"
    if user is not None:
        index, confidence = reg.apply_user_regions(index, confidence, user)
        source += "+user"
    result.assignment, result.confidence = index, confidence
    info.setdefault("regions", {}).update(
        {
            "assignment_from": source,
            "exemplar_area": reg.area_fractions(index, len(ex)),
            "palette": [list(c) for c in reg.PALETTE[: len(ex)]],
        }
    )
    info["timings"]["regions_s"] = time.perf_counter() - t
    return result


def _check_device(device: str) -> None:
    """A CUDA device is only refused here, where it is used: a config naming one may be read
    back on a machine without one."""
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ParameterError(
            "device",
            f"{device} was asked for but no CUDA GPU is available",
            fix="use device='cpu'",
        )


def _load_inputs(
    photo,
    exemplars,
    exposure: str | float,
    gamma: float | None,
    timings: dict,
    normal_convention: str = "auto",
) -> tuple[torch.Tensor, list[Svbrdf], dict]:
    """The linear, exposure-corrected photo, the exemplars, and their part of the info."""
    from swatch.images import PhotoRows

    t = time.perf_counter()
    linear = photo if isinstance(photo, PhotoRows) else _as_photo(photo, gamma)
    ex = _as_exemplars(exemplars, normal_convention)
    linear, info = _correct_exposure(linear, ex, exposure)
    timings["load_s"] = time.perf_counter() - t
    return linear, ex, {"exemplars": len(ex), **info}


def _correct_exposure(linear, ex: list[Svbrdf], exposure: str | float) -> tuple[torch.Tensor, dict]:
    """The photo times its exposure gain, clipped to [0, 1], and the info that records it.

    A :class:`~swatch.images.PhotoRows` (a streamed photo) keeps its rows on file: the gain
    comes from the same pixels as for the whole photo, and what is returned is a downsampled
    corrected photo for the previews (the tiles are corrected as they are read).
    """
    from swatch.images import PhotoRows

    if isinstance(linear, PhotoRows):
        return _correct_streamed_exposure(linear, ex, exposure)
    gain = exposure_gain(exposure, linear, ex)
    info = {
        "photo_size": [int(linear.shape[3]), int(linear.shape[2])],
        "exposure": {"mode": str(exposure), "gain": gain, "ev": math.log2(gain)},
    }
    return (linear * gain).clamp(0, 1), info


def _photo_rows(photo, gamma: float | None, stream_pixels: int | None):
    """The photo as :class:`~swatch.images.PhotoRows` when it is a file above ``stream_pixels``."""
    if stream_pixels is None or isinstance(photo, torch.Tensor):
        return None
    from swatch.images import PhotoRows, open_photo

    src = open_photo(photo, gamma=gamma)
    if not isinstance(src, PhotoRows) or src.height * src.width <= stream_pixels:
        return None  # float photos, and small ones, take the whole-image path
    _check_photo_size(src.height, src.width, photo)
    return src


def _correct_streamed_exposure(source, ex: list[Svbrdf], exposure) -> tuple[torch.Tensor, dict]:
    h, w = source.height, source.width
    # photo_luminance reads every (H // 512)-th row and (W // 512)-th column: read just those.
    sy, sx = max(1, h // 512), max(1, w // 512)
    gain = exposure_gain(exposure, source.rows(np.arange(0, h, sy))[..., ::sx], ex)
    f = max(1, -(-max(h, w) // PREVIEW_PHOTO_SIDE))
    small = (source.rows(np.arange(0, h, f))[..., ::f] * gain).clamp(0, 1)
    info = {
        "photo_size": [w, h],
        "exposure": {"mode": str(exposure), "gain": gain, "ev": math.log2(gain)},
        "streamed": True,
    }
    return small, info


def transfer(photo, exemplars, config: TransferConfig | None = None, **options) -> Svbrdf:
    """Python API: ``swatch.transfer(photo, [exemplar, ...], iterations=..., seed=...) -> Svbrdf``.

    ``photo`` is a path or a linear ``[1, 3, H, W]`` tensor; exemplars are material folders,
    ``.glb``/``.gltf``/``.mtlx``/``.usd*`` files, ``.zip`` archives, strip PNGs or
    :class:`Svbrdf` objects. ``config`` holds the options
    (:class:`~swatch.transfer_config.TransferConfig`, default: its defaults); keyword
    ``options`` change single settings on top of it (:meth:`TransferConfig.updated
    <swatch.transfer_config.TransferConfig.updated>`: ``method``, ``iterations``, ``seed``,
    ``normal_convention``, ``patch_size``, ...), and the callbacks and ``regions``/``masks``
    of :func:`iter_transfer` pass through.
    """
    return run_transfer(photo, exemplars, config, **options).svbrdf


def transfer_many(
    photos, exemplars, config: TransferConfig | None = None, **options
) -> list[Svbrdf]:
    """Python API: one fine-tune on the exemplars, then one material per photo.

    Same arguments as :func:`transfer`; the result is in the order of ``photos``. For large
    batches, :func:`iter_transfer` yields the results one at a time instead of holding all.
    """
    return [r.svbrdf for r in iter_transfer(photos, exemplars, config, **options)]


def save_transfer(
    result: TransferResult,
    output: str | Path,
    *,
    bits: int = 8,
    force: bool = False,
    metadata: dict | None = None,
    started: float | None = None,
) -> Path:
    """Write a transfer's material folder: the maps, previews, ``assignment.png`` and
    ``confidence.png`` (:mod:`swatch.regions`) and ``material.json``.

    The folder is staged and renamed into place (:func:`swatch.outputs.staged_folder`), so a
    failure leaves no half-written folder.

    Args:
        result: what :func:`run_transfer` or :func:`iter_transfer` returned.
        output: the material folder to write.
        bits: bits per channel of the maps, 8 or 16.
        force: replace an existing folder.
        metadata: extra provenance merged into ``result.info`` (command line, paths, seed).
        started: a :func:`time.perf_counter` value; records ``timings.total_s`` from it.

    Returns:
        The folder.
    """
    import json

    from swatch.materials import save_material, save_material_rows
    from swatch.outputs import staged_folder
    from swatch.regions import write_region_outputs
    from swatch.result_previews import write_previews

    if bits not in (8, 16):
        raise ParameterError("bits", f"must be 8 or 16, got {bits}", fix="use bits=8")
    info = result.info
    info.update(metadata or {})
    output = Path(output)
    with staged_folder(output, force) as staged:
        if result.streamed is not None:  # a large photo: inferred while its maps are written
            m = result.streamed
            small = save_material_rows(
                m.rows(), staged, m.height, m.width, bits=bits, metadata=info
            )
            info["previews"] = write_previews(staged, result.photo, small)
        else:
            save_material(result.svbrdf, staged, bits=bits, metadata=info)
            info["previews"] = write_previews(staged, result.photo, result.svbrdf)
        if result.assignment is not None:
            paths = info.get("exemplar_paths") or []
            info.setdefault("regions", {})["files"] = write_region_outputs(
                staged,
                result.assignment,
                result.confidence,
                n_exemplars=info.get("exemplars"),
                names=[Path(p).name for p in paths],
            )
        if started is not None:
            info["timings"]["total_s"] = time.perf_counter() - started
        meta_path = staged / "material.json"
        doc = json.loads(meta_path.read_text())
        doc["metadata"] = info
        meta_path.write_text(json.dumps(doc, indent=2, default=str))
    return output
