"""On-site capture (paper §3.1): a close-up *flash* photo → an exemplar SVBRDF.

The flash network (Deschaintre 2018 scene: light collocated with the camera) predicts the maps;
``refine`` then optimises them by differentiable rendering against the photo — a few hundred
Adam steps on L1 of log renders, anchored to the network's prediction and lightly smoothed, so
the result explains the photo without drifting from the prior.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import torch
import torch.nn.functional as F

from swatch.color import log_encode
from swatch.errors import ParameterError, SwatchError
from swatch.maps import Svbrdf, normalize
from swatch.net.weights import load_weights, shipped_weights
from swatch.render.scenes import render_flash_input

CAPTURE_SIZE = 256


@dataclass
class CaptureResult:
    svbrdf: Svbrdf
    info: dict = field(default_factory=dict)


def prepare_flash_photo(photo: torch.Tensor, size: int = CAPTURE_SIZE) -> torch.Tensor:
    """Centre-crop to a square (the flash highlight stays centred) and resample to ``size``."""
    if size <= 0 or size % 256:  # 0 and negatives pass the modulo and crash in resampling
        raise SwatchError(
            f"--size must be a positive multiple of 256, got {size}",
            fix="use --size 256 (the flash network's training size) or 512",
        )
    h, w = photo.shape[-2:]
    s = min(h, w)
    top, left = (h - s) // 2, (w - s) // 2
    sq = photo[..., top : top + s, left : left + s]
    if s == size:
        return sq
    mode = "area" if s > size else "bilinear"
    kw = {} if mode == "area" else {"align_corners": False}
    return F.interpolate(sq, size=(size, size), mode=mode, **kw).clamp(0, 1)


def flash_render(svbrdf: Svbrdf) -> torch.Tensor:
    """Noise-free, unquantised flash render (what refinement compares against the photo)."""
    return render_flash_input(svbrdf, None, augment=False, noise=False, bits=None)


def photo_error(svbrdf: Svbrdf, photo: torch.Tensor) -> float:
    """RMSE between the flash re-render and the photo, both sRGB-encoded."""
    from swatch.color import linear_to_srgb

    a = linear_to_srgb(flash_render(svbrdf).clamp(0, 1))
    b = linear_to_srgb(photo.clamp(0, 1))
    return math.sqrt(float(((a - b) ** 2).mean()))


def _logit(x: torch.Tensor) -> torch.Tensor:
    x = x.clamp(1e-4, 1 - 1e-4)
    return torch.log(x / (1 - x))


def refine(
    svbrdf: Svbrdf,
    photo: torch.Tensor,
    steps: int = 300,
    lr: float = 0.02,
    prior_weight: float = 0.1,
    smooth_weight: float = 0.05,
) -> Svbrdf:
    """Optimise the maps so their flash render matches ``photo`` (both linear ``[1,3,H,W]``)."""
    init = svbrdf.detach()
    nz = init.normal[:, 2:3].clamp_min(0.05)
    params = {
        "slope": (init.normal[:, 0:2] / nz).clone().requires_grad_(),
        "diffuse": _logit(init.diffuse).clone().requires_grad_(),
        "roughness": _logit(init.roughness).clone().requires_grad_(),
        "specular": _logit(init.specular).clone().requires_grad_(),
    }
    opt = torch.optim.Adam(params.values(), lr=lr)
    target = torch.log(photo.clamp(0, 1) + 0.01)

    def current() -> Svbrdf:
        s = params["slope"]
        n = normalize(torch.cat([s, torch.ones_like(s[:, :1])], 1))
        return Svbrdf(
            n,
            torch.sigmoid(params["diffuse"]),
            torch.sigmoid(params["roughness"]),
            torch.sigmoid(params["specular"]),
        )

    def tv(t: torch.Tensor) -> torch.Tensor:
        return (t[..., 1:, :] - t[..., :-1, :]).abs().mean() + (
            t[..., :, 1:] - t[..., :, :-1]
        ).abs().mean()

    for _ in range(steps):
        m = current()
        render = torch.log(flash_render(m).clamp(0, 1) + 0.01)
        loss = (render - target).abs().mean()
        loss = loss + prior_weight * sum(
            (getattr(m, k) - getattr(init, k)).abs().mean()
            for k in ("normal", "diffuse", "roughness", "specular")
        )
        loss = loss + smooth_weight * (tv(m.roughness) + tv(m.specular))
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    return current().detach()


def capture(
    photo,
    *,
    weights=None,
    refine_steps: int = 0,
    size: int = CAPTURE_SIZE,
    gamma: float | None = None,
    ev: float = 0.0,
) -> CaptureResult:
    """Flash photo (path or linear ``[1,3,H,W]``) → exemplar SVBRDF, optionally refined."""
    from swatch.images.photo import load_photo
    from swatch.pipeline import MIN_PHOTO_SIDE
    from swatch.transfer_config import MAX_EXPOSURE_EV

    t0 = time.perf_counter()
    if not abs(ev) <= MAX_EXPOSURE_EV:  # NaN or a typo: 2**ev overflows or blanks the photo
        raise ParameterError(
            "ev", f"must be a number within ±{MAX_EXPOSURE_EV:g}, got {ev}", fix="use ev=0"
        )
    linear = photo if isinstance(photo, torch.Tensor) else load_photo(photo, gamma=gamma)
    if min(linear.shape[-2:]) < MIN_PHOTO_SIDE:  # upsampling a few pixels invents a material
        raise SwatchError(
            f"flash photo is {linear.shape[-1]}x{linear.shape[-2]} px, too small to hold a texture",
            path=None if isinstance(photo, torch.Tensor) else photo,
            fix=f"pass a close-up of at least {MIN_PHOTO_SIDE} px on each side",
        )
    linear = prepare_flash_photo((linear * 2.0**ev).clamp(0, 1), size)
    path = weights if weights is not None else shipped_weights("flash")
    model, winfo = load_weights(path)
    if winfo.get("scene") not in (None, "flash"):
        raise SwatchError(
            f"these weights were trained on the {winfo.get('scene')!r} scene, not flash",
            path=path,
            fix="use weights/flash.safetensors (the default) for capture",
        )
    with torch.no_grad():
        pred = model.predict(log_encode(linear))
    info = {
        "weights": {"path": str(path), "sha256": winfo.get("sha256"), "steps": winfo.get("steps")},
        "size": size,
        "ev": ev,
        "photo_rmse_network": photo_error(pred, linear),
    }
    if refine_steps > 0:
        pred = refine(pred, linear, steps=refine_steps)
        info["refine_steps"] = refine_steps
        info["photo_rmse_refined"] = photo_error(pred, linear)
    info["seconds"] = time.perf_counter() - t0
    return CaptureResult(pred, info)
