"""Golden metrics: compute, compare, re-bless.

Three committed baselines:

* ``tests/golden/timing.json`` -- every timing method on the fixed via sets;
* ``tests/golden/tasks.json`` -- every timing method on every shipped task (the whole
  task, planned once, timed per method), with its min clearance and limit ratios;
* ``tests/golden/executed.json`` -- every shipped task as ``bob run`` runs it on the
  emulated arm in simulated time: tracking, and the task's executed figures.

``bob bench timing --bless`` rewrites all three after an intended change.

The task baseline has a sibling per other kind of machine, ``tests/golden/tasks-KIND.json``
(``bob bench timing --bless-machine KIND`` writes one, and the suite passes when the
figures match any of them). The same code gives task figures that differ by up to about
1 % between machines whose numpy and OpenBLAS take different SIMD paths (AVX-512 or
not): the ulp-level differences reach ruckig's and the quintic methods' timings of a
whole task (buzz_wire's most). Each file is still exact for its kind (``MOVED``). All three are
two-sided: timing, planning and the emulated runs are exact functions of their inputs, so
a figure that moves either way, better as well as worse, is a changed behaviour and fails
until it is re-blessed on purpose. The suite fails when a duration, integrated squared
jerk or peak jerk moves by more than :data:`MOVED` (relative) from its baseline, when a
planned clearance moves by more than :data:`CLEARANCE_MOVED`, when a limit-aware method
(quintic-scaled, toppra, ruckig) exceeds a limit, when any trajectory ``bob run`` could
execute collides, or when an executed figure moves by more than
:data:`EXECUTED_TOLERANCE` allows.
"""

from __future__ import annotations

import json
from pathlib import Path

from bob_opt.model.arm_model import default_model
from bob_opt.timing import METHODS, JointLimits, motion_metrics, time_path
from bob_opt.timing.via_sets import VIA_SETS, via_set

#: A timing figure may move by this share of its baseline, either way: room for other
#: machines' floating point (the figures repeat to 1e-12 here), none for behaviour.
MOVED = 1e-4
GOLDEN_KEYS = ("duration", "integrated_squared_jerk", "peak_jerk")
#: A planned clearance may move by at most this much [m] from its baseline, either way.
CLEARANCE_MOVED = 1e-6
#: What a failure says to do when the change is intended.
REBLESS = "if that is intended, re-bless (bob bench timing --bless)"
#: Executed figures: {name: (larger is worse, allowed change)}. Emulated runs are exact
#: in simulated time; the margins absorb floating-point differences between machines.
EXECUTED_TOLERANCE = {
    "tracking_rms_deg": (True, 0.01),
    "tracking_max_deg": (True, 0.05),
    "drawing_max_deviation_mm": (True, 0.05),
    "drawing_rms_deviation_mm": (True, 0.02),
    "executed_wire_clearance_mm": (False, 0.5),
}


def compute_golden() -> dict:
    """{via set: {method: {duration, integrated_squared_jerk, peak_jerk}}}."""
    limits = JointLimits.from_model(default_model())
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


def regressions(current: dict, baseline: dict, tol: float = MOVED) -> list[str]:
    """Every figure that moved from the baseline by more than ``tol`` of it, either way
    (larger is worse, smaller is a change too), as messages."""
    found = []
    for name, methods in baseline.items():
        for method, figures in methods.items():
            now = current.get(name, {}).get(method)
            if now is None:
                found.append(f"{name}/{method}: missing from the current results")
                continue
            for key in GOLDEN_KEYS:
                old, new = figures[key], now[key]
                if abs(new - old) > tol * abs(old) + 1e-12:
                    share = abs(new / old - 1) * 100 if old else float("inf")
                    how = "worse" if new > old else "better"
                    found.append(f"{name}/{method}: {key} {new:.6g} is {share:.3g} % {how} "
                                 f"than the baseline {old:.6g}; {REBLESS}")
    return found


LIMIT_AWARE = ("quintic-scaled", "toppra", "toppra-jerk", "topp3", "ruckig")


def compute_task_golden(plans: dict | None = None) -> dict:
    """{task: {method: figures}} for the shipped tasks (planned here, or given as
    ``plans``: {task: Plan})."""
    from bob_opt.bench.task_timing import METHODS as TASK_METHODS
    from bob_opt.bench.task_timing import SHIPPED, evaluate, plan_scene

    out: dict = {}
    for name in SHIPPED:
        if plans is not None and name in plans:
            phases = plans[name].phases
        else:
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


def task_problems(current: dict, baseline: dict, tol: float = MOVED) -> list[str]:
    """Changes from the task baseline (figures, either way; clearances), plus collisions
    and broken limits."""
    found = regressions(current, baseline, tol)
    for name, methods in baseline.items():
        for method, old in methods.items():
            new = current.get(name, {}).get(method)
            if new is not None and abs(new["min_clearance"] - old["min_clearance"]) > CLEARANCE_MOVED:
                how = "fell" if new["min_clearance"] < old["min_clearance"] else "rose"
                found.append(f"{name}/{method}: min clearance {new['min_clearance'] * 1000:.4f} mm "
                             f"{how} from the baseline {old['min_clearance'] * 1000:.4f} mm; "
                             f"{REBLESS}")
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


def executed_figures(report: dict) -> dict:
    """The baseline's executed figures from a ``bob run`` report (worst joint)."""
    out = {"status": report["status"],
           "tracking_rms_deg": max(report["tracking_rms_deg"]),
           "tracking_max_deg": max(report["tracking_max_deg"])}
    for key in EXECUTED_TOLERANCE:
        if key in report["task_figures"]:
            out[key] = report["task_figures"][key]
    return out


def compute_executed_golden() -> dict:
    """{task: executed figures}: each shipped task run on the emulated arm (simulated time)."""
    from bob_opt._resources import shipped_task
    from bob_opt.bench.task_timing import SHIPPED
    from bob_opt.tasks.task import load_task

    def run(name: str) -> dict:
        task = load_task(shipped_task(name))
        return task.plan().time(task.timing).verify().execute(progress=False).report()

    return {name: executed_figures(run(name)) for name in SHIPPED}


def executed_problems(current: dict, baseline: dict) -> list[str]:
    """Executed figures that moved from the baseline, either way, by more than their
    allowed change (runs in simulated time are exact: the allowance is for other
    machines' floating point, not for behaviour), and any status no longer ``ok``."""
    found = []
    for name, old in baseline.items():
        new = current.get(name)
        if new is None:
            found.append(f"{name}: missing from the current results")
            continue
        if new["status"] != "ok":
            found.append(f"{name}: status {new['status']!r}")
        for key, (larger_is_worse, allowed) in EXECUTED_TOLERANCE.items():
            if key not in old:
                continue
            if key not in new:
                found.append(f"{name}: {key} missing")
                continue
            worse = new[key] - old[key] if larger_is_worse else old[key] - new[key]
            if worse > allowed:
                found.append(f"{name}: {key} {new[key]:.4g} against the baseline {old[key]:.4g} "
                             f"(allowed {allowed:g} worse)")
            elif -worse > allowed:  # two-sided: a better figure is a changed behaviour too
                found.append(f"{name}: {key} {new[key]:.4g} against the baseline {old[key]:.4g}: "
                             f"better by more than {allowed:g}, so the run changed; {REBLESS}")
    return found


def task_baselines(folder: str | Path) -> list[Path]:
    """The task baselines in ``folder``: tasks.json, then each machine kind's."""
    folder = Path(folder)
    return [folder / "tasks.json", *sorted(folder.glob("tasks-*.json"))]


def task_problems_any(current: dict, baselines: list[Path]) -> list[str]:
    """Nothing when ``current`` matches one of ``baselines`` (:func:`task_problems`); else
    the problems against the nearest one, named."""
    found = []
    for path in baselines:
        problems = task_problems(current, json.loads(Path(path).read_text()))
        if not problems:
            return []
        found.append((len(problems), path.name, problems))
    n, name, problems = min(found)
    return [f"(against {name}, the nearest of {len(found)} baselines)"] + problems


def write_task_golden(path: str | Path) -> None:
    """The task baseline (:func:`compute_task_golden`) into ``path``: tasks.json, or a kind
    of machine's tasks-KIND.json."""
    Path(path).write_text(json.dumps(compute_task_golden(), indent=2, sort_keys=True) + "\n")


def write_golden(path: str | Path, tasks_path: str | Path | None = None,
                 executed_path: str | Path | None = None) -> dict:
    data = compute_golden()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
    if tasks_path is not None:
        write_task_golden(tasks_path)
    if executed_path is not None:
        executed = compute_executed_golden()
        Path(executed_path).write_text(json.dumps(executed, indent=2, sort_keys=True) + "\n")
    return data
