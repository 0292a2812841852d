"""Golden metrics: compute, compare, re-bless.

Two committed baselines:

* ``tests/golden/timing.json`` -- every timing method on the fixed via sets;
* ``tests/golden/tasks.json`` -- every timing method on every shipped task (the whole
  task, planned once, timed per method), with its min clearance and limit ratios.

``bob bench timing --bless`` rewrites both after an intended change. The suite fails when
a duration or integrated squared jerk is more than 5 % worse than its baseline, when a
limit-aware method (quintic-scaled, toppra, ruckig) exceeds a limit, or when any
trajectory ``bob run`` could execute collides.
"""

from __future__ import annotations

import json
from pathlib import Path

from bob_opt.timing import METHODS, JointLimits, motion_metrics, time_path
from bob_opt.timing.via_sets import VIA_SETS, via_set

TOLERANCE = 0.05
GOLDEN_KEYS = ("duration", "integrated_squared_jerk", "peak_jerk")


def compute_golden() -> dict:
    """{via set: {method: {duration, integrated_squared_jerk, peak_jerk}}}."""
    limits = JointLimits.from_model()
    out: dict = {}
    for name in VIA_SETS:
        vias = via_set(name)
        out[name] = {}
        for method in METHODS:
            m = motion_metrics(time_path(vias, method, limits), limits)
            out[name][method] = {
                "duration": m.duration,
                "integrated_squared_jerk": m.integrated_squared_jerk,
                "peak_jerk": float(m.peak_jerk.max()),
            }
    return out


def regressions(current: dict, baseline: dict, tol: float = TOLERANCE) -> list[str]:
    """Every figure more than ``tol`` worse (larger) than the baseline, as messages."""
    found = []
    for name, methods in baseline.items():
        for method, figures in methods.items():
            now = current.get(name, {}).get(method)
            if now is None:
                found.append(f"{name}/{method}: missing from the current results")
                continue
            for key in GOLDEN_KEYS:
                old, new = figures[key], now[key]
                if new > old * (1.0 + tol) + 1e-12:
                    found.append(f"{name}/{method}: {key} {new:.6g} is "
                                 f"{(new / old - 1) * 100 if old else float('inf'):.1f} % worse "
                                 f"than the baseline {old:.6g}")
    return found


LIMIT_AWARE = ("quintic-scaled", "toppra", "ruckig")


def compute_task_golden() -> dict:
    """{task: {method: figures}} for the shipped tasks."""
    from bob_opt.bench.task_timing import METHODS as TASK_METHODS
    from bob_opt.bench.task_timing import SHIPPED, evaluate, plan_scene

    out: dict = {}
    for name in SHIPPED:
        _, phases, why = plan_scene(("shipped", name))
        if phases is None:
            raise RuntimeError(f"shipped task {name} does not plan: {why}")
        out[name] = {}
        for method in TASK_METHODS:
            r = evaluate(phases, method)
            out[name][method] = {
                "duration": r["duration"], "integrated_squared_jerk": r["isj"],
                "peak_jerk": r["peak_jerk"], "min_clearance": r["min_clearance"],
                "collisions": r["collisions"], "max_limit_ratio": max(r["v_ratio"], r["a_ratio"]),
                "jerk_ratio": r["j_ratio"],
            }
    return out


def task_problems(current: dict, baseline: dict, tol: float = TOLERANCE) -> list[str]:
    """Regressions against the task baseline, plus collisions and broken limits."""
    found = regressions(current, baseline, tol)
    for name, methods in current.items():
        for method, f in methods.items():
            if method in LIMIT_AWARE:
                if f["collisions"]:
                    found.append(f"{name}/{method}: {f['collisions']} phases collide")
                if f["max_limit_ratio"] > 1.0 + 1e-6:
                    found.append(f"{name}/{method}: velocity or acceleration reaches "
                                 f"{f['max_limit_ratio']:.3f} x its limit")
                if method != "toppra" and f["jerk_ratio"] > 1.0 + 1e-6:
                    found.append(f"{name}/{method}: jerk reaches {f['jerk_ratio']:.3f} x its limit")
    return found


def write_golden(path: str | Path, tasks_path: str | Path | None = None) -> dict:
    data = compute_golden()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
    if tasks_path is not None:
        tasks = compute_task_golden()
        Path(tasks_path).write_text(json.dumps(tasks, indent=2, sort_keys=True) + "\n")
    return data
