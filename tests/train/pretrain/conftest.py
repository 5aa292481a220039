"""A tiny pre-training run's config, shared by the pre-training tests."""

from collections.abc import Callable
from pathlib import Path

import pytest

from swatch.train.pretrain.config import PretrainConfig


@pytest.fixture
def config(tmp_path: Path) -> Callable[..., PretrainConfig]:
    """``config(name, **overrides)``: a tiny fast run in ``tmp_path / name``."""

    def make(name: str, **kw) -> PretrainConfig:
        base = dict(
            output_dir=str(tmp_path / name),
            preset="tiny",
            steps=4,
            val_count=2,
            val_every=2,
            checkpoint_every=2,
            log_every=1,
            compile_loss=False,
            warmup_steps=2,
        )
        base.update(kw)
        return PretrainConfig(**base)

    return make
