"""Writing materials in the swatch layout, atomically: :func:`save_material` and, for materials
that arrive in row strips, :func:`save_material_rows`.

Files: ``normal.png`` ((n+1)/2, OpenGL), ``diffuse.png`` and ``specular.png`` (sRGB),
``roughness.png`` (linear gray), ``basecolor.png`` (sRGB) and ``metallic.png`` (linear gray)
from :func:`swatch.maps.diffuse_specular_to_metal_rough`, and the ``material.json`` sidecar
(docs/design.md §2.6). Everything is written into a temporary folder beside the target and
renamed into place, so no half-written folder is ever left behind. Reading is
:mod:`swatch.readers`' job.
"""

from __future__ import annotations

import contextlib
import functools
import json
import logging
import os
import queue
import threading
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_EXCEPTION, ThreadPoolExecutor, wait
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from swatch.color import linear_to_srgb
from swatch.errors import SwatchError
from swatch.images.encode import encode_image, image_format
from swatch.maps import Svbrdf, diffuse_specular_to_metal_rough, encode_normal
from swatch.outputs import check_output_path, staged_folder
from swatch.readers.names import FORMAT_NAME, FORMAT_VERSION, SIDECAR

logger = logging.getLogger(__name__)


def _sidecar_json(svbrdf: Svbrdf | tuple[int, int], bits: int, metadata: dict | None) -> dict:
    height, width = svbrdf if isinstance(svbrdf, tuple) else (svbrdf.height, svbrdf.width)
    files = {
        "normal.png": {
            "map": "normal",
            "colorspace": "linear",
            "encoding": "(n+1)/2",
            "convention": "opengl",
        },
        "diffuse.png": {"map": "diffuse", "colorspace": "srgb"},
        "specular.png": {"map": "specular", "colorspace": "srgb"},
        "roughness.png": {
            "map": "roughness",
            "colorspace": "linear",
            "meaning": "perceptual r, GGX alpha = r^2",
        },
        "basecolor.png": {
            "map": "basecolor",
            "colorspace": "srgb",
            "derived": "diffuse_specular_to_metal_rough",
        },
        "metallic.png": {
            "map": "metallic",
            "colorspace": "linear",
            "derived": "diffuse_specular_to_metal_rough",
        },
    }
    return {
        "format": FORMAT_NAME,
        "format_version": FORMAT_VERSION,
        "width": width,
        "height": height,
        "bits": bits,
        "normal_convention": "opengl",
        "model": "diffuse-specular: f_d = rho_d (1 - rho_s) / pi, Cook-Torrance GGX specular",
        "files": files,
        "metadata": dict(metadata or {}),
    }


def save_material(
    svbrdf: Svbrdf,
    path: str | os.PathLike,
    force: bool = False,
    bits: int = 8,
    metadata: dict | None = None,
) -> Path:
    """Write a material in the swatch layout, atomically.

    Files: ``normal.png`` ((n+1)/2, OpenGL), ``diffuse.png`` and ``specular.png`` (sRGB),
    ``roughness.png`` (linear gray), ``basecolor.png`` (sRGB) and ``metallic.png`` (linear gray)
    from :func:`swatch.maps.diffuse_specular_to_metal_rough`, and ``material.json``.
    Everything is written into a temporary folder beside ``path`` and renamed into place; with
    ``force`` an existing folder is moved aside, replaced, then deleted.

    Args:
        svbrdf: a batch-1 material.
        path: the output folder.
        force: replace an existing folder.
        bits: 8 or 16 bits per channel.
        metadata: JSON-serialisable provenance (command, seed, weights hash ...) stored under
            ``"metadata"`` in ``material.json``.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Example:
        >>> save_material(Svbrdf.constant(1, 8, 8), "out_material")  # doctest: +SKIP
    """
    path = Path(path)
    if not isinstance(svbrdf, Svbrdf):
        raise SwatchError(f"save_material needs an Svbrdf, got {type(svbrdf).__name__}")
    if svbrdf.batch != 1:
        raise SwatchError(
            f"save_material writes one material, got a batch of {svbrdf.batch}",
            path=path,
            fix="save each one with svbrdf.index(i)",
        )
    if metadata is not None and not isinstance(metadata, dict):
        raise SwatchError(f"metadata must be a dict, got {type(metadata).__name__}", path=path)
    image_format(path / "normal.png", bits)  # checks bits
    check_output_path(path, force, what="folder", replaces=SIDECAR)
    sv = svbrdf.detach().to("cpu", torch.float32).validate(source=str(path))
    sidecar = json.dumps(_sidecar_json(sv, bits, metadata), indent=2, default=str)
    images = _map_images(sv)
    with staged_folder(path, force, what="the material") as tmp:
        tmp.mkdir()

        def write(name: str) -> None:
            with open(tmp / name, "wb") as fh:
                encode_image(images[name], fh, "PNG", bits)

        with _map_encoders() as pool:
            _all_done(pool, [functools.partial(write, name) for name in images])
        (tmp / SIDECAR).write_text(sidecar + "\n", encoding="utf-8")
    logger.info("wrote %s (%dx%d, %d-bit)", path, sv.width, sv.height, bits)
    return path


def _map_encoders() -> ThreadPoolExecutor:
    """Threads that encode the six maps side by side, as many as torch may use.

    zlib and Pillow's PNG encoder release the GIL, so on 2 cores a 2048² material is written
    1.6× faster than one map after another (docs/benchmarks.md).
    """
    return ThreadPoolExecutor(max(1, min(len(_MAP_CHANNELS), torch.get_num_threads())))


def _all_done(pool: ThreadPoolExecutor, calls: list[Callable[[], None]]) -> None:
    """Run ``calls`` on ``pool`` and wait for them; the first failure (or Ctrl-C) stops the rest.

    Each call first checks a shared stop flag, and a failing call sets it before its thread
    can take the next one: so once one write fails, no further write begins — however late
    the waiting thread learns of it (on a loaded machine that can be after every queued job has
    started). A Ctrl-C in the waiting thread sets the flag and cancels what has not started.
    Calls already running finish (the pool's exit waits for them); then the error is re-raised.
    """
    stop = threading.Event()

    def guarded(call: Callable[[], None]) -> None:
        if stop.is_set():
            return
        try:
            call()
        except BaseException:
            stop.set()
            raise

    jobs = [pool.submit(guarded, call) for call in calls]
    try:
        wait(jobs, return_when=FIRST_EXCEPTION)
        for job in jobs:
            if job.done() and job.exception() is not None:
                raise job.exception()
        for job in jobs:
            job.result()
    except BaseException:
        stop.set()
        for job in jobs:
            job.cancel()
        raise


def _write_levels(writer, image: torch.Tensor, bits: int) -> None:
    from swatch.images.encode import image_levels

    writer.write(image_levels(image, bits))


def _map_images(sv: Svbrdf) -> dict[str, torch.Tensor]:
    """The six stored images ``[C, H, W]`` (encoded, in [0, 1]) of a batch-1 material."""
    base, metal = diffuse_specular_to_metal_rough(sv.diffuse, sv.specular)
    return {
        "normal.png": encode_normal(sv.normal)[0],
        "diffuse.png": linear_to_srgb(sv.diffuse)[0],
        "specular.png": linear_to_srgb(sv.specular)[0],
        "roughness.png": sv.roughness[0],
        "basecolor.png": linear_to_srgb(base)[0],
        "metallic.png": metal[0],
    }


def _read_ahead(items: Iterator) -> Iterator:
    """``items``, each made on another thread while the previous one is used (one ahead).

    A streamed material's next strip is computed (numba, faiss and torch release the GIL)
    while this thread encodes the last one. A failure on either side stops both: the maker's
    exception is raised here; when this side stops first, the maker finishes the item in hand,
    closes ``items`` and ends.
    """
    box: queue.Queue = queue.Queue(maxsize=1)
    stop = threading.Event()
    end = object()

    def hand_over(entry) -> bool:
        while not stop.is_set():
            try:
                box.put(entry, timeout=0.05)
                return True
            except queue.Full:
                continue
        return False

    def make() -> None:
        try:
            for item in items:
                if not hand_over((None, item)):
                    break
            else:
                hand_over((None, end))
        except BaseException as error:  # raised again on the reading side
            hand_over((error, None))
        finally:
            close = getattr(items, "close", None)
            if close is not None:
                close()

    maker = threading.Thread(target=make, name="swatch-strips", daemon=True)
    maker.start()
    try:
        while True:
            error, item = box.get()
            if error is not None:
                raise error
            if item is end:
                return
            yield item
    finally:
        stop.set()
        maker.join()


# A streamed material keeps a box-downsampled copy of at most this many pixels on a side, for
# previews and renders.
STREAM_PREVIEW_SIDE = 1024
_MAP_CHANNELS = {"normal.png": 3, "diffuse.png": 3, "specular.png": 3, "roughness.png": 1}
_MAP_CHANNELS |= {"basecolor.png": 3, "metallic.png": 1}


def save_material_rows(
    rows: Iterator[tuple[int, np.ndarray]],
    path: str | os.PathLike,
    height: int,
    width: int,
    force: bool = False,
    bits: int = 8,
    metadata: dict | Callable[[], dict] | None = None,
    preview_side: int = STREAM_PREVIEW_SIDE,
) -> Svbrdf:
    """Write a material that arrives in row strips (:func:`swatch.tiling.blend_rows`), atomically.

    The same files as :func:`save_material` (maps decode to the same levels), written strip by
    strip through :class:`swatch.images.png.PngStripWriter`, so memory is one strip of each map
    whatever the size: a 16k² material never exists whole, in memory or on disk as floats.

    Args:
        rows: ``(y0, block)`` pairs, top to bottom without gaps; ``block`` is a float32
            ``[10, h, width]`` array (normal, diffuse, roughness, specular) that its maker
            leaves alone once yielded: the next pair is made, on another thread, while this
            one is written.
        path: the output folder.
        height: the material's height.
        width: the material's width.
        force: replace an existing folder.
        bits: 8 or 16 bits per channel.
        metadata: provenance for ``material.json``, or a function giving it once every row is
            written (so it can hold the inference time).
        preview_side: the long side of the returned copy.

    Returns:
        A box-downsampled copy of the material (long side at most ``preview_side``) for
        previews.
    """
    from swatch.images.png import PngStripWriter
    from swatch.tiling import BoxDownsampler

    path = Path(path)
    image_format(path / "normal.png", bits)  # checks bits
    check_output_path(path, force, what="folder", replaces=SIDECAR)
    factor = max(1, -(-max(height, width) // preview_side))
    small = BoxDownsampler(10, height, width, factor)
    with staged_folder(path, force, what="the material") as tmp:
        tmp.mkdir()
        with contextlib.ExitStack() as stack:
            pool = stack.enter_context(_map_encoders())
            writers = {
                name: PngStripWriter(
                    stack.enter_context(open(tmp / name, "wb")), width, height, c, bits
                )
                for name, c in _MAP_CHANNELS.items()
            }
            expected = 0
            ahead = stack.enter_context(contextlib.closing(_read_ahead(rows)))
            for y0, block in ahead:
                if y0 != expected or block.shape[0] != 10 or block.shape[2] != width:
                    raise ValueError(
                        f"rows must come top to bottom as [10, h, {width}] blocks; got rows from "
                        f"{y0} (expected {expected}), shape {list(block.shape)}"
                    )
                t = torch.from_numpy(block).unsqueeze(0)
                sv = Svbrdf(t[:, 0:3], t[:, 3:6], t[:, 6:7], t[:, 7:10])
                sv.validate(source=str(path))
                # Each writer appends to its own file, so the six may run side by side.
                _all_done(
                    pool,
                    [
                        functools.partial(_write_levels, writers[name], img, bits)
                        for name, img in _map_images(sv).items()
                    ],
                )
                small.add(y0, block)
                expected = y0 + block.shape[1]
            for w in writers.values():
                w.close()
        meta = metadata() if callable(metadata) else metadata
        sidecar = json.dumps(_sidecar_json((height, width), bits, meta), indent=2, default=str)
        (tmp / SIDECAR).write_text(sidecar + "\n", encoding="utf-8")
    logger.info("wrote %s (%dx%d, %d-bit, streamed)", path, width, height, bits)
    t = torch.from_numpy(small.result()).unsqueeze(0)
    out = Svbrdf(t[:, 0:3], t[:, 3:6], t[:, 6:7], t[:, 7:10])
    out.normal = F.normalize(out.normal, dim=1)
    return out
