"""A current-mode computed-torque controller, beside the feedforward velocity PID.

Per cycle, from the measured q, q̇ and the trajectory's q_d, q̇_d, q̈_d:

    τ = ID(q, q̇, q̈_d + K_d ė + K_p e + K_i ∫e) + D q̇ + f_c tanh(q̇_d / ω_c),  e = q_d − q

where ID is the arm's rigid-body inverse dynamics (:class:`~bob_opt.physics.dynamics.
ArmDynamics`: the model file's inertias, the rotors, the held object) and the friction
is the model file's; K_d = 3 ω_n, K_p = 3 ω_n², K_i = ω_n³ place the error's three poles
at −ω_n (critically damped, when the model is right); the integral (clamped) takes up
what the model leaves out, such as friction that is not quite the model's. Goal Current = τ / k_t (the
servo's torque constant), within the stall current. The joints run in Operating Mode 0
(current).

``hold`` gives the currents that hold the arm weightless where it is (gravity only):
the bus's stop writes them, and ``bob teach``-style gravity compensation is that alone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ComputedTorqueGains:
    """ω_n [rad/s] of the error dynamics; ω_c [rad/s] the speed over which dry
    friction's feedforward fades in (so that it does not chatter at rest); the
    integral's clamp."""

    natural_frequency: float = 60.0
    friction_speed: float = 0.02
    integral_limit: float = 0.01  # [rad s]


class ComputedTorque:
    """The controller for one phase: its dynamics (with what the arm holds)."""

    def __init__(self, dynamics, gains: ComputedTorqueGains | None = None) -> None:
        self.dyn = dynamics
        self.gains = gains or ComputedTorqueGains()
        wn = self.gains.natural_frequency
        self.kd, self.kp, self.ki = 3.0 * wn, 3.0 * wn * wn, wn**3
        self.kt = dynamics.model.joint_torque_constant  # [N m / A] per joint
        self.integral = np.zeros(4)
        self._t: float | None = None

    def torque(self, q, qd, q_des, qd_des, qdd_des, t: float | None = None) -> np.ndarray:
        """The joint torques [N m] to command at time ``t`` [s] (the integral advances
        by the time since the last call; None: it stands)."""
        q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
        e = np.asarray(q_des) - q
        if t is not None:
            if self._t is not None and t > self._t:
                lim = self.gains.integral_limit
                self.integral = np.clip(self.integral + e * (t - self._t), -lim, lim)
            self._t = t
        a = np.asarray(qdd_des) + self.kd * (np.asarray(qd_des) - qd) + self.kp * e + self.ki * self.integral
        dyn = self.dyn
        friction = dyn.viscous * qd + dyn.coulomb * np.tanh(np.asarray(qd_des) / self.gains.friction_speed)
        return dyn.rigid(q, qd, a) + friction

    def currents(self, torque) -> np.ndarray:
        """Goal Current [A] for ``torque`` [N m]."""
        return np.asarray(torque, dtype=float) / self.kt

    def hold(self, q) -> np.ndarray:
        """The currents [A] that hold the arm weightless at ``q``."""
        return self.currents(self.dyn.gravity(q))
