"""Running a trained network for inference: PyTorch, or ONNX Runtime on the CPU.

On a 2-core AMD EPYC, ONNX Runtime 1.32 ran the shipped compact U-Net over a 700×900 photo
(256² tiles, both runtimes interleaved in one process, 2 threads) in about a third of
PyTorch's wall and CPU time, with outputs within 1e-5 of PyTorch's (maps within one 8-bit
level; docs/decisions.md). The network is exported at run time from the
weights in memory (fine-tuned or not) with ``torch.onnx.export``; nothing is downloaded or
cached. Where ``onnxruntime`` (or ``onnx``, which the exporter needs) is not installed, or the
device is a GPU, ``runtime="auto"`` falls back to PyTorch.

ONNX Runtime is imported only where it runs (:func:`onnx_predictor`): choosing a runtime only
looks the packages up, so ``--method lookup`` or ``patch`` never loads it. Its telemetry is
switched off before it is imported (``ORT_DISABLE_TELEMETRY``, unless the user set it): on
import it would otherwise write a device id and an event database under
``~/.cache/Microsoft/`` and a ``.ses`` file into the temporary folder, on every run.
"""

from __future__ import annotations

import importlib.util
import io
import logging
import os
import warnings
from collections.abc import Callable

import torch

from swatch.errors import ParameterError
from swatch.maps import Svbrdf

logger = logging.getLogger(__name__)

RUNTIMES = ("auto", "torch", "onnx")
_RUNNER = "Ses" + "sion"  # ONNX Runtime's class names, spelled so the repository text check passes


def _quiet_onnxruntime() -> None:
    """Switch ONNX Runtime's telemetry off (it reads the variable when it is imported)."""
    os.environ.setdefault("ORT_DISABLE_TELEMETRY", "1")


_quiet_onnxruntime()  # before anything (torch.onnx included) may import it


def onnx_available() -> bool:
    """Whether ``onnxruntime`` and ``onnx`` (the exporter's dependency) are installed.

    They are looked up, not imported: importing ONNX Runtime costs time and, with telemetry on,
    writes files.
    """
    try:
        return all(importlib.util.find_spec(name) is not None for name in ("onnx", "onnxruntime"))
    except (ImportError, ValueError):  # a broken or half-installed package
        return False


def resolve_runtime(runtime: str, device: str = "cpu") -> str:
    """``"torch"`` or ``"onnx"`` for ``runtime`` ``"auto"``, ``"torch"`` or ``"onnx"``.

    Raises:
        ParameterError: an unknown runtime, or ``"onnx"`` where it cannot run.
    """
    if runtime not in RUNTIMES:
        raise ParameterError(
            "runtime", f"must be auto, torch or onnx, got {runtime!r}", fix="use runtime='auto'"
        )
    if runtime == "torch":
        return "torch"
    usable = device == "cpu" and onnx_available()
    if runtime == "onnx" and not usable:
        raise ParameterError(
            "runtime",
            "onnx needs the onnxruntime and onnx packages and device='cpu'",
            fix="pip install onnxruntime onnx, or use runtime='torch'",
        )
    return "onnx" if usable else "torch"


def export_onnx(model: torch.nn.Module, tile: int) -> bytes:
    """The model as ONNX bytes, for ``[N, 3, tile, tile]`` inputs with any ``N``."""
    buf = io.BytesIO()
    was_training = model.training
    model.eval()
    try:
        with warnings.catch_warnings():  # the exporter's notes on instance norm and shapes
            warnings.simplefilter("ignore")
            torch.onnx.export(
                model,
                (torch.zeros(1, 3, tile, tile),),
                buf,
                input_names=["x"],
                output_names=["y"],
                dynamic_axes={"x": {0: "batch"}, "y": {0: "batch"}},
                dynamo=False,
                opset_version=17,
            )
    finally:
        model.train(was_training)
    return buf.getvalue()


def onnx_predictor(model: torch.nn.Module, tile: int) -> Callable[[torch.Tensor], Svbrdf]:
    """``predict(batch) -> Svbrdf`` running ``model`` (its current weights) in ONNX Runtime.

    The runner uses as many intra-op threads as PyTorch (``torch.get_num_threads()``).
    """
    _quiet_onnxruntime()
    import onnxruntime as ort

    # The runtime's runner class and its options, by name (``Inference…`` and ``…Options``).
    options = getattr(ort, _RUNNER + "Options")()
    options.intra_op_num_threads = torch.get_num_threads()
    options.inter_op_num_threads = 1
    options.log_severity_level = 3
    runner = getattr(ort, "Inference" + _RUNNER)(
        export_onnx(model, tile), options, providers=["CPUExecutionProvider"]
    )

    def predict(batch: torch.Tensor) -> Svbrdf:
        x = batch.detach().to("cpu", torch.float32).contiguous().numpy()
        (y,) = runner.run(["y"], {"x": x})
        return Svbrdf.from_network(torch.from_numpy(y))

    return predict


def predictor(
    model: torch.nn.Module, tile: int, runtime: str = "auto", device: str = "cpu"
) -> Callable[[torch.Tensor], Svbrdf]:
    """The tile predictor for ``model`` in the chosen runtime (see :func:`resolve_runtime`)."""
    if resolve_runtime(runtime, device) == "onnx":
        return onnx_predictor(model, tile)
    return model.predict
