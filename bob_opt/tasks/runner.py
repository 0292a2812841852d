"""``bob run``: task file -> phases -> timing -> verification -> execution -> report.

Everything is planned, timed and verified before the arm moves. Execution is on the
emulated arm (started for the run) unless a serial port is given.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from bob_opt.errors import BobError, ExecutionError, InputError, PlanningError
from bob_opt.model.arm_model import ArmModel, default_model
from bob_opt.tasks.phases import Phase, Sequence
from bob_opt.tasks.schema import load_toml
from bob_opt.timing import JointLimits, motion_metrics
from bob_opt.timing.heuristics import quintic_timing
from bob_opt.timing.trajectory import Trajectory, hold
from bob_opt.verify import verify_trajectory

log = logging.getLogger(__name__)

KINDS = ("square", "pick_and_place", "drawing", "buzz_wire")
#: Timing methods ``bob run`` accepts; the quintic heuristics are scaled to the limits.
RUN_TIMINGS = ("quintic-linear", "quintic-velocity", "quintic-acceleration", "toppra", "ruckig")
#: Where every run starts when the arm's own state is not read (plan-only): the
#: emulated arm's resting pose.
DEFAULT_START = (0.0, -1.05, 0.35, 0.70)


@dataclass
class TaskPlan:
    """A task ready to run: its phases, each timed and verified."""

    source: str
    kind: str
    tool: str
    timing: str
    phases: list[Phase]
    trajectories: list[Trajectory]
    figures: dict = field(default_factory=dict)
    planning_time: float = 0.0
    timing_time: float = 0.0
    verification: list = field(default_factory=list)
    tolerances: tuple = ()  # the task's own Tolerance s on its executed figures


@dataclass(frozen=True)
class LoadedTask:
    """A validated task file: its kind, the module that builds it, its spec, and the
    file's own timing method and start configuration [rad] (None: the default)."""

    kind: str
    module: object
    spec: object
    timing: str
    start: np.ndarray | None


def load_task(path: str | Path, model: ArmModel) -> LoadedTask:
    root = load_toml(path)
    kind = root.string("kind", choices=KINDS)
    if kind == "pick_and_place":
        from bob_opt.tasks import pick_and_place as mod
    elif kind == "drawing":
        from bob_opt.tasks import drawing as mod
    elif kind == "buzz_wire":
        from bob_opt.tasks import buzz_wire as mod
    else:
        from bob_opt.tasks import square as mod
    timing = root.string("timing", "toppra", choices=RUN_TIMINGS)
    start = np.radians(root.vector("start_deg", 4)) if root.has("start_deg") else None
    spec = mod.parse(root, model)
    root.done()
    return LoadedTask(kind, mod, spec, timing, start)


def moves(phase: Phase) -> bool:
    """Whether the phase moves the arm (holds and zero-length paths do not)."""
    return phase.kind != "hold" and np.abs(np.diff(phase.vias, axis=0)).max(initial=0.0) >= 1e-9


def time_phase(phase: Phase, method: str, limits: JointLimits, raw: bool = False) -> Trajectory:
    """A phase's trajectory by ``method``. The quintic heuristics are scaled to the
    limits, as ``bob run`` executes them, unless ``raw`` (for comparing them as the BOB
    report used them). A phase that does not move is a hold."""
    if not moves(phase):
        return hold(phase.vias[0], phase.duration if phase.kind == "hold" else 0.05)
    if method.startswith("quintic-") and method != "quintic-scaled":
        return quintic_timing(phase.vias, method[len("quintic-"):], limits, scale_to_limits=not raw)
    from bob_opt.timing import time_path

    return time_path(phase.vias, method, limits)


def plan_task(path: str | Path, timing: str | None = None, start_q=None,
              model: ArmModel | None = None, progress: Callable[[str], None] = lambda s: None) -> TaskPlan:
    """Load, plan, time and verify a task file. Nothing moves.

    Raises:
        InputError: a bad task file (exit code 2).
        UnreachableError, PlanningError: a target out of reach, no path, or a timed
            trajectory that fails verification (exit code 3).
    """
    model = model or default_model()
    loaded = load_task(path, model)
    kind, mod, spec = loaded.kind, loaded.module, loaded.spec
    timing = timing or loaded.timing
    if timing not in RUN_TIMINGS:
        raise InputError("--timing", f"unknown timing method {timing!r}; expected one of "
                                     f"{', '.join(RUN_TIMINGS)}")
    if start_q is None:
        start_q = loaded.start if loaded.start is not None else np.array(DEFAULT_START)
    start_q = np.asarray(start_q, dtype=float)
    over = np.maximum(start_q - model.upper, model.lower - start_q)
    if np.any(over > 1e-9):
        j = int(np.argmax(over))
        raise InputError("start_deg", f"joint {j + 1} starts outside its limits", str(path))
    limits = JointLimits.from_model(model)
    seq = Sequence(model, start_q, model.gripper.open_position)
    progress(f"planning {kind} from {path}")
    t0 = time.perf_counter()
    try:
        figures = mod.build(spec, model, seq)
    except BobError as exc:  # say which file the unreachable target or failed plan is in
        if str(path) not in str(exc):
            exc.args = (f"{path}: {exc}",)
        raise
    planning_time = time.perf_counter() - t0
    progress(f"planned {len(seq.phases)} phases in {planning_time:.2f} s; timing with {timing}")
    t1 = time.perf_counter()
    trajectories = [time_phase(ph, timing, limits) for ph in seq.phases]
    timing_time = time.perf_counter() - t1
    progress("verifying limits and swept collisions of the timed trajectories")
    checks = []
    for ph, traj in zip(seq.phases, trajectories):
        loop = None
        if ph.loop is not None and ph.kind != "hold":
            loop = via_schedule(traj, ph.loop)
        check = verify_trajectory(traj, model, limits, ph.world, loop_angle=loop)
        if not check.ok:
            raise PlanningError(f"{path}: {ph.name}: the {timing}-timed trajectory fails "
                                f"verification: {check.problems[0]}")
        checks.append(check)
    if kind == "buzz_wire":
        wire = [c.swept.min_clearance for ph, c in zip(seq.phases, checks)
                if ph.loop is not None and c.swept is not None]
        figures["planned_wire_clearance_mm"] = float(min(wire) * 1000)
    tolerances = mod.tolerances(spec) if hasattr(mod, "tolerances") else ()
    return TaskPlan(str(path), kind, getattr(spec, "tool", "standard"), timing, seq.phases,
                    trajectories, figures, planning_time, timing_time, checks, tolerances)


def via_schedule(traj: Trajectory, values) -> Callable:
    """Per-via ``values`` as a function of time (vectorised), interpolated at the
    trajectory's via times (evenly over its duration when the counts differ)."""
    times = traj.via_times
    if len(times) != len(values):
        times = np.linspace(0.0, traj.duration, len(values))
    return lambda t: np.interp(t, times, values)


def _gripper_schedule(phase: Phase, traj: Trajectory) -> Callable:
    """The gripper servo goal [rad] over the phase: constant, or (buzzer) per via."""
    servo = phase.info.get("servo")
    if servo is None:
        return lambda t, g=phase.gripper: g
    return via_schedule(traj, servo)


# ------------------------------------------------------------------ execution

from bob_opt.tasks.execution import RunResult, execute_plan  # noqa: E402  (re-exported)


def summary(result: RunResult, model: ArmModel | None = None) -> dict:
    """The report's figures, and the run's status judged by the task's own tolerances.

    Everything outside ``"wall_clock"`` is a function of the plan and, on the emulated
    arm in simulated time, of the run: the same on every run with the same inputs."""
    from bob_opt.tasks import figures as task_figures

    model = model or default_model()
    plan = result.plan
    limits = JointLimits.from_model(model)
    moving = [(ph, tr) for ph, tr in zip(plan.phases, plan.trajectories) if ph.kind != "hold"]
    metrics = [motion_metrics(tr, limits) for _, tr in moving]
    clearances = [c.swept.min_clearance for c in plan.verification if c.swept is not None]
    figures = dict(plan.figures)
    if result.records:
        figures.update(task_figures.executed(plan, result.records))
    broken = [why for tol in plan.tolerances if (why := tol.broken(figures))] if result.records else []
    status = "out_of_tolerance" if result.status == "ok" and broken else result.status
    out = {
        "task": plan.source, "kind": plan.kind, "tool": plan.tool, "timing": plan.timing,
        "status": status, "executed": result.executed, "clock": result.clock,
        "phases": len(plan.phases),
        "moves": sum(1 for ph in plan.phases if ph.kind == "move"),
        "duration_s": float(sum(tr.duration for tr in plan.trajectories)),
        "peak_velocity": np.max([m.peak_velocity for m in metrics], axis=0).tolist() if metrics else [],
        "peak_acceleration": np.max([m.peak_acceleration for m in metrics], axis=0).tolist() if metrics else [],
        "peak_jerk": np.max([m.peak_jerk for m in metrics], axis=0).tolist() if metrics else [],
        "integrated_squared_jerk": float(sum(m.integrated_squared_jerk for m in metrics)),
        "max_limit_ratio": float(max((max(m.velocity_ratio.max(), m.acceleration_ratio.max())
                                      for m in metrics), default=0.0)),
        "min_clearance_m": float(min(clearances)) if clearances else None,
        "faults": result.faults,
        "fault_phase": ({"index": result.fault_phase[0], "name": result.fault_phase[1]}
                        if result.fault_phase else None),
        "tolerances": [tol.as_dict() for tol in plan.tolerances],
        "out_of_tolerance": broken,
        "task_figures": figures,
        "wall_clock": {"planning_s": plan.planning_time, "timing_s": plan.timing_time,
                       "execution_s": result.wall_time,
                       "realtime_factor": result.realtime_factor},
    }
    if result.grasps:
        out["grasps"] = result.grasps
    if result.monitors:
        # measured clearances are exact below the monitor's cutoff (margin + 10 mm)
        out["executed_min_clearance_m"] = float(min(m["min_clearance_m"] for m in result.monitors))
        out["max_tip_deviation_mm"] = float(max(m["max_tip_deviation_m"] for m in result.monitors)) * 1000
    if any(len(r.e) for r in result.records):
        e = np.vstack([r.e for r in result.records if len(r.e)])
        cycles = sum(max(len(r.t) - 1, 0) for r in result.records)
        span = sum(float(r.t[-1] - r.t[0]) for r in result.records if len(r.t) > 1)
        out["motion_time_s"] = result.motion_time
        out["loop_rate_hz"] = cycles / span if span > 0 else None
        out["overruns"] = int(sum(r.overruns for r in result.records))
        out["tracking_rms_deg"] = np.degrees(np.sqrt((e**2).mean(axis=0))).tolist()
        out["tracking_max_deg"] = np.degrees(np.abs(e).max(axis=0)).tolist()
    return out
