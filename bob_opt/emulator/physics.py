"""Physics of the emulated arm: XM430-W350 motors, friction, gravity from the link
masses, hard stops, and the gripper closing on an object.

Per servo, on a fixed step (1 ms), from the PWM its firmware (:mod:`.servo`) puts out:

* a DC-motor model at 12 V turns PWM into output torque:
  tau = tau_stall * (u - omega / omega_no_load), u = PWM / 885, clamped to +-tau_stall;
* the joint integrates J domega/dt = tau + tau_gravity - tau_friction, with Coulomb and
  viscous friction and stiction below 0.02 rad/s (much higher with torque off: the
  353.5:1 gear train is hard to back-drive, so a resting arm stays put); hard stops at
  the joint limits.

Gravity uses the arm model's link masses (``model.masses``, from the ROBOTIS URDF), plus
a held object at the tip; inertia and friction are the model's servo figures.
"""

from __future__ import annotations

import math

import numpy as np

from bob_opt.kinematics.forward import FrameEvaluator, frames
from bob_opt.model.arm_model import ArmModel

G = 9.81
PWM_MAX = 885


class ArmPhysics:
    """State and integration of the four joints and the gripper servo.

    Joint positions [rad], velocities [rad/s]; index 4 is the gripper servo.

    Gravity is the gradient of the potential energy. Joint 1 turns about the vertical
    and joints 2-4 about parallel horizontal axes, so every height in the arm is
    ``c + sum_m A_m cos(S_m) + B_m sin(S_m)`` with ``S_m = sum_{j <= m} s_j q_j`` over
    joints 2..m (``s_j`` = +-1, the axis's sense). The coefficients are fitted once from
    the model's FK and checked exact; a step then costs a few sines, not a chain of
    4x4 products (the emulator must answer the bus between steps).
    """

    def __init__(self, model: ArmModel, q0, gravity: bool = True, friction: bool = True) -> None:
        self.model = model
        self.motor = model.servo
        self.stall_torque = model.servo.stall_torque
        self.no_load_speed = model.servo.no_load_speed
        #: motor torque [N m] of each servo in the last step (its current is this / Kt)
        self.motor_torque = [0.0] * 5
        self.gravity = gravity
        self.friction = friction
        self.q = np.array(q0, dtype=float)
        self.v = np.zeros(5)
        # per joint and the gripper, as lists: the step is scalar Python
        self.lower = model.lower.tolist() + [min(model.gripper.closed_position, model.gripper.open_position) - 0.1]
        self.upper = model.upper.tolist() + [max(model.gripper.closed_position, model.gripper.open_position) + 0.1]
        self.inertia = [self.motor.rotor_inertia] * 4 + [model.gripper.inertia]
        self.held_mass = 0.0
        self.object_stop: float | None = None  # gripper position where the fingers meet an object
        tool = model.tool_names[0]
        self._frames = FrameEvaluator(model.chain_with_tool(tool),
                                      ("link1", "link2", "link3", "link4", f"{tool}_tip"))
        home = frames(np.zeros(4), tool, model)
        names = ("link1", "link2", "link3", "link4")
        self._mass = np.array([m.mass for m in model.masses])
        self._carrier = np.array([names.index(m.frame) for m in model.masses])
        self._local = np.array([np.linalg.inv(home[m.frame]) @ np.append(home[m.frame][:3, 3] + m.com, 1.0)
                                for m in model.masses])
        self._sense, self._links_ab, self._tip_ab = self._fit_potential()
        g = model.gripper
        self._closing = float(np.sign(g.closed_position - g.open_position))

    # ------------------------------------------------------------------ gravity

    def heights(self, q: np.ndarray) -> tuple[np.ndarray, float]:
        """Heights [m] of the link COMs (3,) and of the tool tip, from the full FK."""
        F = self._frames(np.asarray(q, dtype=float)[:4])
        P = np.einsum("kij,kj->ki", F[self._carrier, :3, :], self._local)
        return P[:, 2], float(F[4, 2, 3])

    def _fit_potential(self):
        """Per-joint axis sense and the (A_m, B_m) coefficients (m = joints 2..4) of the
        link masses' potential height sum and of the tip's height, fitted from the FK."""
        F0 = self._frames(np.zeros(4))
        axes = F0[:4, :3, 2]
        if abs(abs(axes[0, 2]) - 1.0) > 1e-9:
            raise ValueError("the arm's gravity model needs joint 1 to turn about the vertical")
        ref = axes[1]
        sense = np.array([0.0] + [float(np.sign(ref @ a)) for a in axes[1:]])
        if np.any(np.abs(np.abs(axes[1:] @ ref) - 1.0) > 1e-9) or abs(ref[2]) > 1e-9:
            raise ValueError("the arm's gravity model needs joints 2-4 about parallel horizontal axes")
        rng = np.random.default_rng(0)
        Q = rng.uniform(-np.pi, np.pi, size=(64, 4))

        def basis(q):
            S = np.cumsum(sense[1:] * q[..., 1:4], axis=-1)
            return np.concatenate([np.ones(q.shape[:-1] + (1,)), np.cos(S), np.sin(S)], axis=-1)

        X = basis(Q)
        z = [self.heights(q) for q in Q]
        zs = np.array([links for links, _ in z])  # (64, 3)
        zt = np.array([tip for _, tip in z])
        # links: sum_i m_i z_i; the tip: z_tip (times the held mass at run time)
        y_links = zs @ self._mass
        coef_links, *_ = np.linalg.lstsq(X, y_links, rcond=None)
        coef_tip, *_ = np.linalg.lstsq(X, zt, rcond=None)
        worst = max(np.abs(X @ coef_links - y_links).max() / self._mass.sum(),
                    np.abs(X @ coef_tip - zt).max())
        if worst > 1e-9:
            raise ValueError(f"the arm is not planar enough for its gravity model ({worst:.2e} m)")
        def cos_sin(c):  # (A_2..A_4), (B_2..B_4)
            return tuple(c[1:4]), tuple(c[4:7])

        return tuple(sense), cos_sin(coef_links), cos_sin(coef_tip)

    def gravity_torque(self, q) -> list[float]:
        """Torque [N m] gravity puts on each joint about its axis (4,)."""
        if not self.gravity:
            return [0.0, 0.0, 0.0, 0.0]
        (a_l, b_l), (a_t, b_t) = self._links_ab, self._tip_ab
        held = self.held_mass
        sense = self._sense
        s = 0.0
        dv = [0.0, 0.0, 0.0]  # dV/dS_m / g
        for m in range(3):
            s += sense[m + 1] * float(q[m + 1])
            c, sn = math.cos(s), math.sin(s)
            a, b = a_l[m] + held * a_t[m], b_l[m] + held * b_t[m]
            dv[m] = -a * sn + b * c
        # dV/dq_j = s_j * sum_{m >= j} dV/dS_m; tau = -dV/dq
        return [0.0,
                -G * sense[1] * (dv[0] + dv[1] + dv[2]),
                -G * sense[2] * (dv[1] + dv[2]),
                -G * sense[3] * dv[2]]

    # ------------------------------------------------------------------ integration

    def step(self, dt: float, u, torque_on, torque_limit=None) -> None:
        """Advance by ``dt`` [s] with PWM fractions ``u`` (5,); torque-off motors are free;
        ``torque_limit`` (5,) [N m] caps each motor (a servo's current limit), or None.

        Scalar Python on purpose: for five joints it is several times faster than
        numpy's per-call overhead."""
        m = self.motor
        stall, no_load = self.stall_torque, self.no_load_speed
        motor_torque = self.motor_torque
        grav = self.gravity_torque(self.q)
        q, v = self.q.tolist(), self.v.tolist()
        lower, upper, inertia = self.lower, self.upper, self.inertia
        for k in range(5):
            vk = v[k]
            on = bool(torque_on[k])
            if on:
                uk = min(1.0, max(-1.0, float(u[k])))
                cap = stall if torque_limit is None else min(stall, torque_limit[k])
                tau = min(cap, max(-cap, stall * (uk - vk / no_load)))
            else:
                tau = 0.0
            motor_torque[k] = tau
            if k < 4:
                tau += grav[k]
            if self.friction:
                if abs(vk) > m.stiction_speed:
                    tau -= math.copysign(m.coulomb_friction, vk) + m.viscous_friction * vk
                else:
                    hold = m.stiction if on else m.backdrive_stiction
                    if abs(tau) <= hold:
                        tau, vk = 0.0, 0.0  # static friction takes it all
                    else:
                        tau -= math.copysign(hold, tau)
            vk += tau / inertia[k] * dt
            qk = q[k] + vk * dt
            # hard stops: inelastic
            if qk < lower[k]:
                qk = lower[k]
                vk = max(vk, 0.0)
            elif qk > upper[k]:
                qk = upper[k]
                vk = min(vk, 0.0)
            q[k], v[k] = qk, vk
        if self.object_stop is not None and (q[4] - self.object_stop) * self._closing > 0:
            q[4] = self.object_stop
            if v[4] * self._closing > 0:
                v[4] = 0.0
        self.q[:] = q
        self.v[:] = v
