"""Ruckig retiming: jerk-limited, from offline calculations only.

Ruckig's Community build sends trajectories with intermediate waypoints
(``intermediate_positions``) to a remote API. This module never uses that: it makes one
offline ``Ruckig.calculate`` call per segment, from the state at via i to the state at
via i+1, all joints time-synchronised (Ruckig's default), and joins the segments.

The state (velocity, acceleration) at each interior via comes from a smooth path through
the vias: the C4 quintic spline through the vias at TOPP-RA's via times (the time-optimal
speed profile along the path, without a jerk limit), scaled uniformly until it meets the
velocity, acceleration and jerk limits. Those via times put the speed where the path
allows it; the BOB report's heuristics, scaled the same way, gave 1.3-4x longer trajectories. When Ruckig rejects a via state (it can
when a velocity near the limit meets an acceleration that would overshoot it), that via
is retried with zero acceleration, then half the velocity, then at rest, and the
fallback is recorded. Every Result code is checked.

Each calculated segment is a sequence of constant-jerk phases per joint; they are
converted exactly into cubic pieces of the :class:`Trajectory`.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.interpolate import PPoly

from bob_opt.errors import InputError, TimingError
from bob_opt.timing.heuristics import LIMIT_MARGIN
from bob_opt.timing.metrics import limit_scale_factor
from bob_opt.timing.quintic import quintic_spline
from bob_opt.timing.limits import JointLimits
from bob_opt.timing.quintic import check_vias, distinct_vias
from bob_opt.timing.trajectory import Trajectory

_STATE_MARGIN = 0.98
_FALLBACKS = ("zero_acceleration", "half_velocity", "at_rest")


def smooth_via_path(vias: np.ndarray, limits: JointLimits) -> Trajectory:
    """The C4 quintic through ``vias`` at TOPP-RA's via times, scaled to all limits."""
    from bob_opt.timing.toppra_retime import toppra_retime

    optimal = toppra_retime(vias, limits)
    spline = quintic_spline(vias, optimal.via_times, "quintic-toppra-times")
    k = limit_scale_factor(spline, limits, margin=LIMIT_MARGIN)
    return spline.time_scaled(k, scale_factor=k)


def ruckig_retime(vias, limits: JointLimits) -> Trajectory:
    """Jerk-limited trajectory through ``vias`` [rad], shape (k, n), at rest at the ends."""
    from ruckig import InputParameter, Result, Ruckig, RuckigError
    from ruckig import Trajectory as RuckigTrajectory

    t_start = time.perf_counter()
    original = check_vias(vias)
    n = original.shape[1]
    if n != limits.n:
        raise InputError("vias", f"expected {limits.n} joints per via, got {n}")
    v, twin = distinct_vias(original)
    if len(v) < 2:
        raise InputError("vias", "all vias are the same configuration: nothing to time")
    smooth = smooth_via_path(v, limits)
    vel = smooth.velocity(smooth.via_times)
    acc = smooth.acceleration(smooth.via_times)
    vel = np.clip(vel, -_STATE_MARGIN * limits.velocity, _STATE_MARGIN * limits.velocity)
    acc = np.clip(acc, -_STATE_MARGIN * limits.acceleration, _STATE_MARGIN * limits.acceleration)
    vel[0] = vel[-1] = 0.0
    acc[0] = acc[-1] = 0.0

    otg = Ruckig(n)
    inp = InputParameter(n)
    inp.max_velocity = limits.velocity.tolist()
    inp.max_acceleration = limits.acceleration.tolist()
    inp.max_jerk = limits.jerk.tolist()
    out = RuckigTrajectory(n)

    breaks, coeffs, via_times = [0.0], [], [0.0]
    fallbacks: list[tuple[int, str]] = []
    calc_time = 0.0
    state = (v[0], np.zeros(n), np.zeros(n))
    for i in range(1, len(v)):
        targets = _target_states(v[i], vel[i], acc[i], last=(i == len(v) - 1))
        result = None
        for attempt, (tv, ta) in enumerate(targets):
            inp.current_position, inp.current_velocity, inp.current_acceleration = (
                s.tolist() for s in state)
            inp.target_position = v[i].tolist()
            inp.target_velocity = tv.tolist()
            inp.target_acceleration = ta.tolist()
            t0 = time.perf_counter()
            try:
                result = otg.calculate(inp, out)
            except RuckigError as exc:
                result = f"RuckigError: {exc}"
            calc_time += time.perf_counter() - t0
            if result == Result.Working:
                if attempt:
                    fallbacks.append((i, _FALLBACKS[attempt - 1]))
                break
        if result != Result.Working:
            raise TimingError(f"Ruckig could not reach via {i} of {len(v) - 1} even at rest: "
                              f"{result}")
        seg_breaks, seg_coeffs = _segment_pieces(out, n)
        t_off = breaks[-1]
        breaks.extend((t_off + seg_breaks[1:]).tolist())
        coeffs.append(seg_coeffs)
        via_times.append(breaks[-1])
        state = (v[i], np.asarray(inp.target_velocity), np.asarray(inp.target_acceleration))

    pp = PPoly(np.concatenate(coeffs, axis=1), np.asarray(breaks), extrapolate=False)
    return Trajectory(pp, np.asarray(via_times)[twin], original.copy(), "ruckig", {
        "compute_time": time.perf_counter() - t_start,
        "calculate_time": calc_time,
        "calculate_time_per_segment": calc_time / (len(v) - 1),
        "fallbacks": fallbacks,
    })


def _target_states(pos, vel, acc, last: bool):
    zero = np.zeros_like(pos)
    if last:
        return [(zero, zero)]
    return [(vel, acc), (vel, zero), (0.5 * vel, zero), (zero, zero)]


def _segment_pieces(traj, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Exact cubic pieces of one calculated Ruckig trajectory.

    Returns breakpoints (m+1,) from 0 and coefficients (4, m, n), highest power first.
    """
    profiles = traj.profiles[0]
    phase_starts = []
    for d in range(n):
        prof = profiles[d]
        if prof.brake.duration > 0 or getattr(prof, "accel").duration > 0:
            raise TimingError("Ruckig used a pre-trajectory brake profile; the via state "
                              "was outside the limits")
        phase_starts.append(np.concatenate([[0.0], np.cumsum(prof.t)]))
    duration = float(traj.duration)
    cuts = np.unique(np.concatenate(phase_starts + [[duration]]))
    cuts = cuts[cuts <= duration + 1e-12]
    keep = np.concatenate([[True], np.diff(cuts) > 1e-12])
    cuts = cuts[keep]
    cuts[-1] = duration
    starts = cuts[:-1]
    c = np.empty((4, len(starts), n))
    for d in range(n):
        prof = profiles[d]
        bounds = phase_starts[d]
        k = np.clip(np.searchsorted(bounds, starts + 1e-12, side="right") - 1, 0, 6)
        tau = starts - bounds[k]
        j = np.asarray(prof.j)[k]
        a0 = np.asarray(prof.a)[k]
        v0 = np.asarray(prof.v)[k]
        p0 = np.asarray(prof.p)[k]
        c[0, :, d] = j / 6.0
        c[1, :, d] = (a0 + j * tau) / 2.0
        c[2, :, d] = v0 + a0 * tau + 0.5 * j * tau**2
        c[3, :, d] = p0 + v0 * tau + 0.5 * a0 * tau**2 + j * tau**3 / 6.0
    return cuts, c
