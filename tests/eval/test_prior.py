"""The prior report: per-family breakdown consistent with the overall figures."""

from __future__ import annotations

import pytest

from swatch.eval.prior import REPORT_SEED_OFFSET, evaluate_prior, markdown_by_family
from swatch.synth.procedural import sample_family
from swatch.train.pretrain.data import VALIDATION_SEED_BASE


def test_by_family_splits_the_overall_figures(tiny_weights, single_thread):
    result = evaluate_prior(str(tiny_weights()), "ambient", count=3, size=256)
    fams = result["by_family"]
    seeds = [VALIDATION_SEED_BASE + REPORT_SEED_OFFSET + i for i in range(3)]
    expected = {}
    for s in seeds:
        expected[sample_family(s)] = expected.get(sample_family(s), 0) + 1
    assert {f: v["count"] for f, v in fams.items()} == expected
    for name in ("network", "mean"):
        for k, overall in result["metrics"][name].items():
            pooled = sum(f["count"] * f[name][k] for f in fams.values()) / 3
            assert pooled == pytest.approx(overall, rel=1e-9), (name, k)
    # The shares of the gap add up to the overall gap.
    table = markdown_by_family(result)
    shares = [float(row.split(" | ")[3]) for row in table.splitlines()[2:]]
    gap = result["metrics"]["network"]["normal"] - result["metrics"]["mean"]["normal"]
    assert sum(shares) == pytest.approx(gap, abs=5e-4 * len(shares))
