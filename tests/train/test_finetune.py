"""Fine-tuning schedule (swatch.train.finetune): constant by default, optional cosine decay."""

import math

import pytest

from swatch.errors import SwatchError
from swatch.train.finetune import FinetuneConfig, finetune_learning_rate


def test_default_rate_is_constant():
    cfg = FinetuneConfig(iterations=50)
    assert {finetune_learning_rate(cfg, s) for s in range(1, 51)} == {cfg.lr}


def test_cosine_decay_runs_from_lr_to_the_final_ratio():
    cfg = FinetuneConfig(iterations=101, lr=1e-3, lr_final_ratio=0.1)
    rates = [finetune_learning_rate(cfg, s) for s in range(1, 102)]
    assert rates[0] == pytest.approx(1e-3)
    assert rates[-1] == pytest.approx(1e-4)
    assert rates[50] == pytest.approx(0.5 * (1e-3 + 1e-4))  # half way down the cosine
    assert all(a >= b for a, b in zip(rates, rates[1:], strict=False))


@pytest.mark.parametrize("ratio", [0.0, -0.5, 1.5, math.nan])
def test_bad_final_ratio_is_refused(ratio):
    with pytest.raises(SwatchError, match="lr_final_ratio"):
        FinetuneConfig(lr_final_ratio=ratio).check()
