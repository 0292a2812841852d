"""Inverse dynamics of the arm, and the torque its servos have, from the one arm model.

The rigid-body dynamics are MuJoCo's (``mj_inverse``) on the model
:mod:`bob_opt.physics.mjcf` generates from the arm model file -- the same links, inertias
and rotor armatures as the emulated arm -- with, optionally, a held object's mass on the
tip. Friction is the model file's: viscous ``D q̇`` and dry ``f_c sign(q̇)``.

What a servo can give at speed ``ω`` is its 12 V speed-torque line scaled by a margin:
``τ_avail(ω) = margin · τ_stall · (1 − |ω| / ω₀)`` (default margin 0.7: the rest is
left to the feedback loops and to what the model does not know).
"""

from __future__ import annotations

import numpy as np

from bob_opt.model.arm_model import ArmModel

#: The part of the speed-torque line a timing may plan to use.
DEFAULT_MARGIN = 0.7


class ArmDynamics:
    """τ(q, q̇, q̈) [N m] of the four joints for ``tool``, holding ``payload`` [kg] at
    ``payload_pose`` (4x4, in the tip frame; default: on the tip)."""

    def __init__(self, model: ArmModel, tool: str = "standard", payload: float = 0.0,
                 payload_pose: np.ndarray | None = None, margin: float = DEFAULT_MARGIN) -> None:
        import mujoco

        from bob_opt.physics import mjcf

        if not 0.0 < margin <= 1.0:
            raise ValueError(f"margin must be in (0, 1], got {margin}")
        self.model, self.tool, self.payload, self.margin = model, tool, float(payload), float(margin)
        pose = np.eye(4) if payload_pose is None else np.asarray(payload_pose, dtype=float)
        xml = mjcf.build_mjcf(model, {"tool": tool, "obstacles": [], "objects": []},
                              payload=(self.payload, pose[:3, 3]) if self.payload > 0 else None)
        self.mj = mujoco.MjModel.from_xml_string(xml)
        self.mj.dof_damping[:] = 0.0  # friction is added here, from the model file
        self.mj.dof_frictionloss[:] = 0.0
        self.mj.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
        self.data = mujoco.MjData(self.mj)
        joints = [self.mj.joint(name) for name in mjcf.JOINTS]
        self._q = np.array([int(j.qposadr[0]) for j in joints])
        self._d = np.array([int(j.dofadr[0]) for j in joints])
        servo = model.servo
        # per joint: a servo's stall torque goes with its torque constant (stall current fixed)
        self.stall = servo.stall_torque * (model.joint_torque_constant / servo.torque_constant)
        self.no_load = servo.no_load_speed
        self.viscous = model.joint_viscous
        self.coulomb = model.joint_coulomb

    def rigid(self, q, qd, qdd) -> np.ndarray:
        """M(q) q̈ + C(q, q̇) q̇ + g(q), shape (..., 4), without friction."""
        q, qd, qdd = (np.asarray(x, dtype=float) for x in (q, qd, qdd))
        shape = np.broadcast_shapes(q.shape, qd.shape, qdd.shape)
        q, qd, qdd = (np.broadcast_to(x, shape).reshape(-1, 4) for x in (q, qd, qdd))
        return inverse_rows(self.mj, self.data, self._q, self._d, q, qd, qdd).reshape(shape)

    def gravity(self, q) -> np.ndarray:
        """g(q) [N m], shape (..., 4): what holds the arm still (and weightless)."""
        zero = np.zeros(np.shape(q))
        return self.rigid(q, zero, zero)

    def torque(self, q, qd, qdd) -> np.ndarray:
        """The joint torque the motion needs [N m]: rigid body plus friction."""
        qd = np.asarray(qd, dtype=float)
        return self.rigid(q, qd, qdd) + self.viscous * qd + self.coulomb * np.sign(qd)

    def available(self, qd) -> np.ndarray:
        """What the servos may give at joint speeds ``qd`` [N m] (the margin applied)."""
        return self.margin * self.stall * np.maximum(0.0, 1.0 - np.abs(np.asarray(qd, float)) / self.no_load)

    def load_ratio(self, q, qd, qdd) -> np.ndarray:
        """|needed| / available, per sample and joint (> 1: over the limit)."""
        need = np.abs(self.torque(q, qd, qdd))
        avail = self.available(qd)
        return np.where(avail > 0, need / np.maximum(avail, 1e-12), np.inf)

    def stall_ratio(self, q, qd, qdd) -> np.ndarray:
        """|needed| / stall torque, per sample and joint."""
        return np.abs(self.torque(q, qd, qdd)) / self.stall


def inverse_rows(mj, data, qadr, dadr, q, qd, qdd) -> np.ndarray:
    """MuJoCo's inverse dynamics (``mj_inverse``) of ``mj`` at each row of ``q``, ``qd``,
    ``qdd`` (n, 4): the joints' generalised forces (n, 4), every other degree of freedom
    at rest (its position as it stands in ``data``). ``qadr`` / ``dadr``: the joints'
    position and dof addresses."""
    import mujoco

    out = np.empty_like(q)
    for k in range(len(q)):
        data.qpos[qadr] = q[k]
        data.qvel[:] = 0.0
        data.qacc[:] = 0.0
        data.qvel[dadr] = qd[k]
        data.qacc[dadr] = qdd[k]
        mujoco.mj_inverse(mj, data)
        out[k] = data.qfrc_inverse[dadr]
    return out


def for_phase(model: ArmModel, tool: str, phase, margin: float = DEFAULT_MARGIN) -> ArmDynamics:
    """The dynamics of a plan's ``phase``: ``tool``, and the object it holds
    (``phase.held``: its mass at its pose in the tip frame)."""
    held = phase.held
    if held is None:
        return for_tool(model, tool, margin)
    return _cached(model, tool, float(held.mass), np.asarray(held.pose, dtype=float), margin)


def for_tool(model: ArmModel, tool: str, margin: float = DEFAULT_MARGIN) -> ArmDynamics:
    """The dynamics of the arm with ``tool`` holding nothing (kept, as :func:`for_phase`'s)."""
    return _cached(model, tool, 0.0, None, margin)


_CACHE: dict = {}


def _cached(model, tool, mass, pose, margin) -> ArmDynamics:
    # the payload's exact position: a rounded key would hand a phase the dynamics of a
    # nearly equal one made earlier, and a result would depend on what ran before it
    at = None if pose is None else np.ascontiguousarray(pose[:3, 3], dtype=float).tobytes()
    key = (id(model), tool, mass, at, margin)
    hit = _CACHE.get(key)
    if hit is None or hit.model is not model:  # (the entry keeps its model alive: belt and braces)
        if len(_CACHE) > 32:
            _CACHE.clear()
        hit = _CACHE[key] = ArmDynamics(model, tool, mass, pose, margin)
    return hit
