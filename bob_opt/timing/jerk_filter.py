"""``toppra-jerk``: jerk-limited and near time-optimal, the shorter of two timings of
TOPP-RA's path (:func:`toppra_jerk_retime`):

* the third-order TOPP (:mod:`~bob_opt.timing.topp3`), jerk-limited time-optimal on the
  path itself: the shorter on pick-and-place moves and short lines, where TOPP-RA's
  profile is mostly ramps;
* a jerk-limited pass over the time-optimal profile (:func:`averaged`, below): the
  shorter on long paths through many close vias, whose spline bends to and fro, because
  averaging cuts those bends a little where the exact path makes the jerk bind.

The pass: TOPP-RA's trajectory meets the velocity and acceleration limits in the least time, but
its acceleration changes in steps. This method averages the whole trajectory over a
sliding window of ``tau`` seconds (a box filter, with the ends held at rest before and
after):

    q_f(t) = (1 / tau) * integral of q over [t - tau, t]

* Averaging never raises a peak: |q_f'| <= max |q'| and |q_f''| <= max |q''|, so the
  velocity and acceleration limits still hold.
* The jerk of q_f is (q''(t) - q''(t - tau)) / tau: the smallest ``tau`` for which that
  stays within the jerk limit is found by bisection on the sampled acceleration, then
  checked on the result at 0.1 ms (and widened by 2 % until it holds).
* The trajectory starts and ends at rest at the same configurations, ``tau`` later.
* Where the path is a straight line in joint space the average stays on it; at a bend
  the averaged motion cuts inside by the path's curvature over what it travels in
  ``tau``, so interior vias are passed near, not through (``bob bench timing`` and the
  tests give the deviation). TOPP-RA is slow exactly at sharp bends, so the cut is
  small; verification sweeps the result against the scene like any other method's.

For a single joint this is the classic construction of the time-optimal jerk-limited
S-curve from the acceleration-limited trapezoid (a window of a_max / j_max). Where
TOPP-RA switches straight from full acceleration to full deceleration -- on the short
moves of a task it mostly does -- the window has to be twice that. So the method also
times the path with the speed capped below TOPP-RA's own peak (:data:`SPEED_CAPS`),
which puts a short cruise between the two and halves the window, and keeps the
shortest result.

The result is exact: the filtered position is again a piecewise polynomial (one degree
higher), from differences of the antiderivative of TOPP-RA's, piece by piece.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
from scipy.interpolate import PPoly

from bob_opt.errors import TimingError
from bob_opt.timing.limits import JointLimits
from bob_opt.timing.trajectory import Trajectory

_SAMPLE = 2.5e-4  # [s] acceleration samples for the window search
_CHECK = 1e-4  # [s] jerk samples of the result
#: Speed caps tried, as fractions of TOPP-RA's peak joint speed (1: TOPP-RA as it is).
SPEED_CAPS = (1.0, 0.8, 0.75, 0.7, 0.65)


def _padded(pp: PPoly, tau: float) -> PPoly:
    """``pp`` held at its end values for ``tau`` before its start and after its end."""
    c = pp.c
    k, m, n = c.shape
    out = np.zeros((k, m + 2, n))
    out[:, 1:-1] = c
    out[-1, 0] = pp(pp.x[0])
    out[-1, -1] = pp(pp.x[-1])
    x = np.concatenate([[pp.x[0] - tau], pp.x, [pp.x[-1] + tau]])
    return PPoly(out, x, extrapolate=False)


def box_filtered(pp: PPoly, tau: float) -> PPoly:
    """The moving average of ``pp`` over ``tau`` [s], as a piecewise polynomial on
    [0, duration + tau]."""
    x0, T = float(pp.x[0]), float(pp.x[-1] - pp.x[0])
    Q = _padded(pp, tau).antiderivative()
    b = np.unique(np.concatenate([pp.x - x0, pp.x - x0 + tau, [0.0, T + tau]]))
    b = b[(b >= 0.0) & (b <= T + tau)]
    b = b[np.concatenate([[True], np.diff(b) > 1e-12])]
    b[-1] = T + tau
    deg = Q.c.shape[0] - 1
    # Each piece of the average is one polynomial: its Taylor coefficients at the piece's
    # middle are differences of Q's derivatives there (no fitting: exact on pieces of
    # any length), re-expanded about the piece's start.
    mid, h = 0.5 * (b[:-1] + b[1:]), np.diff(b)
    fact = np.cumprod(np.r_[1.0, np.arange(1, deg + 1)])
    a_k = np.stack([(Q(x0 + mid, nu=k) - Q(x0 + mid - tau, nu=k)) / (tau * fact[k])
                    for k in range(deg + 1)])  # (deg + 1, pieces, n), about the middle
    coef = np.zeros_like(a_k)  # about the start: P(s) = sum_k a_k (s - h/2)^k
    for k in range(deg + 1):
        for i in range(k + 1):
            coef[i] += a_k[k] * (math.comb(k, i) * (-0.5 * h) ** (k - i))[:, None]
    return PPoly(coef[::-1], b, extrapolate=False)


def _window(acc: PPoly, x0: float, T: float, jerk: np.ndarray, n: int) -> float:
    """The shortest window [s] over which the sampled acceleration, zero outside
    [0, T], changes by at most ``jerk`` times the window, per joint."""
    pad = int(np.ceil(2.0 * float(np.max(np.abs(acc(np.linspace(x0, x0 + T, 64))))) /
                      float(jerk.min()) / _SAMPLE)) + 2
    t = np.arange(0.0, T + _SAMPLE, _SAMPLE)
    a = np.zeros((len(t) + 2 * pad, n))
    a[pad:pad + len(t)] = acc(x0 + np.minimum(t, T))

    def ok(k: int) -> bool:
        return bool(np.all(np.abs(a[k:] - a[:-k]).max(axis=0) <= jerk * k * _SAMPLE))

    hi = max(1, pad // 2)
    while not ok(hi):
        hi = min(2 * hi, len(a) - 1)
        if hi == len(a) - 1:
            break
    lo = 0
    while hi - lo > 1:  # the smallest k that holds, if holding is monotone
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return hi * _SAMPLE


def jerk_filter(traj: Trajectory, limits: JointLimits, method: str = "toppra-jerk") -> Trajectory:
    """``traj`` averaged over the shortest window that keeps its jerk within
    ``limits.jerk``, at rest at both ends (see the module docstring)."""
    t_start = time.perf_counter()
    pp, n = traj.pp, traj.n_joints
    x0, T = float(pp.x[0]), traj.duration
    acc = pp.derivative(2)
    jerk = np.asarray(limits.jerk, dtype=float)

    tau = _window(acc, x0, T, jerk, n) * 1.02
    for _ in range(40):
        out = box_filtered(pp, tau)
        t = np.arange(0.0, float(out.x[-1]), _CHECK)
        if np.all(np.abs(out.derivative(3)(t)).max(axis=0) <= jerk):
            break
        tau *= 1.02
    else:
        raise TimingError(f"no averaging window up to {tau:.3f} s brings the jerk within "
                          f"{jerk.max():g} rad/s^3")
    info = dict(traj.info)
    info.update({"window": tau, "from": traj.method, "compute_time": traj.info.get(
        "compute_time", 0.0) + time.perf_counter() - t_start})
    # the ends are held exactly; an interior via is where the average is centred on it
    via_times = traj.via_times + 0.5 * tau
    via_times[0], via_times[-1] = 0.0, float(out.x[-1])
    return Trajectory(out, via_times, traj.vias.copy(), method, info)


#: Ruckig's timing replaces the others in ``toppra-jerk`` only when it is shorter by more
#: than this fraction.
RUCKIG_GAIN = 0.005


def toppra_jerk_retime(vias, limits: JointLimits) -> Trajectory:
    """The shortest of three jerk-limited timings through ``vias``: the third-order TOPP
    of TOPP-RA's path (:mod:`~bob_opt.timing.topp3`, exact on the path), TOPP-RA averaged
    (:func:`averaged`), and Ruckig's per-segment offline timing
    (:mod:`~bob_opt.timing.ruckig_retime`), which is the shortest on some sparse via
    sequences (its motion between vias leaves TOPP-RA's path; the verification checks
    what is timed). Ruckig's is taken only where it is more than :data:`RUCKIG_GAIN`
    shorter: its bang-bang jerk costs more integrated squared jerk (78 % more on a
    two-via reach where it was 0.08 % shorter). So the result is never more than
    ``RUCKIG_GAIN`` longer than Ruckig's. ``info["from"]`` says which ("topp3",
    "toppra" or "ruckig")."""
    from bob_opt.timing.ruckig_retime import ruckig_retime
    from bob_opt.timing.topp3 import topp3_retime

    t_start = time.perf_counter()
    best = averaged(vias, limits)
    for name, retime in (("topp3", topp3_retime), ("ruckig", ruckig_retime)):
        try:
            other = retime(vias, limits)
        except TimingError as exc:  # (TOPP-RA failed on topp3's finer grid, or Ruckig
            best.info[name] = str(exc)  # refused the via states): the others stand
            continue
        if other.duration < best.duration * (1.0 - (RUCKIG_GAIN if name == "ruckig" else 0.0)):
            best = Trajectory(other.pp, other.via_times, other.vias, "toppra-jerk",
                              {**other.info, "from": name,
                               "toppra_duration": best.info["toppra_duration"]})
    best.info["compute_time"] = time.perf_counter() - t_start
    return best


def averaged(vias, limits: JointLimits) -> Trajectory:
    """TOPP-RA under the velocity and acceleration limits, then the jerk-limited pass;
    the shortest over :data:`SPEED_CAPS`."""
    from bob_opt.timing.toppra_retime import toppra_retime

    t_start = time.perf_counter()
    optimal = toppra_retime(vias, limits)
    t = np.linspace(0.0, optimal.duration, 400)
    peak = float(np.abs(optimal.velocity(t)).max())
    # Rank the caps by TOPP-RA's duration plus the window their jerk needs; only the
    # shortest is averaged and checked.
    jerk = np.asarray(limits.jerk, dtype=float)
    ranked = []
    for cap in SPEED_CAPS:
        if cap == 1.0:
            timed = optimal
        else:
            capped = dataclasses.replace(limits, velocity=np.minimum(limits.velocity, cap * peak))
            timed = toppra_retime(vias, capped)
        window = _window(timed.pp.derivative(2), float(timed.pp.x[0]), timed.duration, jerk,
                         timed.n_joints)
        ranked.append((timed.duration + window, cap, timed))
    _, cap, timed = min(ranked, key=lambda r: r[0])
    best = jerk_filter(timed, limits)
    best.info["speed_cap"] = cap
    best.info["compute_time"] = time.perf_counter() - t_start
    best.info["toppra_duration"] = optimal.duration
    return best
