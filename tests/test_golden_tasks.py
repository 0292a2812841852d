"""Regression on whole tasks: per shipped task and timing method, the committed baseline
tests/golden/tasks.json, and per shipped task as ``bob run`` executes it, the baseline
tests/golden/executed.json. Fails on a collision or a broken limit of a limit-aware
method, and when any figure moves either way: a duration or jerk, a planned clearance, an
executed figure. Re-bless: ``bob bench timing --bless``."""

import json
from pathlib import Path

import pytest

from bob_opt.bench.golden import (compute_task_golden, executed_figures, executed_problems,
                                  task_baselines, task_problems, task_problems_any)
from bob_opt.bench.task_timing import METHODS, SHIPPED

BASELINE = Path(__file__).resolve().parent / "golden" / "tasks.json"
EXECUTED = Path(__file__).resolve().parent / "golden" / "executed.json"


def test_task_baseline_covers_every_task_and_method():
    for path in task_baselines(BASELINE.parent):  # each kind of machine's too
        baseline = json.loads(path.read_text())
        assert set(baseline) == set(SHIPPED), path.name
        assert all(set(m) == set(METHODS) for m in baseline.values()), path.name


@pytest.mark.slow
def test_no_task_regression_collision_or_broken_limit(shipped):
    plans = {name: shipped.plan(name) for name in shipped.TASKS}
    problems = task_problems_any(compute_task_golden(plans), task_baselines(BASELINE.parent))
    assert not problems, "\n".join(problems)


def test_task_check_catches_collisions_and_limits():
    baseline = json.loads(BASELINE.read_text())
    bad = json.loads(BASELINE.read_text())
    bad["drawing"]["toppra"]["collisions"] = 1
    bad["square"]["ruckig"]["max_limit_ratio"] = 1.2
    bad["pick_and_place"]["quintic-scaled"]["duration"] *= 1.06
    bad["buzz_wire"]["toppra"]["min_clearance"] -= 0.0006
    bad["buzz_wire"]["ruckig"]["min_clearance"] += 0.0001
    bad["square"]["toppra"]["duration"] *= 0.99
    problems = task_problems(bad, baseline)
    assert len(problems) == 6 and sum("min clearance" in p for p in problems) == 2
    assert any("rose" in p for p in problems) and any("better" in p for p in problems)
    assert not task_problems(baseline, baseline)


@pytest.mark.slow
def test_executed_figures_match_the_baseline(shipped_runs):
    baseline = json.loads(EXECUTED.read_text())
    assert set(baseline) == set(SHIPPED)
    current = {name: executed_figures(json.loads((out / "report.json").read_text()))
               for name, (_, out, _) in shipped_runs.items()}
    problems = executed_problems(current, baseline)
    assert not problems, "\n".join(problems)


def test_executed_check_catches_worse_tracking_and_a_closer_wire():
    baseline = json.loads(EXECUTED.read_text())
    bad = json.loads(EXECUTED.read_text())
    bad["square"]["tracking_max_deg"] += 0.1
    bad["buzz_wire"]["executed_wire_clearance_mm"] -= 0.6
    bad["drawing"]["status"] = "out_of_tolerance"
    assert len(executed_problems(bad, baseline)) == 3
    assert not executed_problems(baseline, baseline)
    better = json.loads(EXECUTED.read_text())
    better["pick_and_place"]["tracking_rms_deg"] -= 0.02  # two-sided: a change either way
    better["buzz_wire"]["executed_wire_clearance_mm"] += 0.6
    problems = executed_problems(better, baseline)
    assert len(problems) == 2 and all("re-bless" in p for p in problems)


def test_figures_match_when_any_kinds_baseline_fits(tmp_path):
    baseline = json.loads(BASELINE.read_text())
    other = json.loads(BASELINE.read_text())
    other["buzz_wire"]["ruckig"]["duration"] *= 1.01  # another machine's rounding
    (tmp_path / "tasks.json").write_text(json.dumps(baseline))
    (tmp_path / "tasks-other.json").write_text(json.dumps(other))
    paths = task_baselines(tmp_path)
    assert [p.name for p in paths] == ["tasks.json", "tasks-other.json"]
    assert task_problems_any(baseline, paths) == [] and task_problems_any(other, paths) == []
    moved = json.loads(BASELINE.read_text())
    moved["square"]["toppra"]["duration"] *= 1.001
    problems = task_problems_any(moved, paths)
    assert problems[0] == "(against tasks.json, the nearest of 2 baselines)"
    assert len(problems) == 2 and "square/toppra: duration" in problems[1]
