"""Every timing method, by name, as one function ``(vias, limits, dynamics) ->
Trajectory``: the one place a method's name meets its code (:data:`TIMERS`; the names
alone, for checking input without loading this, are :data:`bob_opt.timing.methods.METHODS`).

``limits`` are the joint limits (:meth:`~bob_opt.timing.limits.JointLimits.from_model`;
for ``toppra-torque``, the velocities it may reach: :meth:`~bob_opt.timing.limits.
JointLimits.servo`). ``dynamics`` is an :class:`~bob_opt.physics.dynamics.ArmDynamics`, the
torque model ``toppra-torque`` times to (its margin included); the others take None.
Nothing here chooses an arm model: the caller's limits and dynamics carry it
(:func:`bob_opt.timing.time_path` is the entry point that picks the default).
"""

from __future__ import annotations

from functools import partial
from typing import TYPE_CHECKING, Callable

from bob_opt.errors import InputError
from bob_opt.timing.methods import METHODS

if TYPE_CHECKING:
    from bob_opt.physics.dynamics import ArmDynamics
    from bob_opt.timing.limits import JointLimits
    from bob_opt.timing.trajectory import Trajectory

Timer = Callable[..., "Trajectory"]


def _toppra(vias, limits: JointLimits, dynamics: ArmDynamics | None = None) -> Trajectory:
    from bob_opt.timing.toppra_retime import toppra_retime

    return toppra_retime(vias, limits)


def _toppra_torque(vias, limits: JointLimits, dynamics: ArmDynamics | None = None) -> Trajectory:
    from bob_opt.physics.dynamics import ArmDynamics
    from bob_opt.timing.torque_retime import toppra_torque_retime

    if dynamics is None:
        raise InputError("dynamics", "toppra-torque times to the servos' torque: give the arm's "
                                     "dynamics (an ArmDynamics of its model)")
    return toppra_torque_retime(vias, dynamics, limits)


def _toppra_jerk(vias, limits: JointLimits, dynamics: ArmDynamics | None = None) -> Trajectory:
    from bob_opt.timing.jerk_filter import toppra_jerk_retime

    return toppra_jerk_retime(vias, limits)


def _topp3(vias, limits: JointLimits, dynamics: ArmDynamics | None = None) -> Trajectory:
    from bob_opt.timing.topp3 import topp3_retime

    return topp3_retime(vias, limits)


def _ruckig(vias, limits: JointLimits, dynamics: ArmDynamics | None = None) -> Trajectory:
    from bob_opt.timing.ruckig_retime import ruckig_retime

    return ruckig_retime(vias, limits)


def _quintic(allocation: str, scaled: bool, vias, limits: JointLimits,
             dynamics: ArmDynamics | None = None) -> Trajectory:
    from bob_opt.timing.heuristics import quintic_timing

    return quintic_timing(vias, allocation, limits, scale_to_limits=scaled)


#: name -> timer. ``quintic-*`` are the BOB report's heuristics as they are (limits not
#: enforced); ``quintic-scaled`` is the acceleration heuristic scaled to the limits.
TIMERS: dict[str, Timer] = {
    "quintic-linear": partial(_quintic, "linear", False),
    "quintic-velocity": partial(_quintic, "velocity", False),
    "quintic-acceleration": partial(_quintic, "acceleration", False),
    "quintic-scaled": partial(_quintic, "acceleration", True),
    "toppra": _toppra,
    "toppra-torque": _toppra_torque,
    "toppra-jerk": _toppra_jerk,
    "topp3": _topp3,
    "ruckig": _ruckig,
}
#: The methods that time to the servos' torque (they take ``dynamics``).
TORQUE_METHODS = ("toppra-torque",)
assert tuple(TIMERS) == METHODS, "methods.METHODS and TIMERS name the same methods"


def timer(method: str) -> Timer:
    """The timer of ``method``, or :class:`InputError` naming the methods there are."""
    try:
        return TIMERS[method]
    except (KeyError, TypeError):
        raise InputError("timing", f"unknown timing method {method!r}; expected one of "
                                   f"{', '.join(METHODS)}") from None
