"""Trajectory timing: the BOB report's quintic via-point solver and heuristics, TOPP-RA and
Ruckig retiming, one :class:`Trajectory` type, and motion metrics.

    >>> traj = time_path(vias, "toppra")          # vias: (k, 4) joint configurations
    >>> motion_metrics(traj, JointLimits.from_model()).duration
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from bob_opt._lazy import attach
from bob_opt.errors import InputError
from bob_opt.timing.methods import METHODS, RUN_TIMINGS

if TYPE_CHECKING:
    from bob_opt.timing.heuristics import ALLOCATIONS, quintic_timing, via_times
    from bob_opt.timing.limits import JointLimits
    from bob_opt.timing.metrics import MotionMetrics, motion_metrics
    from bob_opt.timing.quintic import quintic_spline
    from bob_opt.timing.trajectory import Trajectory, TrajectorySample

#: The public names: those imported for type checkers above, each loaded on first use.
__getattr__, __dir__, _names = attach(__name__)


def time_path(vias, method: str = "toppra", limits: JointLimits | None = None) -> Trajectory:
    """Time a joint path with one of :data:`METHODS`.

    ``quintic-*`` are the BOB report's heuristics as they are (limits not enforced);
    ``quintic-scaled`` is the acceleration heuristic scaled to just meet the velocity,
    acceleration and jerk limits; ``toppra`` is time-optimal under velocity and
    acceleration limits; ``toppra-torque`` is time-optimal under the servos' speed-torque
    line (:mod:`~bob_opt.timing.torque_retime`); ``topp3`` is time-optimal under the jerk
    limit too, exactly on the path (:mod:`~bob_opt.timing.topp3`); ``toppra-jerk`` is
    the shorter of ``topp3`` and TOPP-RA averaged over the shortest window that meets the
    jerk limit (:mod:`~bob_opt.timing.jerk_filter`); ``ruckig`` adds the jerk limit
    segment by segment.
    """
    from bob_opt.timing.heuristics import ALLOCATIONS, quintic_timing
    from bob_opt.timing.limits import JointLimits

    limits = limits or JointLimits.from_model()
    if method == "toppra":
        from bob_opt.timing.toppra_retime import toppra_retime

        return toppra_retime(vias, limits)
    if method == "toppra-torque":  # the bare arm with the standard tool; per phase, see time_plan
        from bob_opt.model.arm_model import default_model
        from bob_opt.model.dynamics import ArmDynamics
        from bob_opt.timing.torque_retime import toppra_torque_retime

        return toppra_torque_retime(vias, ArmDynamics(default_model()))
    if method == "toppra-jerk":
        from bob_opt.timing.jerk_filter import toppra_jerk_retime

        return toppra_jerk_retime(vias, limits)
    if method == "topp3":
        from bob_opt.timing.topp3 import topp3_retime

        return topp3_retime(vias, limits)
    if method == "ruckig":
        from bob_opt.timing.ruckig_retime import ruckig_retime

        return ruckig_retime(vias, limits)
    if method == "quintic-scaled":
        return quintic_timing(vias, "acceleration", limits, scale_to_limits=True)
    if method.startswith("quintic-") and method[len("quintic-"):] in ALLOCATIONS:
        return quintic_timing(vias, method[len("quintic-"):], limits)
    raise InputError("timing", f"unknown timing method {method!r}; expected one of "
                               f"{', '.join(METHODS)}")


__all__ = sorted([*_names, "METHODS", "RUN_TIMINGS", "time_path"])
