"""``topp3``: third-order time-optimal path parametrisation (jerk-limited), exactly on
the path.

The path is TOPP-RA's: the not-a-knot cubic spline q(s) through the vias, s the
joint-space chord length [rad]. What is timed is s(t), with the path derivatives
q', q'', q''' known at fixed gridpoints s_0 < ... < s_N (every via among them):

    q_dot   = q' s_d
    q_ddot  = q' s_dd + q'' s_d^2
    q_dddot = q' s_ddd + 3 q'' s_d s_dd + q''' s_d^3

On grid interval i the path jerk s_ddd = j_i is constant and the interval's duration
h_i is free, so s(t) is a cubic that must cover exactly the interval's length. The
nonlinear program (CasADi, IPOPT) is

    minimise  sum h_i
    over      h_i > 0, j_i, and s_d >= 0, s_dd at every gridpoint (0 at both ends)
    s.t.      s_d h + s_dd h^2 / 2 + j h^3 / 6 = s_{i+1} - s_i       (each interval)
              s_d, s_dd continuous from one interval to the next
              |q_dot| <= v, |q_ddot| <= a at every gridpoint,
              |q_dddot| <= j_max at both ends of every interval, per joint.

It is solved in scaled units (s over the path length, t over TOPP-RA's duration, each
limit row over its limit), so that short and long paths look alike to the solver. It
starts from TOPP-RA's answer on the same grid, slowed down. The limits hold at the
gridpoints; the exact trajectory q(s(t)) (a degree-9 polynomial per interval) is then
checked between them and slowed uniformly just enough, as TOPP-RA's is. Unlike
``toppra-jerk``'s average it passes every via exactly. The grid is TOPP-RA's, with its
first and last intervals cut finer (:data:`_END_CUTS`): that is where the path speed
rises from and falls to rest, through a jerk-limited start the coarse grid cannot follow.

The program is not convex (the constraints are polynomial in h, s_d, s_dd), so IPOPT
finds a local optimum, or none from a given start. :func:`topp3_retime` tries the starts
of :data:`_START_SLOWDOWNS` in turn. If none converges (seen on paths that turn back on
themselves through vias micro-radians apart, where q''' is huge), it falls back to a
minimum-jerk time law along the path, slowed just enough for the limits: exact and
within them, but slow (``info["fallback"]`` says so). A solver is built once per size
and reused; a path's program is solved by the next size up, with its extra intervals held
at rest after the end, which is the same program (:func:`_size`, :func:`_bounds`).
"""

from __future__ import annotations

import functools
import logging
import time
from typing import Any

import numpy as np

from bob_opt.timing.limits import JointLimits
from bob_opt.timing.metrics import limit_scale_factor
from bob_opt.timing.toppra_retime import compose_path, profile_trajectory, toppra_profile
from bob_opt.timing.trajectory import Trajectory

#: Starting points: TOPP-RA's profile this much slower, each tried if the one before fails.
_START_SLOWDOWNS = (1.5, 1.2, 2.0, 3.0)
_END_CUTS = 4  # the first and last grid intervals are each cut into this many
_MARGIN = 0.999
_IPOPT: dict[str, Any] = {"ipopt.print_level": 0, "print_time": 0, "ipopt.sb": "yes",
          "ipopt.max_iter": 300, "ipopt.tol": 1e-8, "ipopt.mu_init": 1e-3}
_OK = ("Solve_Succeeded", "Solved_To_Acceptable_Level")

log = logging.getLogger(__name__)


def _refined(grid: np.ndarray) -> np.ndarray:
    """``grid`` with its first and last intervals cut into :data:`_END_CUTS`."""
    first = np.linspace(grid[0], grid[1], _END_CUTS + 1)[1:-1]
    last = np.linspace(grid[-2], grid[-1], _END_CUTS + 1)[1:-1]
    return np.sort(np.concatenate([grid, first, last]))


#: A program of ``m`` intervals is solved by the solver of the next size up
#: (:func:`_size`), its extra intervals held at rest after the path's end
#: (:func:`_bounds`): one solver serves many paths, and building one costs about as much
#: as a solve.
_SIZE_STEP = 1.2


def _size(m: int) -> int:
    """The solver size for ``m`` grid intervals: the first of 8, 9, 10, 12, 14, ... (each
    about :data:`_SIZE_STEP` times the one before) that is at least ``m``."""
    size = 8
    while size < m:
        size = max(size + 1, int(size * _SIZE_STEP))
    return size


@functools.lru_cache(maxsize=32)
def _solver(m: int, n: int):
    """The NLP for ``m`` grid intervals and ``n`` joints, in scaled units (s over the path
    length, t over TOPP-RA's duration) with every limit row divided by its limit.
    Parameters: interval lengths, then per joint the factors of s_d (velocity), of s_dd
    and s_d^2 (acceleration) at the gridpoints, and of j, s_d s_dd (at the gridpoints) and
    s_d^3 (per interval) in the jerk."""
    import casadi as ca

    h, jj = ca.SX.sym("h", m), ca.SX.sym("j", m)
    sd, sdd = ca.SX.sym("sd", m + 1), ca.SX.sym("sdd", m + 1)
    ds = ca.SX.sym("ds", m)
    v1, a1, a2, j1, j2 = (ca.SX.sym(name, m + 1, n) for name in ("v1", "a1", "a2", "j1", "j2"))
    j3 = ca.SX.sym("j3", m, n)
    a, b, c = sd[:-1], sdd[:-1], jj
    g = [a * h + b * h ** 2 / 2 + c * h ** 3 / 6 - ds,
         sd[1:] - a - b * h - c * h ** 2 / 2,
         sdd[1:] - b - c * h]
    for k in range(n):
        g.append(v1[:, k] * sd)
        g.append(a1[:, k] * sdd + a2[:, k] * sd ** 2)
        g.append(j1[:-1, k] * jj + j2[:-1, k] * sd[:-1] * sdd[:-1] + j3[:, k] * sd[:-1] ** 3)
        g.append(j1[1:, k] * jj + j2[1:, k] * sd[1:] * sdd[1:] + j3[:, k] * sd[1:] ** 3)
    x = ca.vertcat(h, sd, sdd, jj)
    p = ca.vertcat(ds, *(ca.vec(w) for w in (v1, a1, a2, j1, j2, j3)))
    return ca.nlpsol("topp3", "ipopt", {"x": x, "p": p, "f": ca.sum1(h), "g": ca.vertcat(*g)},
                     _IPOPT)


def _bounds(m: int, n: int, size: int) -> tuple[np.ndarray, ...]:
    """Bounds of the ``size``-interval program on a path of ``m`` intervals. Past the
    path's end every variable is fixed (at rest, no jerk, the smallest duration), and
    the rows there, all zero, are bounded by -1 and 1: inactive, where equalities would
    have no gradient."""
    M = size
    lbx = np.concatenate([np.full(M, 1e-6), np.zeros(M + 1), np.full(M + 1, -np.inf),
                          np.full(M, -np.inf)])
    ubx = np.concatenate([np.full(M, 10.0), np.full(M + 1, np.inf), np.full(M + 1, np.inf),
                          np.full(M, np.inf)])
    for i in (M, M + m, 2 * M + 1, 2 * M + 1 + m):  # rest at both ends: s_d, s_dd
        lbx[i] = ubx[i] = 0.0
    # past the end: h (from 0), s_d (from M), s_dd (from 2 M + 1), j (from 3 M + 2)
    for lo, hi, value in ((m, M, 1e-6), (M + m + 1, 2 * M + 1, 0.0),
                          (2 * M + m + 2, 3 * M + 2, 0.0), (3 * M + 2 + m, 4 * M + 2, 0.0)):
        lbx[lo:hi] = ubx[lo:hi] = value
    eq = np.zeros((3, M))
    eq[:, m:] = 1.0
    ubg = np.concatenate([eq.ravel(), np.ones(n * (4 * M + 2))])
    return lbx, ubx, -ubg, ubg


def _padded(values: np.ndarray, rows: int) -> np.ndarray:
    """``values`` (k, ...) with rows of zeros after them, ``rows`` in all."""
    out = np.zeros((rows, *values.shape[1:]))
    out[: len(values)] = values
    return out


def topp3_retime(vias, limits: JointLimits) -> Trajectory:
    """The jerk-limited time-optimal rest-to-rest trajectory through ``vias`` [rad],
    (k, n), on TOPP-RA's path (see the module docstring); the minimum-jerk time law where
    the solver finds no optimum. Raises :class:`TimingError` where TOPP-RA finds no
    parametrisation."""
    t_start = time.perf_counter()
    prof = toppra_profile(vias, limits, refine=_refined)
    grid, sp = prof.gridpoints, prof.spline
    m, n = len(grid) - 1, limits.n
    # scaled units: s over the path length L, t over TOPP-RA's duration T
    L = prof.length
    dt_opt = 2.0 * np.diff(grid) / (prof.sd[1:] + prof.sd[:-1])
    T = float(dt_opt.sum())
    ds = np.diff(grid) / L
    piece = np.clip(np.searchsorted(sp.x, grid[:-1], side="right") - 1, 0, len(sp.x) - 2)
    d1, d2, d3 = sp(grid, 1) * L, sp(grid, 2) * L ** 2, 6.0 * sp.c[0, piece, :] * L ** 3
    va, aa, ja = limits.velocity * T, limits.acceleration * T ** 2, limits.jerk * T ** 3
    factors = (d1 / va, d1 / aa, d2 / aa, d1 / ja, 3.0 * d2 / ja, d3 / ja)
    M = _size(m)
    lbx, ubx, lbg, ubg = _bounds(m, n, M)
    solver = _solver(M, n)
    p = np.concatenate([_padded(ds, M), *(_padded(f, M + len(f) - m).ravel(order="F")
                                          for f in factors)])
    sd_opt = prof.sd * (T / L)
    ds_rad = np.diff(grid)
    for attempt, slowdown in enumerate(_START_SLOWDOWNS):
        # the start: TOPP-RA slowed down (its s_dd per interval, averaged onto the gridpoints)
        sd0, h0 = sd_opt / slowdown, dt_opt / T * slowdown
        acc = (sd0[1:] ** 2 - sd0[:-1] ** 2) / (2.0 * ds)
        sdd0 = np.concatenate([[0.0], 0.5 * (acc[1:] + acc[:-1]), [0.0]])
        x0 = np.concatenate([_padded(h0, M), _padded(sd0, M + 1), _padded(sdd0, M + 1),
                             _padded(np.diff(sdd0) / h0, M)])
        x0[m:M] = 1e-6
        res = solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        status = solver.stats()["return_status"]
        if status not in _OK:
            continue
        x = np.asarray(res["x"]).ravel()
        # back to seconds and radians
        h = x[:m] * T
        sd, sdd = x[M:M + m + 1] * (L / T), x[2 * M + 1:2 * M + m + 2] * (L / T ** 2)
        sd[[0, -1]], sdd[[0, -1]] = 0.0, 0.0
        # each interval's jerk chosen so that s(t) lands exactly on the next gridpoint
        jj = 6.0 * (ds_rad - sd[:-1] * h - sdd[:-1] * h ** 2 / 2) / h ** 3
        if _moves_forward(sd[:-1], sdd[:-1], jj, h):
            break
        status = "path speed turned negative between gridpoints"
    else:
        log.info("the third-order TOPP found no optimum on a %d-via path (%s, from %d "
                 "starts): minimum-jerk time law instead", len(prof.vias), status,
                 len(_START_SLOWDOWNS))
        return _minimum_jerk(prof, limits, status, t_start)
    t_grid = np.concatenate([[0.0], np.cumsum(h)])
    pp = compose_path(sp, grid, np.column_stack([sd[:-1], sdd[:-1] / 2, jj / 6]), t_grid)
    return profile_trajectory(prof, pp, t_grid, "topp3", limits, True, t_start,
                              iterations=int(solver.stats()["iter_count"]), starts=attempt + 1)


def _minimum_jerk(prof, limits: JointLimits, status: str, t_start: float) -> Trajectory:
    """The fallback: s(t) = L sigma(t / T) with sigma(u) = 10 u^3 - 15 u^4 + 6 u^5 (at rest
    at both ends, finite jerk), T just long enough for the limits. Exact on the path and
    within every limit, but slower than the optimum."""
    grid, L = prof.gridpoints, prof.length
    sigma = np.polynomial.Polynomial([0, 0, 0, 10, -15, 6])
    derivs = [sigma.deriv(k) for k in range(6)]
    # each gridpoint's time on [0, 1]: from a table, then Newton to round-off
    table = np.linspace(0.0, 1.0, 2001)
    u = np.interp(grid / L, sigma(table), table)
    for _ in range(4):
        slope = derivs[1](u)
        u = np.where(slope > 1e-12, u - (sigma(u) - grid / L) / np.maximum(slope, 1e-12), u)
    u[0], u[-1] = 0.0, 1.0
    fact = np.cumprod(np.r_[1.0, np.arange(1, 6)])
    s_poly = np.column_stack([L * derivs[k](u[:-1]) / fact[k] for k in range(1, 6)])
    pp = compose_path(prof.spline, grid, s_poly, u)
    via_idx = np.searchsorted(grid, prof.s_vias - 1e-12).clip(0, len(grid) - 1)
    traj = Trajectory(pp, u[via_idx], prof.vias.copy(), "topp3",
                      {"gridpoints": int(len(grid)), "path_length": L,
                       "fallback": f"minimum-jerk time law ({status})"})
    k = limit_scale_factor(traj, limits, jerk=True, margin=_MARGIN)
    traj = traj.time_scaled(k, scale_factor=k)
    traj.info["compute_time"] = time.perf_counter() - t_start
    return traj


def _moves_forward(sd: np.ndarray, sdd: np.ndarray, jj: np.ndarray, h: np.ndarray) -> bool:
    """Whether the path speed s_d(t) = sd + sdd t + jj t^2 / 2 stays >= 0 on every interval
    (the motion never backs up along the path); its minimum is at an end or at
    t = -sdd / jj."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t_star = np.where(jj > 0, -sdd / jj, -1.0)
    inside = (t_star > 0) & (t_star < h)
    low = sd + sdd * t_star + 0.5 * jj * t_star ** 2
    return not np.any(inside & (low < -1e-6))
