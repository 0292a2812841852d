"""Trajectory timing: the BOB report's quintic via-point solver and heuristics, TOPP-RA and
Ruckig retiming, one :class:`Trajectory` type, and motion metrics.

    >>> traj = time_path(vias, "toppra")          # vias: (k, 4) joint configurations
    >>> motion_metrics(traj, JointLimits.from_model(default_model())).duration
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from bob_opt._lazy import attach
from bob_opt.timing.methods import METHODS, RUN_TIMINGS

if TYPE_CHECKING:
    import bob_opt.physics.dynamics  # (a plain import: not one of this package's names)
    from bob_opt.timing.heuristics import ALLOCATIONS, quintic_timing, via_times
    from bob_opt.timing.limits import JointLimits
    from bob_opt.timing.metrics import MotionMetrics, motion_metrics
    from bob_opt.timing.quintic import quintic_spline
    from bob_opt.timing.trajectory import Trajectory, TrajectorySample

#: The public names: those imported for type checkers above, each loaded on first use.
__getattr__, __dir__, _names = attach(__name__)


def time_path(vias, method: str = "toppra", limits: JointLimits | None = None,
              dynamics: bob_opt.physics.dynamics.ArmDynamics | None = None) -> Trajectory:
    """Time a joint path with one of :data:`METHODS` (:mod:`~bob_opt.timing.registry`).

    ``quintic-*`` are the BOB report's heuristics as they are (limits not enforced);
    ``quintic-scaled`` is the acceleration heuristic scaled to just meet the velocity,
    acceleration and jerk limits; ``toppra`` is time-optimal under velocity and
    acceleration limits; ``toppra-torque`` is time-optimal under the servos' speed-torque
    line of ``dynamics`` (an :class:`~bob_opt.physics.dynamics.ArmDynamics`; default: the
    default arm model's bare arm with the standard tool) and ``limits``' velocities
    (:mod:`~bob_opt.timing.torque_retime`); ``topp3`` is time-optimal under the jerk
    limit too, exactly on the path (:mod:`~bob_opt.timing.topp3`); ``toppra-jerk`` is
    the shorter of ``topp3`` and TOPP-RA averaged over the shortest window that meets the
    jerk limit (:mod:`~bob_opt.timing.jerk_filter`); ``ruckig`` adds the jerk limit
    segment by segment.

    ``limits`` None: the default arm model's (:func:`bob_opt.model.default_model`); a
    plan's phases are timed with their own model's (:func:`bob_opt.timing.plan.time_plan`).
    """
    from bob_opt.timing.registry import TORQUE_METHODS, timer

    timed_by = timer(method)  # an unknown method's error before anything loads
    if limits is None or (method in TORQUE_METHODS and dynamics is None):
        from bob_opt.model.arm_model import default_model
        from bob_opt.timing.limits import JointLimits

        model = default_model() if dynamics is None else dynamics.model
        limits = limits or JointLimits.from_model(model)
        if method in TORQUE_METHODS and dynamics is None:
            from bob_opt.physics.dynamics import ArmDynamics

            dynamics = ArmDynamics(model)
    return timed_by(vias, limits, dynamics)


__all__ = sorted([*_names, "METHODS", "RUN_TIMINGS", "time_path"])
