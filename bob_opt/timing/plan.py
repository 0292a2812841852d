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

if TYPE_CHECKING:  # the stage before's value, for its type (planning is slow to import)
    from bob_opt.model.arm_model import ArmModel
    from bob_opt.planning.plan import Plan

#: The duration [s] of a phase that does not move and is not a hold.
STILL = 0.05


@dataclass(frozen=True)
class TimedPlan:
    """A plan with one trajectory per phase, timed by ``method``."""

    plan: Plan
    method: str
    trajectories: tuple[Trajectory, ...]
    limits: JointLimits
    timing_time: float = 0.0
    #: ``toppra-torque``'s margin when it was not the default, else None
    torque_margin: float | None = None

    @property
    def model(self) -> ArmModel:
        return self.plan.model

    @property
    def duration(self) -> float:
        return float(sum(tr.duration for tr in self.trajectories))


def moves(phase) -> bool:
    """Whether the phase moves the arm (holds and zero-length paths do not)."""
    return phase.kind != "hold" and np.abs(np.diff(phase.vias, axis=0)).max(initial=0.0) >= 1e-9


def time_phase(phase, method: str, limits: JointLimits, raw: bool = False, model=None,
               tool: str | None = None, torque_margin: float | None = None) -> Trajectory:
    """A phase's trajectory by ``method``. The quintic heuristics are scaled to the
    limits, as ``bob run`` executes them, unless ``raw`` (for comparing them as the BOB
    report used them). A phase that does not move is a hold. ``toppra-torque`` times it
    to the torque of ``model``'s servos with ``tool`` (default, both: the phase world's) and
    the phase's payload, within ``torque_margin`` of their speed-torque line (default
    :data:`bob_opt.physics.dynamics.DEFAULT_MARGIN`), and the servos' velocity limits."""
    from bob_opt.timing.registry import TORQUE_METHODS, timer

    timed_by = timer(method)
    if not moves(phase):
        return hold(phase.vias[0], phase.duration if phase.kind == "hold" else STILL)
    if method in TORQUE_METHODS:
        from bob_opt.physics.dynamics import DEFAULT_MARGIN, for_phase

        model = model or phase.world.model
        tool = tool or phase.world.tool.name
        margin = DEFAULT_MARGIN if torque_margin is None else torque_margin
        return timed_by(phase.vias, JointLimits.servo(model), for_phase(model, tool, phase, margin))
    if method.startswith("quintic-") and method != "quintic-scaled":
        return quintic_timing(phase.vias, method[len("quintic-"):], limits, scale_to_limits=not raw)
    return timed_by(phase.vias, limits)


def time_plan(plan: Plan, method: str = "toppra", limits: JointLimits | None = None,
              torque_margin: float | None = None) -> TimedPlan:
    """Time every phase of ``plan`` with ``method`` (see :data:`bob_opt.timing.METHODS`);
    ``torque_margin``: the share of the servos' speed-torque line ``toppra-torque`` may
    use, in (0, 1] (default :data:`bob_opt.physics.dynamics.DEFAULT_MARGIN`)."""
    from bob_opt.timing.methods import check_torque_margin
    from bob_opt.timing.registry import TORQUE_METHODS, timer

    timer(method)  # a known method, before anything is timed
    if torque_margin is not None:
        if method not in TORQUE_METHODS:
            raise InputError("torque_margin", f"only {', '.join(TORQUE_METHODS)} times to the "
                             f"servos' torque, not {method!r}")
        check_torque_margin(torque_margin)
    if limits is None:
        limits = (JointLimits.servo(plan.model) if method in TORQUE_METHODS
                  else JointLimits.from_model(plan.model))
    t0 = time.perf_counter()
    trajectories = tuple(time_phase(ph, method, limits, model=plan.model, tool=plan.tool,
                                    torque_margin=torque_margin) for ph in plan.phases)
    return TimedPlan(plan, method, trajectories, limits, time.perf_counter() - t0, torque_margin)


def via_schedule(traj: Trajectory, values) -> Callable:
    """Per-via ``values`` as a function of time (vectorised), interpolated at the
    trajectory's via times (evenly over its duration when the counts differ)."""
    times = traj.via_times
    if len(times) != len(values):
        times = np.linspace(0.0, traj.duration, len(values))
    return lambda t: np.interp(t, times, values)
