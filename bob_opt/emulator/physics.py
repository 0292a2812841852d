"""The emulated arm's physics: MuJoCo, on the model :mod:`.mjcf` generates from the arm
model and the task's scene.

Per servo, on the emulator's 1 ms step, from the PWM its firmware (:mod:`.servo`) puts out:

* a DC-motor model at 12 V turns PWM into output torque:
  tau = tau_stall * (u - omega / omega_no_load), u = PWM / 885, clamped to +-tau_stall
  (and, in current-based position mode, to the current limit times the torque constant);
* MuJoCo applies it to the joint -- the gripper servo's through its rack to the fingers
  (or jaws, or the buzzer loop) -- with the rotor's inertia as armature, viscous and
  Coulomb friction on every joint, gravity, the joint limits, and every contact between
  the arm, the scene and its objects. A servo with torque off is held by its gear train
  (friction ``backdrive_stiction``).

What the judges of a run need from the physics is kept here too: where the pen touched
the whiteboard, and when and how close the buzzer loop came to the wire.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from bob_opt.collision.dimensions import LOOP_RADIUS, LOOP_WIRE
from bob_opt.physics import mjcf
from bob_opt.model.arm_model import ArmModel

if TYPE_CHECKING:
    from bob_opt.emulator.plant import Plant

#: [m] spacing of the points along the wire for the loop's clearance
WIRE_SAMPLE = 0.0004


def _selector(indices: list[int]):
    """``indices`` as a slice when they are consecutive (a view, no gather), else as is."""
    if indices == list(range(indices[0], indices[0] + len(indices))):
        return slice(indices[0], indices[0] + len(indices))
    return np.asarray(indices, dtype=np.intp)


class ArmPhysics:
    """The arm (and its scene) in MuJoCo. ``q``, ``v`` (5,): the four joints [rad, rad/s]
    and the gripper servo's angle and rate; ``motor_torque`` (5,) [N m] the last step's.
    ``payload`` [kg]: a body fixed at the tool tip (:class:`EmulatorConfig`), or 0."""

    def __init__(self, model: ArmModel, q0, scene: dict | None = None, gravity: bool = True,
                 friction: bool = True, plant: Plant | None = None,
                 payload: float = 0.0) -> None:
        import mujoco

        self._mj = mujoco
        self.model = model
        self.motor = model.servo
        self.stall_torque = model.servo.stall_torque
        self.no_load_speed = model.servo.no_load_speed
        self.plant = plant if plant is not None and not plant.is_nominal else None
        play = self.plant.backlash if self.plant is not None else None
        self.xml = mjcf.build_mjcf(model, scene, payload=mjcf.tip_payload(payload), backlash=play)
        self.mj = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.mj)
        if not gravity:
            self.mj.opt.gravity[:] = 0.0
        self._joints = [self.mj.joint(name) for name in mjcf.JOINTS]
        self._qadr = [int(j.qposadr[0]) for j in self._joints]
        #: Each arm joint's DOF address in ``mj`` and ``data`` (qvel, qfrc_*), in joint order.
        self.joint_dofs = [int(j.dofadr[0]) for j in self._joints]
        # The joints whose gears have play: the motor drives, and the armature and the gear
        # friction sit on, their rotor (mjcf's ROTORS); elsewhere the joint itself.
        rotors = {k: self.mj.joint(mjcf.ROTORS[k]) for k in range(4)
                  if play is not None and play[k] > 0}
        self._rotor_qadr = [int(j.qposadr[0]) for j in rotors.values()]
        self._rotor_dofs = [int(j.dofadr[0]) for j in rotors.values()]
        self._rotor_of = list(rotors)  # the joint of each rotor
        #: Each joint's motor-side DOF address: its rotor's, or (no play) its own.
        self.drive_dofs = [int(rotors[k].dofadr[0]) if k in rotors else d
                           for k, d in enumerate(self.joint_dofs)]
        if not friction:
            self.mj.dof_frictionloss[:] = 0.0
            self.mj.dof_damping[:] = 0.0
        #: Per servo: the true stall torque [N m] (the model's, or a plant's)
        self.stall = [self.stall_torque] * 5
        #: Per joint: static friction above Coulomb [N m] (Stribeck), or None: none
        self._stribeck: list[float] | None = None
        self._stribeck_speed = 1.0
        if self.plant is not None:
            self._perturb(self.plant)
        self._friction_on = self.mj.dof_frictionloss[self.drive_dofs].copy()
        g = model.gripper
        self._g = g
        drive = next((n for n in ("finger_left", "jaw_left", "buzzer_loop")
                      if mujoco.mj_name2id(self.mj, mujoco.mjtObj.mjOBJ_JOINT, n) >= 0), None)
        self._drive = drive
        if drive is not None:
            joint = self.mj.joint(drive)
            self._gq, self._gd = int(joint.qposadr[0]), int(joint.dofadr[0])
            sense = 1.0 if g.open_position > g.closed_position else -1.0
            per_servo = float((scene or {}).get("loop_per_servo") or 1.0)
            # joint coordinate per rad of the servo, and the coordinate at the servo's zero
            if drive == "finger_left":  # each finger at opening / 2
                self._ratio = sense * g.rack
                self._offset = g.closed_opening / 2 - self._ratio * g.closed_position
            elif drive == "jaw_left":  # the jaws' inward travel: 0 when open
                self._ratio = -sense * g.rack
                self._offset = -self._ratio * g.open_position
            else:  # the loop turns about the tool axis, 0 at mid range
                self._ratio = per_servo
                self._offset = -per_servo * 0.5 * (g.open_position + g.closed_position)
        self.q = np.zeros(5)
        self.v = np.zeros(5)
        self.motor_torque = [0.0] * 5
        # MuJoCo's arrays, looked up once (each attribute access builds a new view)
        self._qpos, self._qvel, self._ctrl = self.data.qpos, self.data.qvel, self.data.ctrl
        self._qfrc_applied, self._frictionloss = self.data.qfrc_applied, self.mj.dof_frictionloss
        self._qsel = _selector(self._qadr)
        self._dsel = _selector(self.joint_dofs)
        self._ctrl_values = [0.0] * len(self._ctrl)
        self._held = [True] * 4  # each joint's friction is its torque-on one (the model's)
        self._applied = False  # qfrc_applied holds a push
        self._push: tuple[np.ndarray, float, float] | None = None
        self.data.qpos[self._qadr] = np.asarray(q0, dtype=float)[:4]
        self._centre_rotors()
        if drive is not None:
            lo, hi = self.mj.jnt_range[self.mj.joint(drive).id]
            self.data.qpos[self._gq] = min(hi, max(lo, self._ratio * float(q0[4]) + self._offset))
            if drive == "finger_left":
                right = self.mj.joint("finger_right")
                self.data.qpos[int(right.qposadr[0])] = self.data.qpos[self._gq]
        mujoco.mj_forward(self.mj, self.data)
        self._substeps = max(1, int(round(0.001 / self.mj.opt.timestep)))
        self._watch_contacts()
        self._read()

    def _perturb(self, plant: Plant) -> None:
        """The compiled model made ``plant``'s (see :mod:`bob_opt.emulator.plant`)."""
        mj = self.mj
        if plant.link_mass and len(plant.link_mass) != len(self.model.masses):
            raise ValueError(f"the plant has {len(plant.link_mass)} link masses, the model "
                             f"{len(self.model.masses)}")
        for mass, factor, shift in zip(self.model.masses, plant.link_mass, plant.com_shift):
            b = mj.body(mass.frame).id
            mj.body_mass[b] *= factor
            mj.body_inertia[b] *= factor
            mj.body_ipos[b] += np.asarray(shift, dtype=float)
        free = self._mj.mjtJoint.mjJNT_FREE
        for b in range(mj.nbody):  # the payload: every free object (cube, pen)
            if mj.body_jntnum[b] and mj.jnt_type[mj.body_jntadr[b]] == free:
                mj.body_mass[b] *= plant.payload
                mj.body_inertia[b] *= plant.payload
        drop = []
        for k, d in enumerate(self.drive_dofs):  # the gear train's: the motor side's
            mj.dof_armature[d] *= plant.armature[k]
            mj.dof_damping[d] *= plant.viscous[k]
            coulomb = mj.dof_frictionloss[d] * plant.coulomb[k]
            mj.dof_frictionloss[d] = coulomb * plant.stiction[k]  # at rest: static
            drop.append(coulomb * (plant.stiction[k] - 1.0))
        if any(drop):
            self._stribeck, self._stribeck_speed = drop, plant.stribeck_speed
        self.stall = [self.stall_torque * s for s in plant.torque_scale]
        self._mj.mj_setConst(mj, self.data)  # (resets the data: before the start pose)

    # ------------------------------------------------------------------ state

    def _read(self) -> None:
        qpos, qvel = self._qpos, self._qvel
        self.q[:4] = qpos[self._qsel]
        self.v[:4] = qvel[self._dsel]
        if self._drive is not None:
            self.q[4] = (float(qpos[self._gq]) - self._offset) / self._ratio
            self.v[4] = float(qvel[self._gd]) / self._ratio

    def _centre_rotors(self) -> None:
        """Each rotor (gear play) where its joint is, moving with it: mid-play."""
        if self._rotor_of:
            d = self.data
            d.qpos[self._rotor_qadr] = d.qpos[[self._qadr[k] for k in self._rotor_of]]
            d.qvel[self._rotor_dofs] = d.qvel[[self.joint_dofs[k] for k in self._rotor_of]]

    def set_joints(self, q, v=None) -> None:
        """Put the arm at ``q`` (4,) [rad], at rest or moving at ``v`` (4,) [rad/s]."""
        self.data.qpos[self._qadr] = np.asarray(q, dtype=float)
        self.data.qvel[:] = 0.0
        if v is not None:
            self.data.qvel[self.joint_dofs] = np.asarray(v, dtype=float)
        self._centre_rotors()
        self._mj.mj_forward(self.mj, self.data)
        self._read()

    def object_poses(self) -> dict[str, list]:
        """Every free object's pose (4x4) in the base frame."""
        out = {}
        for name in self._objects:
            body = self.data.body(name)
            T = np.eye(4)
            T[:3, :3] = body.xmat.reshape(3, 3)
            T[:3, 3] = body.xpos
            out[name] = T.tolist()
        return out

    def contacts(self) -> list[tuple[str, str, float]]:
        """What touches what now: (geom, geom, distance [m], < 0 in contact)."""
        mj, d, obj = self.mj, self.data, self._mj.mjtObj
        return [(self._mj.mj_id2name(mj, obj.mjOBJ_GEOM, int(d.contact.geom1[k])),
                 self._mj.mj_id2name(mj, obj.mjOBJ_GEOM, int(d.contact.geom2[k])), float(d.contact.dist[k]))
                for k in range(d.ncon) if d.contact.dist[k] < 0]

    # ------------------------------------------------------------------ stepping

    def push(self, force, start: float, end: float) -> None:
        """Push the tip with ``force`` (3,) [N, base frame] from emulator time ``start``
        to ``end`` [s] (a hand, for teaching)."""
        self._push = (np.asarray(force, dtype=float), float(start), float(end))

    def step(self, dt: float, u, torque_on, torque_limit=None, now: float | None = None) -> None:
        """Advance by ``dt`` [s] (whole MuJoCo steps) with PWM fractions ``u`` (5,);
        torque-off motors are free but for their gear trains' friction; ``torque_limit``
        (5,) [N m] caps each motor (a servo's current limit), or None. ``now``: the
        emulator's time, for a push."""
        no_load = self.no_load_speed
        d, mj = self.data, self.mj
        if self._applied:
            self._qfrc_applied[:] = 0.0
            self._applied = False
        if self._push is not None and now is not None:
            force, start, end = self._push
            if start <= now < end:  # the force at the tip, as joint torques
                site = self.mj.site("tip").id
                self._mj.mj_applyFT(mj, d, force, np.zeros(3), d.site_xpos[site],
                                    int(self.mj.site_bodyid[site]), self._qfrc_applied)
                self._applied = True
        v = self.v.tolist()
        if self._rotor_of:  # the motor side's speed, where the gears have play
            for k, w in zip(self._rotor_of, self._qvel[self._rotor_dofs].tolist()):
                v[k] = w
        ctrl = self._ctrl_values
        held = self._held
        if self._stribeck is not None:  # dry friction falls from static to Coulomb
            vs = self._stribeck_speed
            for k, drop in enumerate(self._stribeck):
                if held[k] and v[k] != 0.0:
                    self._qfrc_applied[self.drive_dofs[k]] += math.copysign(
                        drop * (1.0 - math.exp(-(v[k] / vs) ** 2)), v[k])
            self._applied = True
        for k in range(5):
            on = bool(torque_on[k])
            if on:
                stall = self.stall[k]
                uk = min(1.0, max(-1.0, float(u[k])))
                cap = stall if torque_limit is None else min(stall, torque_limit[k])
                tau = min(cap, max(-cap, stall * (uk - v[k] / no_load)))
            else:
                tau = 0.0
            self.motor_torque[k] = tau
            if k < 4:
                ctrl[k] = tau
                if held[k] != on:  # the joint's friction: its gear train's when torque is off
                    held[k] = on
                    self._frictionloss[self.drive_dofs[k]] = (self._friction_on[k] if on
                                                         else self.motor.backdrive_stiction)
            elif self._drive is not None:
                ctrl[4] = tau / self._ratio  # the servo's torque, through its transmission
        self._ctrl[:] = ctrl
        n = self._substeps if dt == 0.001 else max(1, int(round(dt / mj.opt.timestep)))
        step = self._mj.mj_step
        for _ in range(n):
            step(mj, d)
        self._read()
        self._look_at_contacts()

    # ------------------------------------------------------------------ what the judges see

    def _watch_contacts(self) -> None:
        mj, obj = self.mj, self._mj.mjtObj
        names = [self._mj.mj_id2name(mj, obj.mjOBJ_GEOM, i) or "" for i in range(mj.ngeom)]
        bodies = [self._mj.mj_id2name(mj, obj.mjOBJ_BODY, int(mj.geom_bodyid[i])) or "" for i in range(mj.ngeom)]
        self._objects = [self._mj.mj_id2name(mj, obj.mjOBJ_BODY, b) for b in range(mj.nbody)
                         if mj.body_jntnum[b] and mj.jnt_type[mj.body_jntadr[b]] == self._mj.mjtJoint.mjJNT_FREE]
        self._pen = {i for i, b in enumerate(bodies) if b in ("pen", "pen_felt")}
        self._pen_tip = "pen_felt" if "pen_felt" in bodies else "pen"  # its origin: the tip
        self._board = {i for i, b in enumerate(bodies) if b == "whiteboard"}
        self._loop = {i for i, n in enumerate(names) if n.startswith("buzzer_loop")}
        self._wire = {i for i, b in enumerate(bodies) if b == "wire"}
        self._wire_points, self._wire_radius = self._sample_wire(WIRE_SAMPLE)
        self.pen_contacts: list[tuple[float, float, float]] = []
        self.buzzes = 0
        self.loop_wire_min = math.inf
        #: Per wire point: whether the wire's axis there has passed through the ring's
        #: hole (its side of the ring's plane changed with the point inside the hole).
        self.wire_threaded = (np.zeros(len(self._wire_points), bool)
                              if self._wire_points is not None else None)
        self._wire_side: np.ndarray | None = None
        self._touching = False

    def _sample_wire(self, spacing: float):
        """Points along the wire's axis (k, 3), ``spacing`` [m] apart, and its radius."""
        if not (self._loop and self._wire):
            return None, 0.0
        d, pts, radius = self.data, [], 0.0
        for i in sorted(self._wire):
            size = self.mj.geom_size[i]
            if int(self.mj.geom_type[i]) in (int(self._mj.mjtGeom.mjGEOM_CYLINDER), int(self._mj.mjtGeom.mjGEOM_CAPSULE)):
                axis = d.geom_xmat[i].reshape(3, 3)[:, 2] * size[1]
                a, b = d.geom_xpos[i] - axis, d.geom_xpos[i] + axis
                n = max(2, int(math.ceil(2 * size[1] / spacing)) + 1)
                pts.append(a + np.linspace(0.0, 1.0, n)[:, None] * (b - a))
                radius = max(radius, float(size[0]))
        return (np.vstack(pts) if pts else None), radius

    @property
    def wire_points(self) -> np.ndarray | None:
        """The points along the wire's axis (k, 3) [m] that the loop is judged on."""
        return self._wire_points

    def loop_wire_distance(self) -> float:
        """The gap [m] between the buzzer loop (the true ring: radius LOOP_RADIUS, tube
        LOOP_WIRE, centred on its body, its axis the body's y) and the wire, from points
        along the wire's axis (exact to half their spacing)."""
        body = self.data.body("buzzer_loop")
        n = body.xmat.reshape(3, 3)[:, 1]
        v = self._wire_points - body.xpos
        h = v @ n
        rho = np.sqrt(np.maximum(np.einsum("ij,ij->i", v, v) - h * h, 0.0))
        gap = np.sqrt((rho - LOOP_RADIUS) ** 2 + h * h) - LOOP_WIRE - self._wire_radius
        side = h >= 0.0
        if self._wire_side is not None:  # the ring's plane swept over these points
            self.wire_threaded |= (side != self._wire_side) & (rho < LOOP_RADIUS - LOOP_WIRE)
        self._wire_side = side
        return float(gap.min())

    def _look_at_contacts(self) -> None:
        if self._wire_points is not None:
            self.loop_wire_min = min(self.loop_wire_min, self.loop_wire_distance())
        d = self.data
        if not d.ncon or not (self._pen or self._loop):
            self._touching = False
            return
        touching = False
        contact = d.contact
        marked = False
        for k in range(d.ncon):
            a, b = int(contact.geom1[k]), int(contact.geom2[k])
            dist = float(contact.dist[k])
            if self._pen and not marked and dist < 1e-4 and (
                    (a in self._pen and b in self._board) or (b in self._pen and a in self._board)):
                marked = True  # the mark's centre: the tip's axis on the board
                x, y, z = (float(v) for v in d.body(self._pen_tip).xpos)
                self.pen_contacts.append((x, y, z))
            if self._loop and ((a in self._loop and b in self._wire) or (b in self._loop and a in self._wire)):
                touching = touching or dist <= 0.0
        if touching and not self._touching:
            self.buzzes += 1
        self._touching = touching
