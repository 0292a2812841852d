"""Checks a timed trajectory must pass before the arm moves.

* joint position limits, sampled every 1 ms;
* velocity and acceleration limits (peak / limit <= 1, from :func:`motion_metrics`);
* the swept collision check of the trajectory as timed (its 1 ms polyline), in the
  collision world of the phase it belongs to, with the buzzer loop's angle when the tool
  has one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bob_opt.collision.swept import SweptResult, check_path
from bob_opt.collision.world import CollisionWorld
from bob_opt.model.arm_model import ArmModel
from bob_opt.timing.limits import JointLimits
from bob_opt.timing.metrics import MotionMetrics, motion_metrics
from bob_opt.timing.trajectory import Trajectory, sample_times

_TOL = 1e-6


@dataclass(frozen=True)
class Verification:
    """What the checks found. ``problems`` is empty when the trajectory may run."""

    metrics: MotionMetrics
    swept: SweptResult | None
    problems: tuple[str, ...]
    peak_load: float | None = None  # the largest needed / available torque, if checked

    @property
    def ok(self) -> bool:
        return not self.problems


def verify_trajectory(traj: Trajectory, model: ArmModel, limits: JointLimits,
                      world: CollisionWorld | None, loop_angle=None, dt: float = 1e-3,
                      resolution: float = 1e-3, dynamics=None) -> Verification:
    """Check ``traj`` against the limits, when ``dynamics`` is given (an
    :class:`~bob_opt.physics.dynamics.ArmDynamics`) against the torque the servos have at
    each sample's speed, and when ``world`` is given, for collisions.

    Args:
        loop_angle: The buzzer loop angle [rad] as a vectorised function of time, for
            tools with a loop (None keeps the world's fixed angle).
    """
    problems = []
    t = sample_times(traj.duration, dt)
    q = traj.position(t)
    over = np.maximum(q - model.upper, model.lower - q)
    if np.any(over > _TOL):
        k, j = np.unravel_index(np.argmax(over), over.shape)
        problems.append(f"joint {j + 1} passes its limit by {over[k, j]:.4f} rad at t = {t[k]:.3f} s")
    m = motion_metrics(traj, limits)
    for name, ratio in (("velocity", m.velocity_ratio), ("acceleration", m.acceleration_ratio)):
        if ratio.max() > 1.0 + _TOL:
            worst = int(np.argmax(ratio))
            problems.append(f"joint {worst + 1} {name} reaches {ratio[worst]:.2f} x its limit")
    peak_load = None
    if dynamics is not None and traj.duration > 0:
        s = traj.sample(t)
        need = dynamics.torque(s.position, s.velocity, s.acceleration)
        avail = dynamics.available(s.velocity)
        load = np.abs(need) / np.maximum(avail, 1e-12)
        peak_load = float(load.max())
        if peak_load > 1.0 + _TOL:
            k, j = np.unravel_index(np.argmax(load), load.shape)
            problems.append(f"joint {j + 1} needs {abs(need[k, j]):.2f} N m at t = {t[k]:.3f} s, "
                            f"more than the {avail[k, j]:.2f} N m its servo has at "
                            f"{abs(s.velocity[k, j]):.2f} rad/s ({dynamics.margin:.0%} of its line)")
    swept = None
    if world is not None:
        path = q
        if loop_angle is not None:
            path = np.column_stack([q, loop_angle(t)])
        swept = check_path(world, path, resolution)
        if not swept.ok:
            assert swept.contact_index is not None
            at = int(swept.contact_index)
            problems.append(f"collision: {swept.contact} at t = {t[min(at, len(t) - 1)]:.3f} s")
    return Verification(m, swept, tuple(problems), peak_load)
