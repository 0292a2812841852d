"""The one trajectory type that verification, control, plots and reports use.

A :class:`Trajectory` is a piecewise polynomial in time for all joints (a
``scipy.interpolate.PPoly``): exact for the quintic spline, the TOPP-RA cubic spline and
Ruckig's constant-jerk phases alike, so sampling position, velocity, acceleration and
jerk at any times is one vectorised evaluation.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
from scipy.interpolate import PPoly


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
        return self.pp(self._clamp(t))

    def velocity(self, t) -> np.ndarray:
        return self._derivative(1, t)

    def acceleration(self, t) -> np.ndarray:
        return self._derivative(2, t)

    def jerk(self, t) -> np.ndarray:
        return self._derivative(3, t)

    def _derivative(self, order: int, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        out = self._derivatives[order - 1](self._clamp(t))
        outside = (t < self.pp.x[0]) | (t > self.pp.x[-1])
        if np.any(outside):
            out = np.where(outside[..., None], 0.0, out)
        return out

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


def sample_times(duration: float, dt: float) -> np.ndarray:
    """0, dt, 2 dt, ... and the end time itself."""
    n = int(np.floor(duration / dt + 1e-9))
    t = np.arange(n + 1) * dt
    if duration - t[-1] > 1e-12:
        t = np.append(t, duration)
    return t


def hold(q, duration: float, method: str = "hold") -> Trajectory:
    """Stand still at ``q`` [rad] for ``duration`` [s] (a gripper action, a pause)."""
    q = np.asarray(q, dtype=float)
    c = np.zeros((1, 1, q.shape[0]))
    c[0, 0] = q
    pp = PPoly(c, np.array([0.0, float(duration)]), extrapolate=False)
    return Trajectory(pp, np.array([0.0, float(duration)]), np.vstack([q, q]), method,
                      {"compute_time": 0.0})
