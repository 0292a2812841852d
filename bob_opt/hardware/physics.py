"""Physics of the emulated arm: XM430-W350 motors, their firmware loops, friction,
gravity from the link masses, hard stops, and the gripper closing on an object.

Per servo, on a fixed step (1 ms):

* the firmware's controller turns the goal into PWM: a velocity PI in velocity mode,
  a position PID behind a trapezoidal profile in (current-based) position mode, with the
  control table's gains and units (KvP / 128, KvI / 65536 per ms; KpP / 128 ...);
* a DC-motor model at 12 V turns PWM into output torque:
  tau = tau_stall * (u - omega / omega_no_load), u = PWM / 885, clamped to +-tau_stall;
* the joint integrates J domega/dt = tau + tau_gravity - tau_friction, with Coulomb and
  viscous friction and stiction below 0.02 rad/s (much higher with torque off: the
  353.5:1 gear train is hard to back-drive, so a resting arm stays put); hard stops at
  the joint limits.

Gravity uses the ROBOTIS URDF link masses: upper arm 0.138 kg with its COM at (0.010, 0,
0.102) m from joint 2 at q = 0, forearm 0.133 kg at 0.091 m along it, wrist and gripper
0.143 kg at 0.044 m from joint 4 along the tool axis, plus a held object at the tip.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bob_opt.kinematics.forward import FrameEvaluator, frames
from bob_opt.model.arm_model import ArmModel

G = 9.81
PWM_MAX = 885


@dataclass(frozen=True)
class MotorParams:
    """XM430-W350 at 12 V, on the output shaft."""

    stall_torque: float = 4.1  # [N m]
    no_load_speed: float = 46.0 * 2 * math.pi / 60  # [rad/s]
    gear_ratio: float = 353.5
    inertia: float = 0.012  # [kg m^2] rotor reflected through the gears, plus the horn
    coulomb: float = 0.05  # [N m]
    stiction: float = 0.09  # [N m] breakaway torque below stiction_speed
    stiction_speed: float = 0.02  # [rad/s]
    viscous: float = 0.02  # [N m s/rad]
    backdrive_stiction: float = 1.0  # [N m] the 353.5:1 gear train holds a free motor still


#: (mass [kg], COM in the base frame at q = 0 relative to the carrying joint's origin,
#: carrying frame) from the ROBOTIS URDF.
LINK_MASSES = (
    (0.138, (0.010, 0.0, 0.102), "link2"),
    (0.133, (0.091, 0.0, 0.0), "link3"),
    (0.143, (0.044, 0.0, 0.0), "link4"),
)


class ArmPhysics:
    """State and integration of the four joints and the gripper servo.

    Joint positions [rad], velocities [rad/s]; index 4 is the gripper servo.
    """

    def __init__(self, model: ArmModel, q0, motor: MotorParams | None = None,
                 gravity: bool = True, friction: bool = True) -> None:
        self.model = model
        self.motor = motor or MotorParams()
        self.gravity = gravity
        self.friction = friction
        self.q = np.array(q0, dtype=float)
        self.v = np.zeros(5)
        self.lower = np.append(model.lower, min(model.gripper.closed_position, model.gripper.open_position) - 0.1)
        self.upper = np.append(model.upper, max(model.gripper.closed_position, model.gripper.open_position) + 0.1)
        self.inertia = np.array([self.motor.inertia] * 4 + [self.motor.inertia * 0.5])
        self.held_mass = 0.0
        self.object_stop: float | None = None  # gripper position where the fingers meet an object
        tool = model.tool_names[0]
        self._frames = FrameEvaluator(model.chain_with_tool(tool),
                                      ("link1", "link2", "link3", "link4", f"{tool}_tip"))
        home = frames(np.zeros(4), tool, model)
        names = ("link1", "link2", "link3", "link4")
        self._mass = np.array([m for m, _, _ in LINK_MASSES])
        self._carrier = np.array([names.index(f) for _, _, f in LINK_MASSES])
        self._local = np.array([np.linalg.inv(home[f]) @ np.append(home[f][:3, 3] + com, 1.0)
                                for _, com, f in LINK_MASSES])
        # carried[j, i]: joint j moves mass i (the mass rides on frame >= j)
        self._carried = (self._carrier[None, :] >= np.arange(4)[:, None]).astype(float)
        self._carried_held = np.hstack([self._carried, np.ones((4, 1))])

    def gravity_torque(self, q: np.ndarray) -> np.ndarray:
        """Torque [N m] gravity puts on each joint about its axis, shape (4,)."""
        if not self.gravity:
            return np.zeros(4)
        F = self._frames(q[:4])  # link1..link4, tip; joint j turns about F[j]'s z axis
        P = np.einsum("kij,kj->ki", F[self._carrier, :3, :], self._local)  # (nm, 3) COMs
        mass = self._mass.copy()
        if self.held_mass > 0:
            P = np.vstack([P, F[4, :3, 3]])
            mass = np.append(mass, self.held_mass)
            carried = self._carried_held
        else:
            carried = self._carried
        D = P[None, :, :] - F[:, None, :3, 3][:4]  # (4, nm, 3)
        A = F[:4, :3, 2]
        # axis . (d x (0, 0, -m g)) = -m g (a_x d_y - a_y d_x)
        lever = A[:, None, 0] * D[:, :, 1] - A[:, None, 1] * D[:, :, 0]
        return (-G * mass[None, :] * lever * carried).sum(axis=1)

    def motor_torque(self, u: np.ndarray) -> np.ndarray:
        m = self.motor
        tau = m.stall_torque * (np.clip(u, -1.0, 1.0) - self.v / m.no_load_speed)
        return np.clip(tau, -m.stall_torque, m.stall_torque)

    def step(self, dt: float, u: np.ndarray, torque_on: np.ndarray) -> None:
        """Advance by ``dt`` [s] with PWM fractions ``u`` (5,); torque-off motors are free."""
        m = self.motor
        tau = np.where(torque_on, self.motor_torque(u), 0.0)
        tau[:4] += self.gravity_torque(self.q)
        if self.friction:
            moving = np.abs(self.v) > m.stiction_speed
            drive = tau
            # A motor with torque off is back-driven through the whole gear train.
            hold = np.where(torque_on, m.stiction, m.backdrive_stiction)
            stuck = ~moving & (np.abs(drive) <= hold)
            fric = np.where(moving, m.coulomb * np.sign(self.v) + m.viscous * self.v,
                            np.clip(drive, -hold, hold))
            tau = tau - fric
            self.v = np.where(stuck, 0.0, self.v)
        acc = tau / self.inertia
        self.v = self.v + acc * dt
        self.q = self.q + self.v * dt
        # hard stops: inelastic
        low, high = self.q < self.lower, self.q > self.upper
        self.q = np.clip(self.q, self.lower, self.upper)
        self.v = np.where((low & (self.v < 0)) | (high & (self.v > 0)), 0.0, self.v)
        if self.object_stop is not None:
            g = self.model.gripper
            closing = np.sign(g.closed_position - g.open_position)
            if (self.q[4] - self.object_stop) * closing > 0:
                self.q[4] = self.object_stop
                if self.v[4] * closing > 0:
                    self.v[4] = 0.0
