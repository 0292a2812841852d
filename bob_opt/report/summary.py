"""The report of a run: its plan's figures, what happened on the arm, and the status
judged by the task's own tolerances.

Everything outside ``"wall_clock"`` is a function of the plan and, on the emulated arm in
simulated time, of the run: the same on every run with the same inputs.
"""

from __future__ import annotations

import numpy as np

from bob_opt.report import figures as executed_figures
from bob_opt.report import physics
from bob_opt.planning.tolerance import TIP_TOLERANCE_MM, Tolerance
from bob_opt.timing import motion_metrics

#: A tip-path step's measured tip stays this close to its commanded path, on a plan
#: whose task sets none (an API plan): the task files' default.
TIP_PATHS = Tolerance("tip_path_max_deviation_mm", TIP_TOLERANCE_MM, True,
                      "the default tip tolerance")
#: Every object ends where the plan leaves it (moved, put back or never touched), on
#: any task: the judge's own tolerances per object (a task's for its cubes).
OBJECTS_WHERE_PLANNED = Tolerance("objects_not_on_target", 0, True,
                                  "every object where the plan leaves it")


def summary(run) -> dict:
    """The report's figures for ``run`` (a :class:`~bob_opt.control.run.Run`)."""
    verified = run.verified
    timed, plan = verified.timed, verified.plan
    limits = timed.limits
    moving = [tr for ph, tr in zip(plan.phases, timed.trajectories) if ph.kind != "hold"]
    metrics = [motion_metrics(tr, limits) for tr in moving]
    figures = dict(plan.figures)
    loops = [c.swept.min_clearance for ph, c in zip(plan.phases, verified.checks)
             if ph.loop is not None and ph.kind != "hold" and c.swept is not None]
    if loops:
        figures["planned_wire_clearance_mm"] = float(min(loops) * 1000)
    tolerances = list(plan.tolerances)
    if run.records and run.physics is not None:  # the emulated arm: judged by its physics
        judged = physics.judge_objects(plan, run.observed or [], run.physics, run.records)
        figures.update(judged)
        if "objects_not_on_target" in judged:  # every object, whatever the task kind
            tolerances.append(OBJECTS_WHERE_PLANNED)
        figures.update(physics.judge_drawing(plan, run.physics))
        if loops:
            figures.update(physics.judge_wire(plan, run.physics, figures["planned_wire_clearance_mm"]))
            tolerances += [Tolerance("wire_not_threaded", 0, True, "the loop goes round the wire"),
                           Tolerance("wire_clearance_disagreement_mm", physics.WIRE_CLEARANCE_AGREEMENT,
                                     True, "executed clearance near the planned one")]
    elif run.records:  # a real arm: what its joints say
        figures.update(executed_figures.executed(plan, timed.trajectories, run.records))
    if run.records:  # every tip-path step, by the measured joints
        figures.update(executed_figures.tip_paths(plan, run.records))
        if "tip_path_max_deviation_mm" in figures and not any(
                t.figure == "tip_path_max_deviation_mm" for t in tolerances):
            tolerances.append(TIP_PATHS)
    broken = [why for tol in tolerances if (why := tol.broken(figures))] if run.records else []
    status = "out_of_tolerance" if run.outcome == "ok" and broken else run.outcome
    out = {
        "task": plan.source, "kind": plan.kind, "tool": plan.tool, "timing": timed.method,
        "torque_margin": timed.torque_margin, "model": plan.model.source,
        "status": status, "stage": run.stage or ("planned" if run.outcome == "planned" else ""),
        "executed": run.executed, "clock": run.clock, "plant": run.plant,
        "phases": len(plan.phases),
        "moves": sum(1 for ph in plan.phases if ph.kind == "move"),
        "duration_s": timed.duration,
        "peak_velocity": np.max([m.peak_velocity for m in metrics], axis=0).tolist() if metrics else [],
        "peak_acceleration": np.max([m.peak_acceleration for m in metrics], axis=0).tolist() if metrics else [],
        "peak_jerk": np.max([m.peak_jerk for m in metrics], axis=0).tolist() if metrics else [],
        "integrated_squared_jerk": float(sum(m.integrated_squared_jerk for m in metrics)),
        "max_limit_ratio": float(max((max(m.velocity_ratio.max(), m.acceleration_ratio.max())
                                      for m in metrics), default=0.0)),
        "min_clearance_m": verified.min_clearance,
        "faults": run.faults, "fault_kind": run.fault_kind,
        "stop": run.stop,
        "fault_phase": ({"index": run.fault_phase[0], "name": run.fault_phase[1]}
                        if run.fault_phase else None),
        "tolerances": [tol.as_dict() for tol in tolerances],
        "out_of_tolerance": broken,
        "task_figures": figures,
        "wall_clock": {"planning_s": plan.planning_time, "timing_s": timed.timing_time,
                       "execution_s": run.wall_time, "realtime_factor": run.realtime_factor},
    }
    if run.grasps:
        out["grasps"] = run.grasps
    if run.monitors:
        # measured clearances are exact below the monitor's cutoff (margin + 20 mm)
        out["executed_min_clearance_m"] = float(min(m["min_clearance_m"] for m in run.monitors))
        out["max_tip_deviation_mm"] = float(max(m["max_tip_deviation_m"] for m in run.monitors)) * 1000
    if any(len(r.e) for r in run.records):
        e = np.vstack([r.e for r in run.records if len(r.e)])
        cycles = sum(max(len(r.t) - 1, 0) for r in run.records)
        span = sum(float(r.t[-1] - r.t[0]) for r in run.records if len(r.t) > 1)
        out["motion_time_s"] = run.motion_time
        out["loop_rate_hz"] = cycles / span if span > 0 else None
        out["overruns"] = int(sum(r.overruns for r in run.records))
        out["tracking_rms_deg"] = np.degrees(np.sqrt((e**2).mean(axis=0))).tolist()
        out["tracking_max_deg"] = np.degrees(np.abs(e).max(axis=0)).tolist()
    return out
