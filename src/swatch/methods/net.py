"""The paper's method (``--method net``): guided fine-tuning of the pre-trained network.

The ambient prior (or other weights) is fine-tuned once on augmented renders of the exemplars
(:mod:`swatch.train.finetune`), then run over each photo in PyTorch or ONNX Runtime
(:mod:`swatch.net.runtime`): in one pass over the whole photo when it fits
(:data:`WHOLE_IMAGE_PIXELS`; the network reads the whole photo as context), otherwise tile by
tile (:mod:`swatch.tiling`); photos too large to hold are inferred one row of tiles at a time
while their maps are written. Where every exemplar's normals are flat, the output keeps the
pre-trained network's normals (Deschaintre et al. 2020, §4).
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from swatch.color import log_encode
from swatch.errors import ParameterError
from swatch.maps import Svbrdf
from swatch.methods.base import MethodOutput, TransferMethod, register
from swatch.train.finetune import finetune

# A flat exemplar normal map: mean tilt below this many degrees (paper §4: such exemplars make
# the fine-tuned net output flat normals; use the pre-trained net's normals instead).
FLAT_NORMAL_DEGREES = 1.5

# With ``inference="auto"`` a photo whose network input (padded up to multiples of 256) has at
# most this many pixels is predicted in one pass; larger photos are tiled. It is the CLI's
# streaming threshold (``pipeline.STREAM_PIXELS``): one pass of the compact net in ONNX Runtime
# over 2048² peaked at 3.0 GB of RSS (tiles: 0.9 GB) in a third of the tiles' CPU time; memory
# grows by about 0.62 GB per megapixel (docs/decisions.md).
WHOLE_IMAGE_PIXELS = 2048 * 2048
INFERENCE_MODES = ("auto", "whole", "tiles")


def check_inference(mode: str) -> None:
    if mode not in INFERENCE_MODES:
        raise ParameterError(
            "inference",
            f"must be auto, whole or tiles, got {mode!r}",
            fix="use inference='auto' (one pass when the photo fits, tiles above)",
        )


def resolve_inference(mode: str, height: int, width: int) -> str:
    """``"whole"`` or ``"tiles"`` for a ``height × width`` photo.

    ``"auto"`` is ``"whole"`` when the padded photo has at most :data:`WHOLE_IMAGE_PIXELS`
    pixels (:func:`swatch.tiling.whole_image_pixels`): one pass lets the network read the whole
    photo as context, which tiles cut off, and costs less than overlapping tiles.

    Raises:
        ParameterError: ``mode`` is not auto, whole or tiles.
    """
    from swatch.tiling import whole_image_pixels

    check_inference(mode)
    if mode != "auto":
        return mode
    return "whole" if whole_image_pixels(height, width) <= WHOLE_IMAGE_PIXELS else "tiles"


def onnx_any_size_predictor(model: torch.nn.Module) -> Callable[[torch.Tensor], Svbrdf]:
    """``predict(batch) -> Svbrdf`` running ``model`` in ONNX Runtime on inputs of any height
    and width (multiples of 256), for the whole-image pass; the same runner options as
    :func:`swatch.net.runtime.onnx_predictor`."""
    import io
    import warnings

    from swatch.net import runtime as rt

    rt._quiet_onnxruntime()
    import onnxruntime as ort

    buf = io.BytesIO()
    was_training = model.training
    model.eval()
    try:
        with warnings.catch_warnings():  # the exporter's notes on instance norm and shapes
            warnings.simplefilter("ignore")
            axes = {0: "batch", 2: "height", 3: "width"}
            torch.onnx.export(
                model,
                (torch.zeros(1, 3, 256, 256),),
                buf,
                input_names=["x"],
                output_names=["y"],
                dynamic_axes={"x": axes, "y": axes},
                dynamo=False,
                opset_version=17,
            )
    finally:
        model.train(was_training)
    options = getattr(ort, rt._RUNNER + "Options")()
    options.intra_op_num_threads = torch.get_num_threads()
    options.inter_op_num_threads = 1
    options.log_severity_level = 3
    runner = getattr(ort, "Inference" + rt._RUNNER)(
        buf.getvalue(), options, providers=["CPUExecutionProvider"]
    )

    def predict(batch: torch.Tensor) -> Svbrdf:
        x = batch.detach().to("cpu", torch.float32).contiguous().numpy()
        (y,) = runner.run(["y"], {"x": x})
        return Svbrdf.from_network(torch.from_numpy(y))

    return predict


def whole_image_predictor(
    model: torch.nn.Module, runtime: str = "auto", device: str = "cpu"
) -> Callable[[torch.Tensor], Svbrdf]:
    """The predictor of the whole-image pass in the chosen runtime (any input size)."""
    from swatch.net.runtime import resolve_runtime

    if resolve_runtime(runtime, device) == "onnx":
        return onnx_any_size_predictor(model)
    return model.predict


def check_init(init: str) -> None:
    if init not in ("prior", "random"):
        raise ParameterError(
            "init", f"must be prior or random, got {init!r}", fix="use init='prior'"
        )


def load_network(weights: str | Path | None, init: str, seed: int, device: str):
    """The ambient prior (or ``weights``), or a randomly initialised net of the same preset;
    ``(model, info)``."""
    from swatch.net.unet import SvbrdfUNet
    from swatch.net.weights import file_sha256, load_weights, shipped_weights

    path = Path(weights) if weights is not None else shipped_weights("ambient")
    check_init(init)
    model, info = load_weights(path, device=device)
    info = {**info, "path": str(path), "sha256": info.get("sha256") or file_sha256(path)}
    if init == "random":
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            model = SvbrdfUNet(model.config).to(device).eval()
        info = {"init": "random", "net": model.config.to_dict(), "preset_of": str(path)}
    return model, info


def mean_normal_tilt_degrees(svbrdf: Svbrdf) -> float:
    return float(torch.rad2deg(torch.acos(svbrdf.normal[:, 2].clamp(-1, 1))).mean())


def resolve_keep_pretrained_normals(
    mode: bool | str, n_flat: int, n_exemplars: int, init: str = "prior"
) -> bool:
    """Whether the output takes its normals from the pre-trained net instead of the fine-tuned one.

    Fine-tuning on exemplars whose normals are all flat teaches the net to draw no relief, even
    where the photo shows it; the prior still reads relief from shading, so with ``"auto"`` its
    normals are kept exactly when every exemplar is flat (Deschaintre et al. 2020, §4) and the
    net starts from the prior (a random init has no relief to keep).

    Args:
        mode: ``True``/``"on"``, ``False``/``"off"``, or ``"auto"``.
        n_flat: how many exemplars have flat normals.
        n_exemplars: how many exemplars there are.
        init: ``"prior"`` or ``"random"``.

    Raises:
        ValueError: ``mode`` is none of these.
    """
    if isinstance(mode, str):
        key = mode.lower()
        if key not in ("auto", "on", "off"):
            raise ValueError(
                f"keep_pretrained_normals must be True, False, 'auto', 'on' or 'off', got {mode!r}"
            )
        if key != "auto":
            return key == "on"
        return init == "prior" and n_exemplars > 0 and n_flat == n_exemplars
    if isinstance(mode, bool):
        return mode
    raise ValueError(f"keep_pretrained_normals must be a bool or 'auto', got {mode!r}")


def keeps_pretrained_normals(
    ex: list[Svbrdf], mode: bool | str, init: str, method: str, info: dict
) -> bool:
    """Whether the output keeps the pre-trained net's normals; records why in ``info``."""
    flat = [i for i, e in enumerate(ex) if mean_normal_tilt_degrees(e) < FLAT_NORMAL_DEGREES]
    keep = resolve_keep_pretrained_normals(mode, len(flat), len(ex), init)
    info["keep_pretrained_normals"] = {
        "mode": str(mode).lower(),
        "kept": keep,
        "flat_exemplars": [i + 1 for i in flat],
    }
    if flat and not keep and method == "net":
        info["hint"] = (
            f"exemplar(s) {[i + 1 for i in flat]} have flat normals: consider keep_pretrained_normals='on'"
        )
    return keep


@dataclass
class _Predictors:
    """Predictors of the fine-tuned net and of the prior (when its normals are kept) in the
    chosen runtime, for tiles or for the whole-image pass."""

    predict: Callable[[torch.Tensor], Svbrdf]
    base_predict: Callable[[torch.Tensor], Svbrdf] | None


@register
class NetMethod(TransferMethod):
    """Guided fine-tuning of the pre-trained network (the paper's method).

    Settings (``options.settings``): ``finetune_config``, ``do_finetune``, ``weights``,
    ``init``, ``keep_pretrained_normals``, ``tile``, ``overlap``, ``tile_batch``, ``runtime``,
    and ``inference`` (``"auto"`` when absent: one pass over photos that fit
    :data:`WHOLE_IMAGE_PIXELS`, tiles above; ``"whole"``; ``"tiles"``). ``tile`` and
    ``overlap`` apply to tiled photos only; streamed photos are always tiled.
    """

    name = "net"
    streams = True

    def prepare(self, exemplars: list[Svbrdf], info: dict, timings: dict) -> None:
        from swatch.net.unet import PRESETS

        super().prepare(exemplars, info, timings)
        s, device = self.options.settings, self.options.device
        check_inference(s.get("inference", "auto"))
        cfg = s["finetune_config"]
        if "keep_pretrained_normals" not in info:
            keeps_pretrained_normals(
                exemplars, s["keep_pretrained_normals"], s["init"], self.name, info
            )
        keep = info["keep_pretrained_normals"]["kept"]
        model, winfo = load_network(s["weights"], s["init"], cfg.seed, device)
        info["weights"] = {
            k: winfo.get(k) for k in ("path", "sha256", "init", "scene", "steps") if k in winfo
        }
        info["preset"] = next(
            (k for k, v in PRESETS.items() if v == model.config), f"ngf{model.config.ngf}"
        )
        pretrained = copy.deepcopy(model) if keep else None
        if s["do_finetune"] and cfg.iterations > 0:
            self.history = self._finetune(model, exemplars, cfg, info, timings)
        else:
            info["finetune"] = None
        self.model = model.eval()
        self.pretrained = None if pretrained is None else pretrained.eval()
        info["runtime"] = s["runtime"]
        # Built on first use, once per kind of inference: each is an ONNX export of its own.
        self._predictors: dict[str, _Predictors] = {}

    def _finetune(self, model, exemplars, cfg, info: dict, timings: dict):
        """Fine-tune ``model`` in place and record the run in ``info["finetune"]``."""
        t = time.perf_counter()
        device = self.options.device
        history = finetune(
            model, [e.to(device) for e in exemplars], cfg, on_step=self.options.on_step
        )
        timings["finetune_s"] = time.perf_counter() - t
        info["finetune"] = {
            **cfg.to_dict(),
            "final_loss": history.losses[-1] if history.losses else None,
            "skipped_steps": history.skipped_steps,
            "rollbacks": history.rollbacks,
        }
        if history.rollbacks:
            info.setdefault("notices", []).append(
                f"fine-tuning collapsed at step(s) {history.rollbacks}; resumed from the last "
                "healthy snapshot at half the learning rate"
            )
        return history

    def predictors(self, mode: str, timings: dict | None = None) -> _Predictors:
        """The predictors for ``"tiles"`` or ``"whole"``, built (and timed as ``export_s``) on
        first use."""
        from swatch.net.runtime import predictor

        if mode not in self._predictors:
            t = time.perf_counter()
            s, device = self.options.settings, self.options.device
            nets = [self.model] + ([] if self.pretrained is None else [self.pretrained])
            if mode == "whole":
                made = [whole_image_predictor(net, s["runtime"], device) for net in nets]
            else:
                made = [predictor(net, s["tile"], s["runtime"], device) for net in nets]
            self._predictors[mode] = _Predictors(made[0], made[1] if len(made) > 1 else None)
            if timings is not None:
                timings["export_s"] = timings.get("export_s", 0.0) + time.perf_counter() - t
        return self._predictors[mode]

    def run(self, photo, info, timings, allowed=None) -> MethodOutput:
        from swatch.tiling import predict_tiled, predict_whole

        s = self.options.settings
        mode = resolve_inference(s.get("inference", "auto"), *photo.shape[-2:])
        info["inference"] = mode
        p = self.predictors(mode, timings)
        t = time.perf_counter()
        encoded = log_encode(photo).to(self.options.device)
        if mode == "whole":

            def infer(predict, on_tile=None):
                return predict_whole(predict, encoded, on_tile=on_tile)
        else:

            def infer(predict, on_tile=None):
                tiling = (s["tile"], s["overlap"], s["tile_batch"])
                return predict_tiled(predict, encoded, *tiling, on_tile=on_tile)

        svbrdf = infer(p.predict, self.options.on_tile)
        if p.base_predict is not None:
            svbrdf.normal = infer(p.base_predict).normal
            info["normals_from"] = "pretrained"
        timings["inference_s"] = time.perf_counter() - t
        return MethodOutput(svbrdf=svbrdf)

    def run_streamed(
        self, source, gain: float, info: dict, timings: dict, allowed=None
    ) -> MethodOutput:
        from swatch.tiling import blend_rows

        s, device = self.options.settings, self.options.device
        p = self.predictors("tiles", timings)
        info["inference"] = "tiles"  # a streamed photo is never held whole
        if p.base_predict is not None:
            info["normals_from"] = "pretrained"

        def predict(batch: torch.Tensor) -> Svbrdf:
            out = p.predict(batch)
            if p.base_predict is not None:  # blending is per channel: swapping per tile is same
                out.normal = p.base_predict(batch).normal
            return out

        def encoded_rows(index: np.ndarray) -> torch.Tensor:
            return log_encode((source.rows(index) * gain).clamp(0, 1)).to(device)

        def rows(progress: Callable[[int, int], None] | None = None):
            t = time.perf_counter()
            yield from blend_rows(
                predict,
                encoded_rows,
                source.height,
                source.width,
                s["tile"],
                s["overlap"],
                s["tile_batch"],
                on_tile=progress or self.options.on_tile,
            )
            timings["inference_s"] = time.perf_counter() - t

        return MethodOutput(rows=rows)
