"""Regression on whole tasks: per shipped task and timing method, the committed baseline
tests/golden/tasks.json. Fails on a collision or a broken limit of a limit-aware method,
or when duration or jerk gets more than 5 % worse. Re-bless: ``bob bench timing --bless``."""

import json
from pathlib import Path

from bob_opt.bench.golden import compute_task_golden, task_problems
from bob_opt.bench.task_timing import METHODS, SHIPPED

BASELINE = Path(__file__).resolve().parent / "golden" / "tasks.json"


def test_task_baseline_covers_every_task_and_method():
    baseline = json.loads(BASELINE.read_text())
    assert set(baseline) == set(SHIPPED)
    assert all(set(m) == set(METHODS) for m in baseline.values())


def test_no_task_regression_collision_or_broken_limit():
    baseline = json.loads(BASELINE.read_text())
    problems = task_problems(compute_task_golden(), baseline)
    assert not problems, "\n".join(problems)


def test_task_check_catches_collisions_and_limits():
    baseline = json.loads(BASELINE.read_text())
    bad = json.loads(BASELINE.read_text())
    bad["drawing"]["toppra"]["collisions"] = 1
    bad["square"]["ruckig"]["max_limit_ratio"] = 1.2
    bad["pick_and_place"]["quintic-scaled"]["duration"] *= 1.06
    problems = task_problems(bad, baseline)
    assert len(problems) == 3
    assert not task_problems(baseline, baseline)
