"""swatch.net.runtime: ONNX Runtime is loaded only to run, and writes nothing when it is."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

pytest.importorskip("onnxruntime")
pytest.importorskip("onnx")

_SCRIPT = textwrap.dedent(
    """
    import sys
    import torch
    from swatch.net.runtime import onnx_predictor, resolve_runtime
    from swatch.net.unet import NetConfig, SvbrdfUNet

    assert resolve_runtime("auto") == "onnx"
    assert "onnxruntime" not in sys.modules, "choosing a runtime imported onnxruntime"
    torch.set_num_threads(1)
    predict = onnx_predictor(SvbrdfUNet(NetConfig(ngf=4)).eval(), 256)
    predict(torch.zeros(1, 3, 256, 256))
    assert "onnxruntime" in sys.modules
    print("ok")
    """
)


def test_onnxruntime_is_imported_only_to_run_and_writes_no_files(tmp_path):
    home, tmp = tmp_path / "home", tmp_path / "tmp"
    home.mkdir()
    tmp.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "ORT_DISABLE_TELEMETRY"}
    env.update(HOME=str(home), TMPDIR=str(tmp), XDG_CACHE_HOME=str(home / ".cache"))
    env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)
    run = subprocess.run(
        [sys.executable, "-c", _SCRIPT], env=env, capture_output=True, text=True, timeout=300
    )
    assert run.returncode == 0 and run.stdout.strip() == "ok", run.stderr[-2000:]
    written = sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*") if p.is_file())
    # Without the opt-out: home/.cache/Microsoft/DeveloperTools/.onnxruntime/{deviceid,
    # onnxruntime.db} and tmp/.ses.
    assert written == [], written
