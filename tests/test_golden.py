"""Golden regression: timing metrics on the fixed via sets may not move, either way (they
repeat to 1e-12: :data:`bob_opt.bench.golden.MOVED` is room for floating point only).

Re-bless after an intended change with ``bob bench timing --bless``.
"""

import json

import pytest
from pathlib import Path

from bob_opt.bench.golden import GOLDEN_KEYS, compute_golden, regressions
from bob_opt.timing import METHODS
from bob_opt.timing.via_sets import VIA_SETS

BASELINE = Path(__file__).resolve().parent / "golden" / "timing.json"


def test_baseline_covers_every_set_and_method():
    baseline = json.loads(BASELINE.read_text())
    assert set(baseline) == set(VIA_SETS)
    for methods in baseline.values():
        assert set(methods) == set(METHODS)
        for figures in methods.values():
            assert set(figures) == set(GOLDEN_KEYS)


@pytest.mark.slow
def test_no_timing_regression():
    baseline = json.loads(BASELINE.read_text())
    problems = regressions(compute_golden(), baseline)
    assert not problems, "\n".join(problems)


def test_regression_check_catches_worse_jerk_and_a_better_duration():
    baseline = json.loads(BASELINE.read_text())
    worse = json.loads(BASELINE.read_text())
    worse["transfer_20"]["ruckig"]["integrated_squared_jerk"] *= 1.06
    assert regressions(worse, baseline) and not regressions(baseline, baseline)
    better = json.loads(BASELINE.read_text())
    better["transfer_20"]["toppra"]["duration"] *= 1 - 1e-3
    (message,) = regressions(better, baseline)
    assert "better" in message and "re-bless" in message
    fp = json.loads(BASELINE.read_text())
    fp["transfer_20"]["toppra"]["duration"] *= 1 + 1e-9  # another machine's rounding
    assert not regressions(fp, baseline)
