"""Network weights on disk: ``name.safetensors`` + ``name.json`` (config, provenance).

No pickle anywhere: safetensors holds tensors only, the JSON sidecar holds the architecture
(:class:`NetConfig`), what it was trained on and a code version. Loading checks the config and
every shape, and fails with one clear line otherwise.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from swatch.errors import SwatchError
from swatch.net.unet import NetConfig, SvbrdfUNet
from swatch.outputs import staged_file

WEIGHTS_DIR = Path(__file__).resolve().parents[3] / "weights"
FORMAT_VERSION = 1


def sidecar_path(path: Path) -> Path:
    return Path(path).with_suffix(".json")


def file_sha256(path: str | Path, chunk: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


def save_weights(
    model: SvbrdfUNet,
    path: str | Path,
    metadata: dict | None = None,
    half: bool = False,
) -> Path:
    """Write ``path`` (.safetensors) and its JSON sidecar atomically.

    Args:
        half: store fp16 (halves the file; check the metrics before shipping it).
    """
    path = Path(path)
    state = {k: v.detach().contiguous().cpu() for k, v in model.state_dict().items()}
    if half:
        state = {k: v.half() if v.is_floating_point() else v for k, v in state.items()}
    # A full disk or a read-only folder is one line, and leaves no partial file.
    with staged_file(path, force=True, what="the weights") as tmp:
        save_file(state, tmp)
    info = {
        "format_version": FORMAT_VERSION,
        "net": model.config.to_dict(),
        "dtype": "float16" if half else "float32",
        "sha256": file_sha256(path),
        **(metadata or {}),
    }
    try:
        with staged_file(sidecar_path(path), force=True, what="the weights sidecar") as tmp:
            tmp.write_text(json.dumps(info, indent=2))
    except SwatchError:
        path.unlink(missing_ok=True)  # tensors without their sidecar cannot be loaded
        raise
    return path


def read_sidecar(path: str | Path) -> dict:
    side = sidecar_path(Path(path))
    if not side.exists():
        raise SwatchError(
            "weights sidecar is missing",
            path=side,
            fix="keep the .json next to the .safetensors file",
        )
    try:
        return json.loads(side.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise SwatchError(
            f"weights sidecar is not valid JSON ({e.msg if hasattr(e, 'msg') else e})",
            path=side,
            fix="restore the .json saved with these weights",
        ) from None


def load_weights(
    path: str | Path,
    expect: NetConfig | None = None,
    device: str | torch.device = "cpu",
) -> tuple[SvbrdfUNet, dict]:
    """Build the network described by the sidecar and load its tensors.

    Args:
        expect: if given, the sidecar's config must equal it (e.g. fine-tuned weights of
            another preset are refused).

    Returns:
        ``(model in eval mode, sidecar dict)``.
    """
    path = Path(path)
    if not path.exists():
        raise SwatchError(
            "weights file not found",
            path=path,
            fix="pass --weights with an existing .safetensors file",
        )
    info = read_sidecar(path)
    try:
        config = NetConfig(**info["net"])
    except (KeyError, TypeError) as e:
        raise SwatchError(
            f"weights sidecar has no valid 'net' config ({e})",
            path=sidecar_path(path),
            fix="restore the .json saved with these weights",
        ) from None
    if expect is not None and config != expect:
        raise SwatchError(
            f"weights are for ngf={config.ngf}, expected ngf={expect.ngf}",
            path=path,
            fix="use weights trained for the same preset",
        )
    try:
        state = load_file(str(path), device="cpu")
    except (SafetensorError, OSError, ValueError) as e:
        raise SwatchError(
            f"weights file is corrupt or truncated ({e})",
            path=path,
            fix="re-download or re-train it",
        ) from None
    model = SvbrdfUNet(config)
    own = model.state_dict()
    missing = sorted(set(own) - set(state))
    extra = sorted(set(state) - set(own))
    if missing or extra:
        raise SwatchError(
            f"weights do not match the network: {len(missing)} missing and {len(extra)} unexpected tensors"
            + (f" (e.g. {(missing or extra)[0]})" if missing or extra else ""),
            path=path,
            fix="use the .json sidecar saved with these weights, or weights of a swatch network",
        )
    for k, v in state.items():
        if v.shape != own[k].shape:
            # Typically a sidecar of another preset (ngf) next to these tensors.
            raise SwatchError(
                f"tensor {k} has shape {list(v.shape)}, expected {list(own[k].shape)} for the "
                f"ngf={config.ngf} network its sidecar describes",
                path=path,
                fix="use the .json sidecar saved with these weights (same preset)",
            )
        if not torch.isfinite(v).all():
            raise SwatchError(
                f"tensor {k} contains NaN or inf",
                path=path,
                fix="re-train or re-download the weights",
            )
    model.load_state_dict({k: v.float() for k, v in state.items()})
    return model.to(device).eval(), info


def shipped_weights(kind: str) -> Path:
    """Path of a shipped network: ``kind`` is ``ambient`` (transfer prior) or ``flash`` (capture)."""
    if kind not in ("ambient", "flash"):
        raise SwatchError(f"unknown shipped network {kind!r} — use ambient or flash")
    path = WEIGHTS_DIR / f"{kind}.safetensors"
    if not path.exists():
        raise SwatchError(
            "shipped weights are missing",
            path=path,
            fix="reinstall from a full checkout (weights/ is part of the repository) or pass --weights",
        )
    return path
