"""TOPP-RA retiming: time-optimal under per-joint velocity and acceleration limits.

The vias are joined by a cubic spline q(s) in a path parameter s equal to the cumulative
joint-space chord length [rad]; TOPP-RA (toppra's seidel solver, constraints discretised
by interpolation) finds the fastest rest-to-rest parametrisation on a grid of s. Between
gridpoints the path acceleration is constant, as in toppra's ``ParametrizeConstAccel``,
so s(t) is quadratic there and q(s(t)) is a polynomial of degree 6 in t: the result is
that exact trajectory, as a :class:`Trajectory` with one piece per grid interval.

Being time-optimal without a jerk limit, it is bang-bang: the acceleration steps at
gridpoints (``motion_metrics`` reports those steps as ``max_acceleration_step``).

Gridpoints (:func:`gridpoints_for`): every via's s, so that the via times are exact, and
each span between vias cut into intervals of at most 0.05 rad of path length and at
least 3 per span; at least 50 gridpoints in all. The cost is linear in their number.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy.interpolate import CubicSpline, PPoly

from bob_opt.errors import InputError, TimingError
from bob_opt.timing.limits import JointLimits
from bob_opt.timing.metrics import limit_scale_factor
from bob_opt.timing.quintic import SAME_VIA, check_vias, distinct_vias
from bob_opt.timing.trajectory import Trajectory

log = logging.getLogger(__name__)

GRID_SPACING = 0.05  # [rad] of joint-space path length per grid interval, at most
MIN_PER_SEGMENT = 3  # grid intervals per via-to-via span, at least
MIN_GRIDPOINTS = 50
_MARGIN = 0.999


def path_parameter(vias: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cumulative chord length s [rad] at each via, and the indices of distinct vias.

    A via within ``SAME_VIA`` of the one before counts as that one (see
    :func:`~bob_opt.timing.quintic.distinct_vias`): it gets its s."""
    kept, twin = distinct_vias(vias, SAME_VIA)
    s_distinct = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(kept, axis=0), axis=1))])
    return s_distinct[twin], np.unique(twin, return_index=True)[1]


def gridpoints_for(s_via: np.ndarray, spacing: float = GRID_SPACING) -> np.ndarray:
    """Gridpoints in s: every via, and each via-to-via span cut into pieces of at most
    ``spacing`` [rad] (at least ``MIN_PER_SEGMENT`` pieces per span, so the grid follows
    the spline's curvature), at least ``MIN_GRIDPOINTS`` in all."""
    spans = np.diff(s_via)
    per_span = np.maximum(np.ceil(spans / spacing), MIN_PER_SEGMENT).astype(int)
    total = int(per_span.sum())
    if total < MIN_GRIDPOINTS:
        per_span = np.maximum(per_span, int(np.ceil(MIN_GRIDPOINTS / len(spans))))
    pieces = [s0 + np.arange(k) / k * span for s0, span, k in zip(s_via[:-1], spans, per_span)]
    return np.concatenate(pieces + [s_via[-1:]])


def toppra_retime(vias, limits: JointLimits, spacing: float = GRID_SPACING) -> Trajectory:
    """Time-optimal rest-to-rest trajectory through ``vias`` [rad], shape (k, n)."""
    t_start = time.perf_counter()
    prof = toppra_profile(vias, limits, spacing)
    pp, t_grid = _compose(prof.spline, prof.gridpoints, prof.sd)
    return profile_trajectory(prof, pp, t_grid, "toppra", limits, False, t_start)


def profile_trajectory(prof: "PathProfile", pp: PPoly, t_grid: np.ndarray, method: str,
                       limits: JointLimits, jerk: bool, t_start: float, **info) -> Trajectory:
    """The :class:`Trajectory` of ``pp`` = q(s(t)) on ``prof``'s path, ``t_grid`` the
    gridpoints' times. The limits hold at the gridpoints; between them q(s(t)) can exceed
    them very slightly, so it is slowed down just enough, if so (the jerk limit too if
    ``jerk``)."""
    grid = prof.gridpoints
    via_idx = np.searchsorted(grid, prof.s_vias - 1e-12).clip(0, len(grid) - 1)
    traj = Trajectory(pp, t_grid[via_idx], prof.vias.copy(), method,
                      {"gridpoints": int(len(grid)), "path_length": prof.length, **info})
    k = limit_scale_factor(traj, limits, jerk=jerk, margin=_MARGIN)
    if k > 1.0:
        traj = traj.time_scaled(k, scale_factor=k)
    else:
        traj.info["scale_factor"] = 1.0
    traj.info["compute_time"] = time.perf_counter() - t_start
    return traj


@dataclass(frozen=True)
class PathProfile:
    """TOPP-RA's answer on a path: the path, its grid and the path speed there.

    Attributes:
        vias: The checked vias [rad], (k, n).
        s_vias: Each via's path parameter s [rad], (k,) (a repeated via shares its s).
        spline: The path q(s), a not-a-knot cubic spline through the distinct vias.
        gridpoints: The grid in s [rad], every via's s among them.
        sd: The time-optimal path speed ds/dt [rad/s] at each gridpoint, 0 at both ends.
    """

    vias: np.ndarray
    s_vias: np.ndarray
    spline: CubicSpline
    gridpoints: np.ndarray
    sd: np.ndarray

    @property
    def length(self) -> float:
        return float(self.gridpoints[-1])


def toppra_profile(vias, limits: JointLimits, spacing: float = GRID_SPACING,
                   refine: Callable[[np.ndarray], np.ndarray] | None = None) -> PathProfile:
    """Solve TOPP-RA on ``vias`` under ``limits``' velocity and acceleration, on
    :func:`gridpoints_for` (passed through ``refine``, if given)."""
    from bob_opt._lazy import import_toppra

    ta = import_toppra()
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    v = check_vias(vias)
    if v.shape[1] != limits.n:
        raise InputError("vias", f"expected {limits.n} joints per via, got {v.shape[1]}")
    if not spacing > 0:
        raise InputError("spacing", f"must be > 0, got {spacing}")
    s_all, distinct = path_parameter(v)
    if distinct.size < 2:
        raise InputError("vias", "all vias are the same configuration: nothing to time")
    s_via, q_via = s_all[distinct], v[distinct]
    length = float(s_via[-1])
    path = ta.SplineInterpolator(s_via, q_via)
    spline = CubicSpline(s_via, q_via)  # the same spline toppra builds (not-a-knot)
    grid = gridpoints_for(s_via, spacing)
    if refine is not None:
        grid = refine(grid)
    vlim = np.stack([-limits.velocity, limits.velocity], axis=1)
    alim = np.stack([-limits.acceleration, limits.acceleration], axis=1)
    interp = constraint.DiscretizationType.Interpolation
    instance = algo.TOPPRA(
        [constraint.JointVelocityConstraint(vlim),
         constraint.JointAccelerationConstraint(alim, discretization_scheme=interp)],
        path, gridpoints=grid, solver_wrapper="seidel",
    )
    try:
        instance.compute_parameterization(0.0, 0.0)
    except Exception as exc:  # toppra raises bare exceptions from its solvers
        raise TimingError(f"TOPP-RA failed on a {len(v)}-via path: {exc}") from None
    data = instance.problem_data
    if data.return_code != algo.ParameterizationReturnCode.Ok or data.sd_vec is None:
        raise TimingError(f"TOPP-RA found no parametrisation ({data.return_code}) for a "
                          f"{len(v)}-via path of {length:.3f} rad")
    gridpoints, sd = np.asarray(data.gridpoints), np.asarray(data.sd_vec)
    if not np.all(np.isfinite(sd)) or np.any(sd[1:] + sd[:-1] <= 0):
        raise TimingError("TOPP-RA returned a stalled parametrisation (zero path velocity)")
    return PathProfile(v, s_all, spline, gridpoints, sd)


def _polymul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise product of polynomials with ascending coefficients: (m, i) x (m, j)."""
    out = np.zeros((a.shape[0], a.shape[1] + b.shape[1] - 1))
    for k in range(a.shape[1]):
        out[:, k:k + b.shape[1]] += a[:, k:k + 1] * b
    return out


def _compose(spline: CubicSpline, grid: np.ndarray, sd: np.ndarray) -> tuple[PPoly, np.ndarray]:
    """q(s(t)) exactly, with s(t) quadratic on each grid interval (constant path
    acceleration between gridpoints). Returns the PPoly and the gridpoint times."""
    ds = np.diff(grid)
    dt = 2.0 * ds / (sd[1:] + sd[:-1])
    sdd = (sd[1:] ** 2 - sd[:-1] ** 2) / (2.0 * ds)
    t_grid = np.concatenate([[0.0], np.cumsum(dt)])
    return compose_path(spline, grid, np.stack([sd[:-1], 0.5 * sdd], axis=1), t_grid), t_grid


def compose_path(spline: CubicSpline, grid: np.ndarray, s_poly: np.ndarray,
                 t_grid: np.ndarray) -> PPoly:
    """q(s(t)) exactly, as a PPoly in t with breakpoints ``t_grid``: on grid interval i,
    s(t) = grid[i] + sum_k s_poly[i, k] (t - t_grid[i])^(k + 1) (ascending coefficients,
    no constant term). Each interval must lie within one piece of ``spline``."""
    knots = spline.x
    piece = np.clip(np.searchsorted(knots, grid[:-1], side="right") - 1, 0, len(knots) - 2)
    u = np.column_stack([grid[:-1] - knots[piece], s_poly])  # u(tau) = s - knot, ascending
    u2 = _polymul(u, u)
    u3 = _polymul(u2, u)
    c = spline.c[:, piece, :]  # (4, m, n) descending in u
    m, n, d = len(grid) - 1, c.shape[2], u3.shape[1]
    asc = np.zeros((m, d, n))
    asc[:, 0, :] += c[3]
    asc[:, :u.shape[1], :] += u[:, :, None] * c[2][:, None, :]
    asc[:, :u2.shape[1], :] += u2[:, :, None] * c[1][:, None, :]
    asc[:, :d, :] += u3[:, :, None] * c[0][:, None, :]
    coeffs = np.transpose(asc[:, ::-1, :], (1, 0, 2))  # (d, m, n) descending in tau
    return PPoly(np.ascontiguousarray(coeffs), t_grid, extrapolate=False)
