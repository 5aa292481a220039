"""Checkpoints of a pre-training run (safetensors + JSON, never pickle) and weights files
made from them."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import torch
from safetensors.torch import load_file, save_file

from swatch.errors import SwatchError
from swatch.net.unet import SvbrdfUNet
from swatch.net.weights import save_weights
from swatch.outputs import staged_file
from swatch.train.pretrain.config import PretrainConfig


def _checkpoint_paths(run: Path) -> tuple[Path, Path]:
    return run / "checkpoint.safetensors", run / "checkpoint.json"


def save_checkpoint(
    run: Path, model: SvbrdfUNet, opt: torch.optim.Optimizer, step: int, extra: dict
) -> None:
    """Model + Adam moments + RNG state in safetensors, scalars in JSON; both written atomically.

    The JSON is written last and names the step, so a crash between the two writes leaves the
    previous JSON pointing at a file that already holds a newer step — detected on load.
    """
    tensors = {f"model/{k}": v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    params = [p for g in opt.param_groups for p in g["params"]]
    scalars = {}
    for i, p in enumerate(params):
        st = opt.state.get(p, {})
        for key, val in st.items():
            if torch.is_tensor(val) and val.ndim > 0:
                tensors[f"optim/{i}/{key}"] = val.detach().cpu().contiguous()
            else:
                scalars[f"{i}/{key}"] = float(val)
    tensors["rng/torch"] = torch.get_rng_state()
    if next(model.parameters()).is_cuda:  # dropout draws from the GPU's generator there
        tensors["rng/cuda"] = torch.cuda.get_rng_state()
    tensors["meta/step"] = torch.tensor([step], dtype=torch.int64)
    st_path, js_path = _checkpoint_paths(run)
    with staged_file(st_path, force=True, what="the checkpoint") as tmp:
        save_file(tensors, tmp)
    info = {"step": step, "optim_scalars": scalars, "lr": opt.param_groups[0]["lr"], **extra}
    with staged_file(js_path, force=True, what="the checkpoint") as tmp:
        tmp.write_text(json.dumps(info, indent=2))


def load_checkpoint(run: Path, model: SvbrdfUNet, opt: torch.optim.Optimizer) -> dict:
    st_path, js_path = _checkpoint_paths(run)
    if not st_path.exists() or not js_path.exists():
        raise SwatchError(
            "no checkpoint to resume from", path=run, fix="run without --resume to start fresh"
        )
    info = json.loads(js_path.read_text())
    tensors = load_file(str(st_path))
    if int(tensors["meta/step"][0]) != info["step"]:
        raise SwatchError("checkpoint tensors and JSON disagree on the step", path=st_path)
    model.load_state_dict({k[6:]: v for k, v in tensors.items() if k.startswith("model/")})
    params = [p for g in opt.param_groups for p in g["params"]]
    for i, p in enumerate(params):
        st = {}
        for k, v in tensors.items():
            if k.startswith(f"optim/{i}/"):
                st[k.split("/", 2)[2]] = v.to(p.device)
        for k, v in info["optim_scalars"].items():
            idx, key = k.split("/", 1)
            if int(idx) == i:
                st[key] = torch.tensor(v)
        if st:
            opt.state[p] = st
    torch.set_rng_state(tensors["rng/torch"])
    if "rng/cuda" in tensors and next(model.parameters()).is_cuda:
        torch.cuda.set_rng_state(tensors["rng/cuda"])
    return info


def weights_from_checkpoint(
    run: str | Path, out: str | Path, half: bool = False, metadata: dict | None = None
) -> Path:
    """Write the network of a run's latest checkpoint as a weights file (e.g. to ship it)."""
    run = Path(run)
    cfg = PretrainConfig.from_yaml(run / "config.yaml")
    st_path, js_path = _checkpoint_paths(run)
    if not st_path.exists():
        raise SwatchError("run has no checkpoint yet", path=run)
    info = json.loads(js_path.read_text())
    tensors = load_file(str(st_path))
    model = SvbrdfUNet(cfg.net)
    model.load_state_dict({k[6:]: v for k, v in tensors.items() if k.startswith("model/")})
    meta = {
        "scene": cfg.scene,
        "preset": cfg.preset,
        "steps": info["step"],
        "loss_ema": info.get("loss_ema"),
        "pretrain_config": asdict(cfg),
        **(metadata or {}),
    }
    return save_weights(model, out, metadata=meta, half=half)
