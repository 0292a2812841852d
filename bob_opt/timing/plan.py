"""Timing a whole plan: every phase's joint path becomes a :class:`Trajectory`, by one
method, in a :class:`TimedPlan` that carries the plan it was made from."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

import numpy as np

from bob_opt.errors import InputError
from bob_opt.timing.heuristics import quintic_timing
from bob_opt.timing.limits import JointLimits
from bob_opt.timing.trajectory import Trajectory, hold

if TYPE_CHECKING:  # the next stage's value, for the chain's types only
    from bob_opt.verify.plan import VerifiedPlan

#: The duration [s] of a phase that does not move and is not a hold.
STILL = 0.05


@dataclass
class TimedPlan:
    """A plan with one trajectory per phase, timed by ``method``."""

    plan: object
    method: str
    trajectories: list[Trajectory]
    limits: JointLimits
    timing_time: float = 0.0

    @property
    def model(self):
        return self.plan.model

    @property
    def duration(self) -> float:
        return float(sum(tr.duration for tr in self.trajectories))

    def verify(self) -> VerifiedPlan:
        """Check every trajectory before anything moves: a
        :class:`~bob_opt.verify.plan.VerifiedPlan`, or :class:`PlanningError`."""
        from bob_opt.verify.plan import verify_plan

        return verify_plan(self)


def moves(phase) -> bool:
    """Whether the phase moves the arm (holds and zero-length paths do not)."""
    return phase.kind != "hold" and np.abs(np.diff(phase.vias, axis=0)).max(initial=0.0) >= 1e-9


def time_phase(phase, method: str, limits: JointLimits, raw: bool = False, model=None,
               tool: str | None = None) -> Trajectory:
    """A phase's trajectory by ``method``. The quintic heuristics are scaled to the
    limits, as ``bob run`` executes them, unless ``raw`` (for comparing them as the BOB
    report used them). A phase that does not move is a hold. ``toppra-torque`` times it
    to the torque of ``model``'s servos with ``tool`` (default: the phase world's) and
    the phase's payload."""
    if not moves(phase):
        return hold(phase.vias[0], phase.duration if phase.kind == "hold" else STILL)
    if method == "toppra-torque":
        from bob_opt.model.arm_model import default_model
        from bob_opt.model.dynamics import for_phase
        from bob_opt.timing.torque_retime import toppra_torque_retime

        model = model or default_model()
        tool = tool or phase.world.tool.name
        return toppra_torque_retime(phase.vias, for_phase(model, tool, phase), JointLimits.servo(model))
    if method.startswith("quintic-") and method != "quintic-scaled":
        return quintic_timing(phase.vias, method[len("quintic-"):], limits, scale_to_limits=not raw)
    from bob_opt.timing import time_path

    return time_path(phase.vias, method, limits)


def time_plan(plan, method: str = "toppra", limits: JointLimits | None = None) -> TimedPlan:
    """Time every phase of ``plan`` with ``method`` (see :data:`bob_opt.timing.METHODS`)."""
    from bob_opt.timing import METHODS

    if method not in METHODS:
        raise InputError("timing", f"unknown timing method {method!r}; expected one of "
                                   f"{', '.join(METHODS)}")
    if limits is None:
        limits = JointLimits.servo(plan.model) if method == "toppra-torque" else JointLimits.from_model(plan.model)
    t0 = time.perf_counter()
    trajectories = [time_phase(ph, method, limits, model=plan.model, tool=plan.tool)
                    for ph in plan.phases]
    return TimedPlan(plan, method, trajectories, limits, time.perf_counter() - t0)


def via_schedule(traj: Trajectory, values) -> Callable:
    """Per-via ``values`` as a function of time (vectorised), interpolated at the
    trajectory's via times (evenly over its duration when the counts differ)."""
    times = traj.via_times
    if len(times) != len(values):
        times = np.linspace(0.0, traj.duration, len(values))
    return lambda t: np.interp(t, times, values)
