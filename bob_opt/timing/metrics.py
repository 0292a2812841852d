"""Motion metrics: one function for tests, benchmarks and reports.

Peaks are taken per polynomial piece on a dense local grid (64 points per piece plus
both ends), which for the low-degree pieces here is within ~1e-4 of the true maximum,
and always at least as dense as a 1 ms sampling. The integrated squared jerk is exact:
Gauss-Legendre quadrature with 5 nodes per piece integrates jerk^2 of any piece up to
quintic exactly.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.interpolate import PPoly

from bob_opt.timing.limits import JointLimits
from bob_opt.timing.trajectory import Trajectory

_SAMPLES_PER_PIECE = 64


@dataclass(frozen=True)
class MotionMetrics:
    """Figures of one trajectory. Per-joint arrays have shape (n,).

    Attributes:
        duration: [s].
        peak_velocity, peak_acceleration, peak_jerk: max |.| per joint [rad/s, /s^2, /s^3].
        integrated_squared_jerk: integral of ||jerk||^2 dt [rad^2/s^5].
        velocity_ratio, acceleration_ratio, jerk_ratio: peak / limit per joint.
        max_via_deviation: max |q(t_via) - via| over vias and joints [rad].
        max_acceleration_step: largest jump of any joint's acceleration at a piece
            boundary [rad/s^2]; 0 for C2 trajectories (quintic, Ruckig), the bang-bang
            switches for TOPP-RA. Such a step is an unbounded jerk that the per-piece
            jerk figures above do not contain.
    """

    duration: float
    peak_velocity: np.ndarray
    peak_acceleration: np.ndarray
    peak_jerk: np.ndarray
    integrated_squared_jerk: float
    velocity_ratio: np.ndarray
    acceleration_ratio: np.ndarray
    jerk_ratio: np.ndarray
    max_via_deviation: float
    max_acceleration_step: float

    @property
    def max_ratio(self) -> float:
        """Largest peak/limit ratio over velocity, acceleration and jerk."""
        return float(max(self.velocity_ratio.max(), self.acceleration_ratio.max(),
                         self.jerk_ratio.max()))

    def within_limits(self, tol: float = 1e-6, jerk: bool = True) -> bool:
        worst = max(self.velocity_ratio.max(), self.acceleration_ratio.max(),
                    self.jerk_ratio.max() if jerk else 0.0)
        return bool(worst <= 1.0 + tol)

    def as_dict(self) -> dict:
        """Plain floats and lists, for JSON and CSV."""
        out = {}
        for k, v in asdict(self).items():
            out[k] = v.tolist() if isinstance(v, np.ndarray) else float(v)
        return out


def piece_peaks(pp: PPoly, samples: int = _SAMPLES_PER_PIECE) -> np.ndarray:
    """max |pp| over [x0, x_end] per output dimension, shape (n,)."""
    c = pp.c  # (k+1, m, n)
    h = np.diff(pp.x)  # (m,)
    tau = np.linspace(0.0, 1.0, samples)[None, :] * h[:, None]  # (m, S)
    val = np.zeros(tau.shape + (c.shape[2],))
    for coeff in c:  # Horner, highest power first
        val = val * tau[..., None] + coeff[:, None, :]
    return np.abs(val).max(axis=(0, 1))


def integrated_squared_jerk(pp_jerk: PPoly) -> float:
    nodes, weights = np.polynomial.legendre.leggauss(5)
    x = pp_jerk.x
    h = np.diff(x)
    tau = (nodes[None, :] + 1.0) / 2.0 * h[:, None]  # (m, 5)
    c = pp_jerk.c
    val = np.zeros(tau.shape + (c.shape[2],))
    for coeff in c:
        val = val * tau[..., None] + coeff[:, None, :]
    return float(((val**2).sum(axis=2) * weights[None, :] * (h[:, None] / 2.0)).sum())


def _acceleration_jumps(pp_acc: PPoly) -> np.ndarray:
    """|a(x+) - a(x-)| at each interior breakpoint of an acceleration PPoly, per joint:
    shape (breakpoints, joints)."""
    c, h = pp_acc.c, np.diff(pp_acc.x)
    if h.size < 2:
        return np.zeros((0, c.shape[2]))
    end = np.zeros((h.size, c.shape[2]))
    for coeff in c:
        end = end * h[:, None] + coeff
    return np.abs(c[-1][1:] - end[:-1])


def acceleration_step(pp_acc: PPoly) -> float:
    """Largest |a(x+) - a(x-)| at the interior breakpoints of an acceleration PPoly."""
    jumps = _acceleration_jumps(pp_acc)
    return float(jumps.max()) if jumps.size else 0.0


def acceleration_steps(pp_acc: PPoly, tol: float = 1e-6) -> int:
    """How many interior breakpoints the acceleration jumps at (by more than ``tol``
    rad/s^2 on some joint): where the jerk is a Dirac, unbounded."""
    jumps = _acceleration_jumps(pp_acc)
    return int((jumps.max(axis=1) > tol).sum()) if jumps.size else 0


def sent_jerk(traj: Trajectory, dt: float = 1e-3) -> tuple[float, float]:
    """The jerk of what the servos are sent: the trajectory sampled every ``dt`` [s],
    jerk by differences of the sampled acceleration. (integral of |jerk|^2 dt
    [rad^2/s^5], peak |jerk| [rad/s^3]) -- the same for every method; an acceleration
    step of size a counts as a / dt for one sample, so it grows without bound as dt
    shrinks, as the step's true jerk is unbounded."""
    from bob_opt.timing.trajectory import sample_times

    t = sample_times(traj.duration, dt)
    if len(t) < 2:
        return 0.0, 0.0
    j = np.diff(traj.acceleration(t), axis=0) / np.diff(t)[:, None]
    return float((j**2).sum(axis=1) @ np.diff(t)), float(np.abs(j).max())


def motion_metrics(traj: Trajectory, limits: JointLimits) -> MotionMetrics:
    """Duration, peaks, limit ratios, integrated squared jerk and via deviation."""
    d1, d2, d3 = (traj.pp.derivative(k) for k in (1, 2, 3))
    peak_v, peak_a, peak_j = piece_peaks(d1), piece_peaks(d2), piece_peaks(d3)
    deviation = float(np.abs(traj.position(traj.via_times) - traj.vias).max())
    return MotionMetrics(
        duration=traj.duration,
        peak_velocity=peak_v,
        peak_acceleration=peak_a,
        peak_jerk=peak_j,
        integrated_squared_jerk=integrated_squared_jerk(d3),
        velocity_ratio=peak_v / limits.velocity,
        acceleration_ratio=peak_a / limits.acceleration,
        jerk_ratio=peak_j / limits.jerk,
        max_via_deviation=deviation,
        max_acceleration_step=acceleration_step(d2),
    )


def limit_scale_factor(traj: Trajectory, limits: JointLimits, jerk: bool = True,
                       margin: float = 1.0) -> float:
    """The uniform time-scaling factor k that brings the binding peak/limit ratio to
    ``margin``: k = max(r_v / m, sqrt(r_a / m), cbrt(r_j / m)) over joints (k > 1 slows
    down). Velocity scales with 1/k, acceleration 1/k^2, jerk 1/k^3."""
    r_v = (piece_peaks(traj.pp.derivative(1)) / limits.velocity).max()
    r_a = (piece_peaks(traj.pp.derivative(2)) / limits.acceleration).max()
    k = max(r_v / margin, np.sqrt(r_a / margin))
    if jerk:
        r_j = (piece_peaks(traj.pp.derivative(3)) / limits.jerk).max()
        k = max(k, np.cbrt(r_j / margin))
    return float(k)
