"""The fused fine-tune of ``swatch evaluate``: a snapshot at step N is an N-step run."""

import pytest
import torch

from swatch.eval.protocol import make_case, run_condition, run_snapshots
from swatch.synth.procedural import generate

TILE, OVERLAP = 256, 128  # smallest legal grid: keeps the tiny net's inference instant


def _maps(s):
    return [s.normal, s.diffuse, s.roughness, s.specular]


def _identical(a, b) -> bool:
    return all(torch.equal(x, y) for x, y in zip(_maps(a), _maps(b), strict=True))


@pytest.fixture(scope="module")
def case():
    return make_case("tiny", generate(3, size=128), photo_size=160, exemplar_size=128, seed=0)


@pytest.mark.parametrize(
    ("condition", "steps", "check"), [("ours", [0, 2, 4], (2, 4)), ("random_init", [3, 1], (1,))]
)
def test_snapshot_equals_separate_run(case, tiny_weights, single_thread, condition, steps, check):
    weights = tiny_weights()
    snaps = {}
    run_snapshots(
        case, condition, steps, lambda s: snaps.__setitem__(s.step, s), 0, weights, TILE, OVERLAP
    )
    assert sorted(snaps) == sorted(steps)  # every step, in order, once
    for n in check:
        pred, _, _ = run_condition(case, condition, n, 0, weights, TILE, OVERLAP)
        assert _identical(snaps[n].pred, pred), f"snapshot {n} differs from a {n}-step run"
        # A 160-px photo is predicted in one pass, as the net method does: no seams to measure.
        assert snaps[n].shifted is None
    # Fine-tuning moves the maps every step: a snapshot taken one step early or late would
    # not match the separate run above.
    a, b = (snaps[s].pred for s in sorted(steps)[-2:])
    assert not _identical(a, b)
    secs = [snaps[s].seconds for s in sorted(steps)]
    assert all(x > 0 for x in secs) and secs == sorted(secs)


def test_snapshot_zero_is_the_pretrained_net(case, tiny_weights, single_thread):
    weights = tiny_weights()
    snaps = []
    run_snapshots(case, "ours", [0], snaps.append, 0, weights, TILE, OVERLAP)
    pred, _, _ = run_condition(case, "pretrained", 0, 0, weights, TILE, OVERLAP)
    assert len(snaps) == 1 and _identical(snaps[0].pred, pred)


def test_snapshots_reject_bad_input(case, tiny_weights):
    with pytest.raises(ValueError, match="not a fine-tuned condition"):
        run_snapshots(case, "lookup", [0], print, weights=tiny_weights())
    with pytest.raises(ValueError, match="≥ 0"):
        run_snapshots(case, "ours", [-1, 2], print, weights=tiny_weights())


def test_patch_condition_runs_the_patch_method(case, single_thread):
    pred, seconds, result = run_condition(case, "patch", iterations=0, seed=1)
    assert (pred.height, pred.width) == (case.gt.height, case.gt.width)
    assert result.info["method"] == "patch" and result.info["patch"]["seed"] == 1
    assert seconds > 0
