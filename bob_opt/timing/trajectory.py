"""The one trajectory type that verification, control, plots and reports use.

A :class:`Trajectory` is a piecewise polynomial in time for all joints (a
``scipy.interpolate.PPoly``): exact for the quintic spline, the TOPP-RA cubic spline and
Ruckig's constant-jerk phases alike, so sampling position, velocity, acceleration and
jerk at any times is one vectorised evaluation.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
from scipy.interpolate import PPoly

from bob_opt._sampling import sample_times  # noqa: F401 (the timing's own name for it)


_SCALARS = (float, int, np.floating, np.integer)  # one time: the scalar path


@dataclass(frozen=True)
class TrajectorySample:
    """Samples at times ``t`` (m,): q, qd, qdd, qddd each (m, n) in rad, rad/s, ..."""

    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray


@dataclass(frozen=True)
class Trajectory:
    """A timed joint trajectory.

    Attributes:
        pp: Position as a piecewise polynomial of time [s] -> [rad], output (n,).
        via_times: Times [s] at which the vias are passed, shape (k,).
        vias: The via configurations [rad], shape (k, n).
        method: How it was timed, e.g. ``"quintic-acceleration"``, ``"toppra"``.
        info: Method details (allocation, scale factor, gridpoints, compute time...).
    """

    pp: PPoly
    via_times: np.ndarray
    vias: np.ndarray
    method: str
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def duration(self) -> float:
        """Total duration [s]."""
        return float(self.pp.x[-1] - self.pp.x[0])

    @property
    def n_joints(self) -> int:
        return self.vias.shape[1]

    @cached_property
    def _derivatives(self) -> tuple[PPoly, PPoly, PPoly]:
        return (self.pp.derivative(1), self.pp.derivative(2), self.pp.derivative(3))

    def _clamp(self, t) -> np.ndarray:
        return np.clip(np.asarray(t, dtype=float), self.pp.x[0], self.pp.x[-1])

    def position(self, t) -> np.ndarray:
        """q(t) [rad], shape t.shape + (n,); held at the ends outside [0, duration]."""
        if isinstance(t, _SCALARS):
            return self._scalar(0, float(t))
        return self.pp(self._clamp(t))

    def velocity(self, t) -> np.ndarray:
        return self._derivative(1, t)

    def acceleration(self, t) -> np.ndarray:
        return self._derivative(2, t)

    def jerk(self, t) -> np.ndarray:
        return self._derivative(3, t)

    def _derivative(self, order: int, t) -> np.ndarray:
        if isinstance(t, _SCALARS):
            return self._scalar(order, float(t))
        t = np.asarray(t, dtype=float)
        out = self._derivatives[order - 1](self._clamp(t))
        outside = (t < self.pp.x[0]) | (t > self.pp.x[-1])
        if np.any(outside):
            out = np.where(outside[..., None], 0.0, out)
        return out

    @cached_property
    def _tables(self) -> tuple[list[float], list[list]]:
        """The breakpoints, and per derivative order (0-3) and piece the coefficients
        as lists, lowest power first: for :meth:`_scalar`."""
        tables = []
        for pp in (self.pp,) + self._derivatives:
            c = np.asarray(pp.c, dtype=float)
            k = c.shape[0]
            tables.append([[c[k - 1 - p, i].tolist() for p in range(k)] for i in range(c.shape[1])])
        return self.pp.x.tolist(), tables

    def _scalar(self, order: int, t: float) -> np.ndarray:
        """The ``order``-th derivative at one time ``t`` [s], as the vectorised path gives
        it, bit for bit (the same sum of c_k s^k, in the same order, as scipy's PPoly),
        at a tenth of its cost: the control loop evaluates the plan this way every cycle."""
        x, tables = self._tables
        if not math.isfinite(t):
            return self._derivative(order, np.array([t]))[0] if order else self.pp(self._clamp(t))
        if order and (t < x[0] or t > x[-1]):
            return np.zeros(self.n_joints)
        t = min(max(t, x[0]), x[-1])
        i = min(max(bisect.bisect_right(x, t) - 1, 0), len(x) - 2)
        s = t - x[i]
        coeffs = tables[order][i]
        res = [0.0] * len(coeffs[0])
        z = 1.0
        last = len(coeffs) - 1
        for p, row in enumerate(coeffs):
            res = [r + a * z for r, a in zip(res, row)]
            if p < last:
                z *= s
        return np.array(res)

    def sample(self, t=None, dt: float = 1e-3) -> TrajectorySample:
        """Everything at times ``t`` [s], or on a grid of step ``dt`` [s] including the end."""
        if t is None:
            t = sample_times(self.duration, dt) + self.pp.x[0]
        t = np.asarray(t, dtype=float)
        return TrajectorySample(t, self.position(t), self.velocity(t), self.acceleration(t),
                                self.jerk(t))

    def time_scaled(self, factor: float, method: str | None = None,
                    **info: Any) -> "Trajectory":
        """The same path ``factor`` times slower (``factor`` < 1 is faster).

        Velocities scale by 1/factor, accelerations by 1/factor^2, jerk by 1/factor^3.
        """
        c = self.pp.c
        degree = c.shape[0] - 1
        powers = factor ** -(degree - np.arange(degree + 1, dtype=float))
        pp = PPoly(c * powers[:, None, None], self.pp.x * factor, extrapolate=False)
        return Trajectory(pp, self.via_times * factor, self.vias, method or self.method,
                          {**self.info, **info})


def hold(q, duration: float, method: str = "hold") -> Trajectory:
    """Stand still at ``q`` [rad] for ``duration`` [s] (a gripper action, a pause)."""
    q = np.asarray(q, dtype=float)
    c = np.zeros((1, 1, q.shape[0]))
    c[0, 0] = q
    pp = PPoly(c, np.array([0.0, float(duration)]), extrapolate=False)
    return Trajectory(pp, np.array([0.0, float(duration)]), np.vstack([q, q]), method,
                      {"compute_time": 0.0})
