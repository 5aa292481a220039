"""Resuming a killed ``swatch evaluate``: each finished material × seed is kept at once in
``.<output>.cases/`` beside the report (its rows, curves and grid), under a key of everything its
numbers depend on (material, seed, protocol, weights, fine-tune defaults and the source of the
package). A run started again with the same arguments reuses those cases and runs only the rest.
"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

from swatch.eval.config import EvalConfig
from swatch.outputs import write_bytes


def case_name(material: str | Path, seed: int) -> str:
    """The report's key of one material × seed (``per_material``, ``convergence``, grid names)."""
    return f"{Path(material).name}_s{seed}"


def finetune_defaults() -> dict:
    """FinetuneConfig's defaults as nested JSON values (conditions override some, e.g.
    no_augment)."""
    from swatch.train.finetune import FinetuneConfig

    return json.loads(json.dumps(FinetuneConfig().to_dict()))


def weights_hashes(cfg) -> dict[str, str | None]:
    """SHA-256 of the networks a run used, so stale results can be told from fresh ones."""
    from swatch.errors import SwatchError
    from swatch.net.weights import file_sha256, shipped_weights

    out: dict[str, str | None] = {}
    for kind, given in (("ambient", cfg.weights), ("flash", cfg.flash_weights)):
        try:
            out[kind] = file_sha256(given or shipped_weights(kind))
        except (OSError, SwatchError):
            out[kind] = None
    return out


def source_sha256() -> str:
    """SHA-256 of the package's Python source: a cached case made by other code is not reused."""
    import hashlib

    import swatch

    h = hashlib.sha256()
    root = Path(swatch.__file__).parent
    for f in sorted(root.rglob("*.py")):
        h.update(str(f.relative_to(root)).encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()


def case_key(material: str | Path, seed: int, cfg: EvalConfig, context: dict) -> str:
    """The cache key of one material × seed: what its numbers depend on, not what only changes
    the wall time or the other tasks (``seeds``, ``jobs``)."""
    import hashlib

    protocol = {k: v for k, v in asdict(cfg).items() if k not in ("seeds", "jobs")}
    doc = {
        "material": str(Path(material).resolve()),
        "seed": seed,
        "protocol": protocol,
        **context,
    }
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:16]


def cache_paths(cache: Path, material: str | Path, seed: int, key: str) -> tuple[Path, Path]:
    stem = f"{case_name(material, seed)}-{key}"
    return cache / f"{stem}.json", cache / f"{stem}.png"


def load_cached(result_path: Path, grid_path: Path):
    """A finished case's ``(rows, curves)``, or None if absent or unreadable (then rerun)."""
    if not (result_path.is_file() and grid_path.is_file()):
        return None
    try:
        doc = json.loads(result_path.read_text())
        return doc["rows"], doc["curves"]
    except (OSError, ValueError, KeyError, TypeError):
        return None


def save_case(result_path: Path, rows: dict, curves: dict) -> None:
    """Written after the grid and atomically: a JSON file present means the case is complete."""
    write_bytes(result_path, json.dumps({"rows": rows, "curves": curves}).encode(), force=True)
