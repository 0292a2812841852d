"""Excitation trajectories for identification: periodic joint motions that make every
base parameter visible in the torque.

Each joint follows a finite Fourier series about a centre pose ``q0`` (Swevers et al.,
1997), period ``T = 2 pi / w``::

    q_j(t) = q0_j + sum_l  a_jl / (w l) sin(w l t) + b_jl / (w l) (1 - cos(w l t))

so ``q(0) = q0``; the coefficients are constrained to ``sum_l a_jl = 0`` and
``sum_l l b_jl = 0``, so the motion also starts (and, being periodic, ends) at rest
with zero acceleration. :func:`design` draws seeded candidates, scales each into the
joint limits (a share of the model's position range, timing velocity and acceleration),
keeps those whose whole motion is collision-free with a clearance to the table and to
the arm itself (the compiled motion checker), and returns the one whose base regressor
is best conditioned.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bob_opt.errors import InputError
from bob_opt.model.arm_model import ArmModel
from bob_opt.timing.trajectory import Trajectory

#: The default centre pose [rad]: reaching forward, well above the table.
CENTRE = (0.0, -0.35, 0.25, 0.35)


@dataclass(frozen=True)
class Excitation:
    """A periodic excitation: ``a``, ``b`` (4, L) [rad/s] about ``q0`` (4,) [rad], base
    frequency ``2 pi / period``, run ``periods`` times.

    Attributes:
        condition: Condition number of its base regressor (columns scaled to unit
            norm) at design time; smaller is better.
    """

    q0: np.ndarray
    a: np.ndarray
    b: np.ndarray
    period: float
    periods: int = 1
    condition: float = math.nan

    @property
    def duration(self) -> float:
        return self.period * self.periods

    def sample(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, qd, qdd), each (m, 4), at times ``t`` (m,) [s]."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        w = 2 * math.pi / self.period
        ell = np.arange(1, self.a.shape[1] + 1)
        wt = w * np.outer(t, ell)  # (m, L)
        s, c = np.sin(wt), np.cos(wt)
        q = self.q0 + (s / (w * ell)) @ self.a.T + ((1 - c) / (w * ell)) @ self.b.T
        qd = c @ self.a.T + s @ self.b.T
        qdd = (-s * (w * ell)) @ self.a.T + (c * (w * ell)) @ self.b.T
        return q, qd, qdd

    def trajectory(self, knot: float = 0.02) -> Trajectory:
        """The motion as a :class:`Trajectory` the executor runs: quintic Hermite pieces
        through the exact position, velocity and acceleration every ``knot`` seconds."""
        from scipy.interpolate import BPoly, PPoly

        n = max(2, int(math.ceil(self.duration / knot)) + 1)
        t = np.linspace(0.0, self.duration, n)
        q, qd, qdd = self.sample(t)
        y = np.stack([q, qd, qdd], axis=1)  # (n, 3, 4)
        pp = PPoly.from_bernstein_basis(BPoly.from_derivatives(t, y))
        pp.extrapolate = False
        return Trajectory(pp, t[[0, -1]], q[[0, -1]], "excitation",
                          {"period": self.period, "periods": self.periods,
                           "harmonics": int(self.a.shape[1])})


def _constrained(rng: np.random.Generator, harmonics: int) -> tuple[np.ndarray, np.ndarray]:
    """Random (a, b) (4, L) on the constraints: rows of a sum to 0, rows of l*b too."""
    ell = np.arange(1, harmonics + 1, dtype=float)
    a = rng.standard_normal((4, harmonics))
    b = rng.standard_normal((4, harmonics))
    a -= a.mean(axis=1, keepdims=True)
    b -= np.outer(b @ ell, ell) / (ell @ ell)
    return a, b


def _scaled(model: ArmModel, q0, a, b, period, share) -> tuple[np.ndarray, np.ndarray] | None:
    """(a, b) scaled up to the limits (``share`` of each), or None if ``q0`` is outside."""
    ex = Excitation(np.asarray(q0, float), a, b, period)
    t = np.linspace(0.0, period, 2001)  # peaks between samples: below 1e-4 of them
    q, qd, qdd = ex.sample(t)
    dq = q - ex.q0
    lo, hi = model.lower, model.upper
    room_up = share * (hi - ex.q0)
    room_down = share * (ex.q0 - lo)
    if np.any(room_up <= 0) or np.any(room_down <= 0):
        return None
    with np.errstate(divide="ignore"):
        limits = [np.min(np.where(dq > 0, room_up / dq, np.inf), axis=0),
                  np.min(np.where(dq < 0, -room_down / dq, np.inf), axis=0),
                  share * model.timing_velocity / np.abs(qd).max(axis=0),
                  share * model.acceleration_limit / np.abs(qdd).max(axis=0)]
    k = 0.999 * np.min(limits, axis=0)[:, None]  # per joint
    return a * k, b * k


def clearance_world(model: ArmModel, tool: str = "standard", held: float = 0.0):
    """The collision world an excitation keeps clear of: the arm with ``tool`` over the
    bare table, holding a cube of edge ``held`` [m] centred on the tip (0: none)."""
    from bob_opt.collision.world import CollisionWorld
    from bob_opt.scene.library import pick_and_place_scene

    attached = None
    if held > 0:
        from bob_opt.collision import geometry
        from bob_opt.collision.bodies import Attachment

        attached = Attachment("payload", geometry.box([held] * 3))
    return CollisionWorld(model, tool, obstacles=pick_and_place_scene(()), attached=attached)


def design(model: ArmModel, seed: int = 0, q0=CENTRE, period: float = 10.0,
           harmonics: int = 5, periods: int = 2, candidates: int = 20, share: float = 0.9,
           clearance: float = 0.01, tool: str = "standard", held: float = 0.0) -> Excitation:
    """The best-conditioned of ``candidates`` seeded excitations that stay within
    ``share`` of the limits and keep ``clearance`` [m] from the table and the arm.
    ``held`` [m]: the edge of a cube centred on the tool tip that the arm holds (a
    payload), kept as clear; 0 for none."""
    from bob_opt.collision.motion import MotionChecker
    from bob_opt.physics.identify import Regressor, base_parameters

    if not (period > 0 and harmonics >= 1 and periods >= 1 and candidates >= 1 and 0 < share <= 1):
        raise InputError("excitation", "needs period > 0, harmonics, periods and candidates "
                         ">= 1, and a share of the limits in (0, 1]")
    q0 = np.asarray(q0, dtype=float)
    checker = MotionChecker(clearance_world(model, tool, held), margin=clearance)
    if not checker.free(q0):
        raise InputError("excitation centre", f"the pose {q0.round(3).tolist()} is in collision")
    regressor = Regressor(model, tool)
    rng = np.random.default_rng([0x45584349, int(seed)])  # "EXCI"
    t_cond = np.linspace(0.0, period, 241)[:-1]
    t_path = np.linspace(0.0, period, 401)
    basis = None
    best: Excitation | None = None
    for _ in range(candidates):
        ab = _scaled(model, q0, *_constrained(rng, harmonics), period, share)
        if ab is None:
            raise InputError("excitation centre", f"the pose {q0.round(3).tolist()} is at a "
                             "joint limit")
        ex = Excitation(q0, ab[0], ab[1], period, periods)
        if not checker.path_free(ex.sample(t_path)[0]):
            continue
        Y, _ = regressor.matrix(*ex.sample(t_cond))
        A = Y.reshape(-1, Y.shape[-1])
        if basis is None:
            basis = base_parameters(A, regressor.names)
        cols = A[:, basis.independent]
        cond = float(np.linalg.cond(cols / np.linalg.norm(cols, axis=0)))
        if best is None or cond < best.condition:
            best = Excitation(q0, ab[0], ab[1], period, periods, cond)
    if best is None:
        raise InputError("excitation", f"none of {candidates} candidates about "
                         f"{q0.round(3).tolist()} kept {clearance * 1000:.0f} mm of clearance; "
                         "try another centre pose or a smaller share of the limits")
    return best
