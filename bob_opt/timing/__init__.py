"""Trajectory timing: the BOB report's quintic via-point solver and heuristics, TOPP-RA and
Ruckig retiming, one :class:`Trajectory` type, and motion metrics.

    >>> traj = time_path(vias, "toppra")          # vias: (k, 4) joint configurations
    >>> motion_metrics(traj, JointLimits.from_model()).duration
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from bob_opt._lazy import attach
from bob_opt.timing.methods import METHODS, RUN_TIMINGS

if TYPE_CHECKING:
    from bob_opt.timing.heuristics import ALLOCATIONS, quintic_timing, via_times
    from bob_opt.timing.limits import JointLimits
    from bob_opt.timing.metrics import MotionMetrics, motion_metrics
    from bob_opt.timing.quintic import quintic_spline
    from bob_opt.timing.trajectory import Trajectory, TrajectorySample

#: The public names: those imported for type checkers above, each loaded on first use.
__getattr__, __dir__, _names = attach(__name__)


def time_path(vias, method: str = "toppra", limits: JointLimits | None = None,
              dynamics=None) -> Trajectory:
    """Time a joint path with one of :data:`METHODS` (:mod:`~bob_opt.timing.registry`).

    ``quintic-*`` are the BOB report's heuristics as they are (limits not enforced);
    ``quintic-scaled`` is the acceleration heuristic scaled to just meet the velocity,
    acceleration and jerk limits; ``toppra`` is time-optimal under velocity and
    acceleration limits; ``toppra-torque`` is time-optimal under the servos' speed-torque
    line of ``dynamics`` (an :class:`~bob_opt.physics.dynamics.ArmDynamics`; default: the
    bare arm model with the standard tool) and ``limits``' velocities
    (:mod:`~bob_opt.timing.torque_retime`); ``topp3`` is time-optimal under the jerk
    limit too, exactly on the path (:mod:`~bob_opt.timing.topp3`); ``toppra-jerk`` is
    the shorter of ``topp3`` and TOPP-RA averaged over the shortest window that meets the
    jerk limit (:mod:`~bob_opt.timing.jerk_filter`); ``ruckig`` adds the jerk limit
    segment by segment.
    """
    from bob_opt.timing.registry import timer

    return timer(method)(vias, limits, dynamics)


__all__ = sorted([*_names, "METHODS", "RUN_TIMINGS", "time_path"])
