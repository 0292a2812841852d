"""Online monitoring of a motion against its collision world, from the *measured* arm.

The plan was checked for collisions; the arm only follows it to within its tracking
error. :class:`ClearanceMonitor` is called by the executor every control cycle with the
measured configuration and stops the motion (:class:`~bob_opt.errors.CollisionRisk`)

* when the measured arm's clearance in the phase's collision world (the same world,
  held object and allowed contacts the plan was verified in) falls under ``margin``.
  A query far from everything is answered by the sphere covers' compiled lower bound
  (:meth:`~bob_opt.collision.motion.MotionChecker.lower_bound`, microseconds), and
  only one nearer asks FCL (60-300 us). Neither is made every cycle: as in the swept check
  (:mod:`bob_opt.collision.swept`), no robot point moves more than sum_i R_i |dq_i| for
  a joint motion dq, so after a query that found clearance c the next is due before the
  measured motion since, plus twice the last cycle's, could use up c - margin. Far from
  everything that is every ``every`` cycles at most; near an obstacle, every cycle;
* when the measured tip is further from the planned tip path than the plan's clearance
  leaves room for: min(planned clearance - margin, ``tip_limit``) -- every cycle, a
  forward-kinematics evaluation. The distance is to the nearest point of the planned
  path within :data:`WINDOW` of the present time: an arm that lags along its path (every
  servo does, at the start of a motion) stays as clear as the path itself.

The stop is commanded as soon as a check fails; the arm then brakes over its servos'
velocity-loop response (~25 ms), coasting about 2.5-3.5 mm at 1.2-1.8 rad/s on the
emulated arm. The margin is therefore also the braking room: 1 mm (the default) is
enough at low speed; for fast motion near what the plan did not know about, raise it.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np
from numba import njit

from bob_opt import _precompile
from bob_opt._geometry import distance_to_segments, polyline_segments
from bob_opt.collision.motion import MotionChecker
from bob_opt.collision.swept import motion_radii
from bob_opt.control.modes import MONITOR_MARGIN
from bob_opt.errors import CollisionRisk
from bob_opt.kinematics.forward import FrameEvaluator, place_bodies

#: The tip deviation allowed never goes below this [m]: tracking alone reaches it, and a
#: plan with less room than that is caught by the clearance check instead.
MIN_TIP_LIMIT = 0.002
#: [s] either side of the present time in which the planned path is searched.
WINDOW = 0.25
#: Measured clearances are exact up to margin + this [m]; pairs further apart are skipped.
CUTOFF = 0.02
#: [m] A query whose sphere-cover bound clears the cutoff by this much is answered by
#: the bound (the cutoff, as FCL would give it: FCL's own error is far smaller).
_CLEAR_BY = 1e-6


@njit(cache=True)
def tip_deviation(q, consts, joints, stage, tail, a, ab, length2, lo, hi):
    """The distance [m] from the tip of configuration ``q`` (the one body of a
    :class:`~bob_opt.kinematics.forward.PlacedFrames`) to the nearest of the segments
    ``lo:hi`` from ``a`` along ``ab`` (squared lengths ``length2``): the monitor's
    per-cycle check in one compiled call, where numpy's per-call overheads cost ~70 us."""
    frame = np.empty((1, 1, 4, 4))
    place_bodies(q.reshape(1, q.shape[0]), consts, joints, stage, tail, frame)
    best = np.inf
    for m in range(lo, hi):
        dot = 0.0
        for d in range(3):
            dot += (frame[0, 0, d, 3] - a[m, d]) * ab[m, d]
        w = min(max(dot / length2[m], 0.0), 1.0)
        dist2 = 0.0
        for d in range(3):
            e = frame[0, 0, d, 3] - a[m, d] - w * ab[m, d]
            dist2 += e * e
        best = min(best, dist2)
    return np.sqrt(best)


class ClearanceMonitor:
    """Stops a motion before the measured arm reaches what the plan avoided.

    Args:
        world: The phase's :class:`~bob_opt.collision.world.CollisionWorld`.
        trajectory: The phase's planned trajectory (q_des(t)).
        planned_clearance: The plan's minimum clearance over the phase [m] (inf: unknown).
        margin: Stop when the measured clearance falls under this [m].
        every: Check the clearance at least every this many cycles.

        tip_limit: The most [m] the measured tip may deviate from the planned one.
        loop: The buzzer loop's angle [rad] as a function of time, for a tool with one.
    """

    def __init__(self, world, trajectory, planned_clearance: float = math.inf,
                 margin: float = MONITOR_MARGIN, every: int = 10, tip_limit: float = 0.010,
                 loop: Callable[[float], float] | None = None) -> None:
        self.world = world
        self.trajectory = trajectory
        self.margin = margin
        self.every = max(1, int(every))
        self.loop = loop
        room = planned_clearance - margin if math.isfinite(planned_clearance) else tip_limit
        self.tip_limit = max(min(room, tip_limit), MIN_TIP_LIMIT)
        self.cycles = 0
        self.queries = 0  # clearance queries made
        self.min_clearance = math.inf  # the least measured clearance seen [m]
        self._radii = motion_radii(world).tolist()
        # The covers' compiled lower bound answers the queries far from everything (most
        # of them) in microseconds; they cover the arm's joints only, not a buzzer loop.
        self._covers = (MotionChecker(world) if loop is None and world.bounds is not None
                        else None)
        self._previous: list[float] | None = None

        self._moved = 0.0  # bound on any point's motion since the last query [m]
        self._room = -1.0  # what that motion may reach before the next query [m]
        self._since = 0  # cycles since the last query
        self.max_tip_deviation = 0.0  # [m]
        tool = world.model.tool(world.tool)
        self._tip = FrameEvaluator(world.model.chain_with_tool(tool), (f"{tool.name}_tip",))
        placed = self._tip.placed([0], np.eye(4)[None])  # the tip, for the compiled check
        self._placed = (placed.consts, placed.joints, placed.stage, placed.tail)
        # the planned tip path, once, at 1 ms (interpolated per cycle: its error over 1 ms
        # of a smooth path is microns)
        self._dt = 1e-3
        n = int(math.ceil(trajectory.duration / self._dt)) + 1
        self._planned = self._tip(trajectory.position(np.minimum(np.arange(n) * self._dt,
                                                                 trajectory.duration)))[:, 0, :3, 3]
        self._segments = polyline_segments(self._planned) if n > 1 else None
        # Each kernel once, here: a first call compiles it on a machine whose cache is
        # cold, which must not happen in the control loop (a stall the servos' Bus
        # Watchdog would see).
        q0 = np.ascontiguousarray(trajectory.position(0.0), dtype=float)
        _precompile.ready("monitor")  # (a first run: the helper may be compiling them)
        if self._segments is not None:
            tip_deviation(q0, *self._placed, *self._segments, 0, 1)
        if self._covers is not None:
            self._covers.lower_bound(q0, CUTOFF)

    def planned_tip(self, t: float) -> np.ndarray:
        """The planned tip [m] at time ``t`` [s] (held at the ends)."""
        x = min(max(t, 0.0), self.trajectory.duration) / self._dt
        k = min(int(x), len(self._planned) - 2) if len(self._planned) > 1 else 0
        if len(self._planned) == 1:
            return self._planned[0]
        w = min(x - k, 1.0)
        return (1.0 - w) * self._planned[k] + w * self._planned[k + 1]

    def _window(self, t: float) -> tuple[int, int]:
        """The planned path's points ``lo:hi`` within :data:`WINDOW` of ``t``."""
        return (max(0, int((t - WINDOW) / self._dt)),
                min(len(self._planned), int((t + WINDOW) / self._dt) + 2))

    def path_deviation(self, t: float, tip: np.ndarray) -> float:
        """The distance [m] from ``tip`` to the planned tip path near time ``t``."""
        lo, hi = self._window(t)
        if hi - lo < 2 or self._segments is None:  # no segment in the window: the point
            near = self._planned[lo:hi] if hi > lo else self.planned_tip(t)[None]
            return float(np.linalg.norm(tip - near[0]))
        a, ab, length2 = self._segments
        return float(distance_to_segments(tip[None], a[lo:hi - 1], ab[lo:hi - 1],
                                          length2[lo:hi - 1])[0])

    def __call__(self, t: float, q: np.ndarray) -> None:
        world = self.world
        lo, hi = self._window(t)
        if hi - lo < 2 or self._segments is None:
            deviation = self.path_deviation(t, self._tip(q)[0, :3, 3])
        else:  # the same distance, compiled (to within rounding)
            deviation = float(tip_deviation(np.asarray(q, dtype=float), *self._placed,
                                            *self._segments, lo, hi - 1))
        self.max_tip_deviation = max(self.max_tip_deviation, deviation)
        if deviation > self.tip_limit:
            raise CollisionRisk(
                f"the tip is {deviation * 1000:.1f} mm from its planned path at t = {t:.3f} s, "
                f"more than the {self.tip_limit * 1000:.1f} mm the plan's clearance allows; "
                f"stopped the arm", None, deviation)
        config = np.asarray(q, dtype=float) if self.loop is None else np.append(q, self.loop(t))
        step = 0.0
        moved = config.tolist()
        if self._previous is not None:  # sum_i R_i |dq_i|, in Python floats (4 terms)
            for a, b, r in zip(moved, self._previous, self._radii):
                step += abs(a - b) * r
        self._previous = moved
        self._moved += step
        self._since += 1
        if self._moved + 2.0 * step >= self._room or self._since >= self.every:
            cutoff = self.margin + CUTOFF
            self.queries += 1
            self._moved, self._since = 0.0, 0
            far = cutoff + _CLEAR_BY
            if self._covers is not None and self._covers.lower_bound(config, far) >= far:
                distance, pair = cutoff, ("", "")  # every pair beyond: the exact query's answer
            else:
                found = world.clearance(config, cutoff=cutoff)
                distance, pair = found.distance, found.pair
            self._room = distance - self.margin
            self.min_clearance = min(self.min_clearance, distance)
            if distance < self.margin:
                raise CollisionRisk(
                    f"{pair[0]} is {distance * 1000:.2f} mm from {pair[1]} at t = {t:.3f} s, "
                    f"under the {self.margin * 1000:.1f} mm margin; stopped the arm", pair,
                    distance)
        self.cycles += 1


def warm_up() -> None:
    """Compile (or load from the cache) :func:`tip_deviation` with the argument types the
    monitor passes: a tip carried by a frame, the planned tip path taken out of stacked
    transforms (for :mod:`bob_opt._precompile`)."""
    steps = np.ascontiguousarray(np.broadcast_to(np.eye(4), (2, 4, 4)))
    one = np.zeros(1, dtype=np.int64)
    planned = np.broadcast_to(np.eye(4), (2, 1, 4, 4)).copy()[:, 0, :3, 3]
    tip_deviation(np.zeros(2), steps, np.arange(2, dtype=np.int64), one + 2,
                  np.ascontiguousarray(steps[:1]), *polyline_segments(planned), 0, 1)
