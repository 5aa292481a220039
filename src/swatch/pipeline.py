"""Guided material transfer end to end (paper Fig. 2): photo + exemplars → large SVBRDF.

1. decode the photo to linear, correct its exposure against the exemplars (``--exposure``);
2. fine-tune the pre-trained ambient network on augmented renders of the exemplars;
3. run it tile by tile over the whole photo and blend (:mod:`swatch.tiling`);
4. optionally take the normals from the pre-trained network instead (paper §4).

:func:`transfer` is the Python API; :func:`run_transfer` returns the details the CLI writes
into ``material.json``.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import torch

from swatch.defaults import DEFAULT_TTA
from swatch.errors import SwatchError
from swatch.images import log_encode
from swatch.maps import Svbrdf, luminance
from swatch.methods import METHODS
from swatch.methods.lookup import nearest_colour_lookup
from swatch.methods.patch import PatchConfig, patch_transfer
from swatch.net.unet import PRESETS, SvbrdfUNet
from swatch.net.weights import file_sha256, load_weights, shipped_weights
from swatch.render.scenes import render_input
from swatch.tiling import predict_tiled
from swatch.train.finetune import FinetuneConfig, FinetuneHistory, finetune, shrink_perturb
from swatch.tta import dihedral_predict, dihedral_transforms

# A flat exemplar normal map: mean tilt below this many degrees (paper §4: such exemplars make
# the fine-tuned net output flat normals; use the pre-trained net's normals instead).
FLAT_NORMAL_DEGREES = 1.5
# Photos above this many pixels are refused (16k × 16k); memory is flat but time is not.
MAX_PIXELS = 16384 * 16384
# Below this many pixels on a side a "photo" holds no texture to transfer (a 1x1 file is a
# placeholder or a mistake, not a surface); refuse it instead of writing a 1-pixel material.
MIN_PHOTO_SIDE = 8
MAX_EXPOSURE_GAIN = 16.0
MAX_EXPOSURE_EV = 16.0  # an explicit --exposure EV beyond this is a typo, not a photo


@dataclass
class TransferResult:
    svbrdf: Svbrdf
    info: dict = field(default_factory=dict)
    model: SvbrdfUNet | None = None
    history: FinetuneHistory | None = None
    photo: torch.Tensor | None = None  # the linear, exposure-corrected photo the net saw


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
    """The linear gain for ``--exposure auto|none|EV``."""
    if isinstance(mode, int | float) or (isinstance(mode, str) and mode not in ("auto", "none")):
        try:
            ev = float(mode)
        except ValueError:
            raise SwatchError(
                f"--exposure must be auto, none or a number of EV, got {mode!r}"
            ) from None
        # NaN would reach the network and surface as a confusing "NaN in the normal map" error;
        # beyond ±16 EV 2**ev overflows or turns the photo black or white.
        if not abs(ev) <= MAX_EXPOSURE_EV:
            raise SwatchError(
                f"--exposure must be auto, none or a number of EV within ±{MAX_EXPOSURE_EV:g}, "
                f"got {mode!r}",
                fix="use --exposure auto, or e.g. --exposure -1",
            )
        return 2.0**ev
    if mode == "none":
        return 1.0
    gain = exemplar_reference_luminance(exemplars) / max(photo_luminance(photo), 1e-6)
    return float(min(max(gain, 1 / MAX_EXPOSURE_GAIN), MAX_EXPOSURE_GAIN))


def mean_normal_tilt_degrees(svbrdf: Svbrdf) -> float:
    return float(torch.rad2deg(torch.acos(svbrdf.normal[:, 2].clamp(-1, 1))).mean())


def load_network(
    weights: str | Path | None, init: str, seed: int, device: str
) -> tuple[SvbrdfUNet, dict]:
    """The ambient prior (or ``--weights``), or a randomly initialised net of the same preset."""
    path = Path(weights) if weights is not None else shipped_weights("ambient")
    if init not in ("prior", "random"):
        raise SwatchError(f"--init must be prior or random, got {init!r}")
    model, info = load_weights(path, device=device)
    info = {**info, "path": str(path), "sha256": info.get("sha256") or file_sha256(path)}
    if init == "random":
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            model = SvbrdfUNet(model.config).to(device).eval()
        info = {"init": "random", "net": model.config.to_dict(), "preset_of": str(path)}
    return model, info


def _as_exemplars(exemplars) -> list[Svbrdf]:
    from swatch.materials import load_exemplars

    out: list[Svbrdf] = []
    for e in exemplars:
        if isinstance(e, Svbrdf):
            out.extend(e.index(i) for i in range(e.batch))
        else:
            out.extend(load_exemplars(e))
    if not out:
        raise SwatchError(
            "no exemplars given", fix="pass at least one -e EXEMPLAR (material folder or strip PNG)"
        )
    return out


def _as_photo(photo, gamma: float | None) -> torch.Tensor:
    from swatch.images import load_photo

    t = photo if isinstance(photo, torch.Tensor) else load_photo(photo, gamma=gamma)
    if t.ndim == 3:
        t = t.unsqueeze(0)
    if t.ndim != 4 or t.shape[:2] != (1, 3):
        raise SwatchError(f"photo must be [1, 3, H, W], got {list(t.shape)}")
    if min(t.shape[2], t.shape[3]) < MIN_PHOTO_SIDE:
        raise SwatchError(
            f"photo is {t.shape[3]}x{t.shape[2]} px, too small to hold a texture",
            path=None if isinstance(photo, torch.Tensor) else photo,
            fix=f"pass a photo of at least {MIN_PHOTO_SIDE} px on each side",
        )
    if t.shape[2] * t.shape[3] > MAX_PIXELS:
        raise SwatchError(
            f"photo is {t.shape[3]}x{t.shape[2]} px, above the {MAX_PIXELS // 10**6} MP limit",
            path=None if isinstance(photo, torch.Tensor) else photo,
            fix="downscale it first",
        )
    if not torch.isfinite(t).all():
        raise SwatchError(
            "photo contains NaN or infinite values",
            path=None if isinstance(photo, torch.Tensor) else photo,
            fix="replace them with finite values",
        )
    return t


def run_transfer(
    photo,
    exemplars,
    *,
    finetune_config: FinetuneConfig | None = None,
    do_finetune: bool = True,
    tile: int = 512,
    overlap: int = 256,
    tile_batch: int = 1,
    tta: int = DEFAULT_TTA,
    device: str = "cpu",
    keep_pretrained_normals: bool = False,
    exposure: str | float = "auto",
    init: str = "prior",
    method: str = "net",
    weights: str | Path | None = None,
    gamma: float | None = None,
    on_step: Callable[[int, float], None] | None = None,
    on_tile: Callable[[int, int], None] | None = None,
    patch_config: PatchConfig | None = None,
    on_progress: Callable[[int, int], None] | None = None,
) -> TransferResult:
    """Transfer the exemplars' reflectance onto the photo; see module docstring.

    ``method`` is ``net`` (fine-tune and run the network), ``lookup`` or ``patch``
    (:mod:`swatch.methods`; ``patch_config`` and ``on_progress`` are for ``patch``).
    """
    from swatch.tiling import check_tiling

    cfg = finetune_config or FinetuneConfig()
    cfg.check()
    if not math.isfinite(cfg.exemplar_scale):  # NaN/inf pass cfg.check() and crash in cropping
        raise SwatchError(
            f"--exemplar-scale must be a positive finite number, got {cfg.exemplar_scale}",
            fix="use 1 when the photo and the exemplars have the same pixel scale",
        )
    check_tiling(tile, overlap)
    # Checked here, not only in predict_tiled, so a bad value fails before minutes of fine-tuning.
    if tile_batch < 1:
        raise SwatchError(f"--tile-batch must be >= 1, got {tile_batch}", fix="use --tile-batch 1")
    dihedral_transforms(tta)  # fails early on a bad --tta
    if gamma is not None and not gamma > 0:
        raise SwatchError(
            f"--gamma must be a positive number, got {gamma}", fix="use --gamma 2.2 or leave it out"
        )
    if method not in METHODS:
        raise SwatchError(f"--method must be net, lookup or patch, got {method!r}")
    pcfg = patch_config or PatchConfig()
    if method == "patch":
        try:
            pcfg.check()
        except ValueError as e:
            raise SwatchError(f"patch settings: {e}") from None
    if device != "cpu" and not (device == "cuda" or device.startswith("cuda:")):
        # torch would accept "meta" or "mps" here and fail later with a traceback.
        raise SwatchError(f"--device must be cpu or cuda, got {device!r}", fix="use --device cpu")
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise SwatchError(
            "--device cuda was asked for but no CUDA GPU is available", fix="use --device cpu"
        )
    timings: dict[str, float] = {}
    t = time.perf_counter()
    linear = _as_photo(photo, gamma)
    ex = _as_exemplars(exemplars)
    gain = exposure_gain(exposure, linear, ex)
    linear = (linear * gain).clamp(0, 1)
    timings["load_s"] = time.perf_counter() - t
    info: dict = {
        "photo_size": [int(linear.shape[3]), int(linear.shape[2])],
        "exemplars": len(ex),
        "exposure": {"mode": str(exposure), "gain": gain, "ev": math.log2(gain)},
        "method": method,
    }
    flat = [i for i, e in enumerate(ex) if mean_normal_tilt_degrees(e) < FLAT_NORMAL_DEGREES]
    if flat and not keep_pretrained_normals and method == "net":
        info["hint"] = (
            f"exemplar(s) {[i + 1 for i in flat]} have flat normals: consider --keep-pretrained-normals"
        )
    if method == "lookup":
        t = time.perf_counter()
        svbrdf = nearest_colour_lookup(linear, ex)
        timings["lookup_s"] = time.perf_counter() - t
        info["timings"] = timings
        return TransferResult(svbrdf, info, photo=linear)
    if method == "patch":
        t = time.perf_counter()
        found: dict = {}
        try:
            svbrdf = patch_transfer(linear, ex, pcfg, on_progress=on_progress, info=found)
        except ValueError as e:  # e.g. an exemplar smaller than the patch
            raise SwatchError(f"--method patch: {e}") from None
        timings["patch_s"] = time.perf_counter() - t
        info["patch"] = {**pcfg.to_dict(), **found}
        info["timings"] = timings
        return TransferResult(svbrdf, info, photo=linear)

    model, winfo = load_network(weights, init, cfg.seed, device)
    info["weights"] = {
        k: winfo.get(k) for k in ("path", "sha256", "init", "scene", "steps") if k in winfo
    }
    info["preset"] = next(
        (k for k, v in PRESETS.items() if v == model.config), f"ngf{model.config.ngf}"
    )
    pretrained = copy.deepcopy(model) if keep_pretrained_normals else None
    history = None
    if do_finetune and cfg.iterations > 0:
        t = time.perf_counter()
        if init == "prior":
            shrink_perturb(model, cfg.prior_shrink, cfg.prior_perturb, cfg.seed)
        history = finetune(
            model,
            [e.to(device) for e in ex],
            cfg,
            on_step=on_step,
            photo_shape=(int(linear.shape[2]), int(linear.shape[3])),
            photo=linear.to(device),
        )
        timings["finetune_s"] = time.perf_counter() - t
        info["finetune"] = {
            **cfg.to_dict(),
            "final_loss": history.losses[-1] if history.losses else None,
            "clipped_steps": history.clipped_steps,
            "skipped_steps": history.skipped_steps,
            "rollbacks": history.rollbacks,
        }
        if history.rollbacks:
            info.setdefault("notices", []).append(
                f"fine-tuning collapsed at step(s) {history.rollbacks}; resumed from the last "
                "healthy snapshot at half the learning rate"
            )
        if history.photo_light is not None:
            info["finetune"]["photo_light_position"] = history.photo_light
            info["finetune"]["final_photo_loss"] = history.photo_losses[-1]
    else:
        info["finetune"] = None
    model.eval()
    encoded = log_encode(linear).to(device)
    t = time.perf_counter()
    predict = dihedral_predict(model.predict, tta)
    svbrdf = predict_tiled(predict, encoded, tile, overlap, tile_batch, on_tile=on_tile)
    info["tta"] = tta
    if pretrained is not None:
        base_predict = dihedral_predict(pretrained.eval().predict, tta)
        base = predict_tiled(base_predict, encoded, tile, overlap, tile_batch)
        svbrdf.normal = base.normal
        info["normals_from"] = "pretrained"
    timings["inference_s"] = time.perf_counter() - t
    info["timings"] = timings
    return TransferResult(svbrdf, info, model, history, linear)


def transfer(photo, exemplars, **kwargs) -> Svbrdf:
    """Python API: ``swatch.transfer(photo, [exemplar, ...], iterations=..., seed=...) -> Svbrdf``.

    ``photo`` is a path or a linear ``[1, 3, H, W]`` tensor; exemplars are material folders,
    strip PNGs or :class:`Svbrdf` objects. Fine-tuning options (``iterations``, ``seed``,
    ``augment``, ``exemplar_scale``, ``lr``) go into :class:`FinetuneConfig`; the rest are
    :func:`run_transfer`'s keywords.
    """
    ft_keys = set(FinetuneConfig.__dataclass_fields__)
    ft = {k: kwargs.pop(k) for k in list(kwargs) if k in ft_keys}
    cfg = FinetuneConfig(**ft)
    return run_transfer(photo, exemplars, finetune_config=cfg, **kwargs).svbrdf
