"""The BOB report's quintic via-point solver (section 2.4), closed as a C4 quintic spline.

One quintic per segment per joint. The constraints the BOB report states -- pass every via,
zero velocity and acceleration at both ends, continuous position, velocity and
acceleration at every via -- leave two degrees of freedom per interior via. We close the
system with **jerk and snap continuity** at every interior via, which makes the whole
trajectory a C4 quintic spline (the smoothest choice: no jerk steps at the vias).

Formulation: each segment is the quintic Hermite polynomial fixed by position, velocity
and acceleration at its two ends. The unknowns are the velocity v_i and acceleration
a_i at the interior vias; jerk and snap continuity at via i couple only vias i-1, i, i+1,
so the system is banded (3 sub- and 3 super-diagonals in the order v1, a1, v2, a2, ...)
and one ``scipy.linalg.solve_banded`` call solves it for all joints in O(number of vias).
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import PPoly
from scipy.linalg import solve_banded

from bob_opt._validate import finite_array
from bob_opt.errors import InputError, TimingError
from bob_opt.timing.trajectory import Trajectory


def check_vias(vias, name: str = "vias") -> np.ndarray:
    """Vias as a (k, n) float array with k >= 2 and every value finite."""
    v = finite_array(vias, name)
    if v.ndim != 2:
        raise InputError(name, f"expected shape (k, n_joints), got {v.shape}")
    if v.shape[0] < 2:
        raise InputError(name, f"needs at least 2 vias, got {v.shape[0]}")
    return v


#: Vias closer than this [rad] (largest joint difference) to the one before count as
#: that via: a spline knot between them would blow up the retimers.
SAME_VIA = 1e-6


def distinct_vias(vias: np.ndarray, tol: float = SAME_VIA) -> tuple[np.ndarray, np.ndarray]:
    """Drop vias within ``tol`` [rad] (every joint) of the last via kept before them, so that
    no via is more than ``tol`` from its twin, however many close vias follow each other.
    Returns the distinct vias and, for every original via, the index of its distinct twin."""
    keep = np.zeros(len(vias), dtype=bool)
    last = None
    for i, q in enumerate(vias):
        if last is None or np.abs(q - last).max() > tol:
            keep[i], last = True, q
    return vias[keep], np.cumsum(keep) - 1


def check_times(times, k: int, name: str = "times") -> np.ndarray:
    t = finite_array(times, name)
    if t.shape != (k,):
        raise InputError(name, f"expected {k} times (one per via), got shape {t.shape}")
    if np.any(np.diff(t) <= 0):
        i = int(np.flatnonzero(np.diff(t) <= 0)[0])
        raise InputError(name, f"times must increase: times[{i + 1}] = {t[i + 1]} "
                               f"<= times[{i}] = {t[i]}")
    return t


def quintic_spline(vias, times, method: str = "quintic", **info) -> Trajectory:
    """The C4 quintic spline through ``vias`` at ``times``, at rest at both ends.

    Args:
        vias: Configurations [rad], shape (k, n), k >= 2.
        times: Strictly increasing via times [s], shape (k,).

    Returns:
        A :class:`Trajectory` passing every via exactly, with v = a = 0 at both ends and
        continuous velocity, acceleration, jerk and snap at every interior via.
    """
    p = check_vias(vias)
    t = check_times(times, p.shape[0])
    h = np.diff(t)  # (N,) segment durations
    N = h.shape[0]
    n = p.shape[1]
    vel = np.zeros((N + 1, n))
    acc = np.zeros((N + 1, n))
    if N >= 2:
        v_int, a_int = _solve_interior(p, h)
        vel[1:-1], acc[1:-1] = v_int, a_int
    coeffs = _hermite_coefficients(p, vel, acc, h)
    pp = PPoly(coeffs, t, extrapolate=False)
    return Trajectory(pp, t.copy(), p.copy(), method, dict(info))


def _solve_interior(p: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Velocities and accelerations at the interior vias, each (N-1, n)."""
    N = h.shape[0]
    m = N - 1  # interior vias
    size = 2 * m
    A = h[:-1]  # duration before via i (i = 1..N-1)
    B = h[1:]  # duration after via i
    d_prev = p[1:-1] - p[:-2]  # p_i - p_{i-1}, (m, n)
    d_next = p[2:] - p[1:-1]  # p_{i+1} - p_i
    # Row scaling keeps the system well conditioned over a wide range of durations:
    # jerk rows by min(A, B)^3 / 60, snap rows by min(A, B)^4 / 360.
    s = np.minimum(A, B)
    sj, ss = s**3 / 60.0, s**4 / 360.0

    # Banded storage: ab[u + r - c, c] = M[r, c], u = l = 3.
    ab = np.zeros((7, size))

    def put(rows: np.ndarray, cols: np.ndarray, vals: np.ndarray) -> None:
        ok = (cols >= 0) & (cols < size)
        ab[3 + rows[ok] - cols[ok], cols[ok]] = vals[ok]

    i = np.arange(m)
    rj, rs = 2 * i, 2 * i + 1  # jerk row, snap row of interior via i
    cv_prev, ca_prev = 2 * (i - 1), 2 * (i - 1) + 1
    cv, ca = 2 * i, 2 * i + 1
    cv_next, ca_next = 2 * (i + 1), 2 * (i + 1) + 1
    # jerk_end(segment before) - jerk_start(segment after) = 0
    put(rj, ca_prev, sj * (-3.0 / A))
    put(rj, cv_prev, sj * (-24.0 / A**2))
    put(rj, ca, sj * (9.0 / A + 9.0 / B))
    put(rj, cv, sj * (-36.0 / A**2 + 36.0 / B**2))
    put(rj, ca_next, sj * (-3.0 / B))
    put(rj, cv_next, sj * (24.0 / B**2))
    # snap_end(segment before) - snap_start(segment after) = 0
    put(rs, ca_prev, ss * (-24.0 / A**2))
    put(rs, cv_prev, ss * (-168.0 / A**3))
    put(rs, ca, ss * (36.0 / A**2 - 36.0 / B**2))
    put(rs, cv, ss * (-192.0 / A**3 - 192.0 / B**3))
    put(rs, ca_next, ss * (24.0 / B**2))
    put(rs, cv_next, ss * (-168.0 / B**3))

    rhs = np.empty((size, p.shape[1]))
    rhs[rj] = sj[:, None] * (-60.0 * d_prev / A[:, None] ** 3 + 60.0 * d_next / B[:, None] ** 3)
    rhs[rs] = ss[:, None] * (-360.0 * d_prev / A[:, None] ** 4 - 360.0 * d_next / B[:, None] ** 4)
    try:
        x = solve_banded((3, 3), ab, rhs, check_finite=False)
    except np.linalg.LinAlgError as exc:
        raise TimingError(f"quintic via system is singular ({exc})") from None
    if not np.all(np.isfinite(x)):
        raise TimingError("quintic via system gave non-finite velocities")
    return x[0::2], x[1::2]


def _hermite_coefficients(p, v, a, h) -> np.ndarray:
    """PPoly coefficients (6, N, n), highest power first, of the quintic Hermite
    segments with end positions p, velocities v, accelerations a (each (N+1, n))."""
    T = h[:, None]
    p0, p1 = p[:-1], p[1:]
    v0, v1 = v[:-1], v[1:]
    a0, a1 = a[:-1], a[1:]
    dp = p1 - p0
    c3 = (20.0 * dp - (8.0 * v1 + 12.0 * v0) * T - (3.0 * a0 - a1) * T**2) / (2.0 * T**3)
    c4 = (-30.0 * dp + (14.0 * v1 + 16.0 * v0) * T + (3.0 * a0 - 2.0 * a1) * T**2) / (2.0 * T**4)
    c5 = (12.0 * dp - 6.0 * (v1 + v0) * T + (a1 - a0) * T**2) / (2.0 * T**5)
    return np.stack([c5, c4, c3, a0 / 2.0, v0, p0])
