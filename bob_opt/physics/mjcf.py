"""The emulated arm as a MuJoCo model (MJCF), generated from the arm model and a scene.

* **Bodies** follow the model's chain at q = 0: each joint's body sits at the joint's
  origin with the base frame's axes, turning about the joint's axis; its inertial is the
  model file's (the ROBOTIS URDF's mass, centre of mass and inertia tensor).
* **Colliders** are the primitives the committed meshes are the union of
  (:func:`bob_opt.collision.geometry.primitives`): boxes, cylinders and spheres as MuJoCo
  geoms of the same size, the buzzer's torus as a ring of 16 capsules (its midpoints
  0.3 mm inside the true ring). MuJoCo collides a mesh by its convex hull, which would
  fill the gap between a gripper's fingers; the primitives are exact and convex. A mesh
  with no primitives (an obstacle given as any mesh) is collided by its hull.
* **The gripper servo** drives, through its rack (``gripper.rack`` m per rad), two finger
  slide joints kept equal by an equality constraint; the pen gripper's two jaws the same
  way over a few millimetres; the buzzer loop turns about the tool axis. The servo's rotor
  inertia is the joint's armature, seen through the rack.
* **Gear backlash** (a plant's, :mod:`bob_opt.emulator.plant`; none in the model): the
  joint's motor side becomes a rotor of its own (``rotorN``, on the joint's axis, with
  the joint's armature and gear friction), which drives the link through a fixed tendon
  ``joint - rotor`` limited to +-play / 2: free within the play, a stiff stop at its ends.
* **Contacts**: the robot's geoms meet the scene and its objects, not each other (the
  planner's swept checks keep the arm clear of itself). Friction 0.6 everywhere, 0.8 on
  the fingers and jaws (rubber pads). Contacts
  are stiff (:data:`CONTACT_TIMECONST`): MuJoCo scales a contact's stiffness with the
  mass it moves, and a light cube in a strong grip needs it.
"""

from __future__ import annotations

import json
import math
from xml.sax.saxutils import quoteattr

import numpy as np

from bob_opt._cache import cached_text, source_digest
from bob_opt._geometry import quaternion_wxyz
from bob_opt.model.arm_model import ArmModel

#: MuJoCo's step [s]; the emulator's 1 ms step is this many of them.
TIMESTEP = 0.0005
#: Contacts' time constant [s], twice the step (the least MuJoCo keeps stable): with its
#: default 20 ms the fingers' 13 N grip would squeeze a 10 g cube 7 mm deep, at 1 ms 0.1 mm.
CONTACT_TIMECONST = 0.001
FRICTION = 0.6
PAD_FRICTION = 0.8
RING_CAPSULES = 16
#: Dry friction in the gear trains, made near-rigid (MuJoCo's friction loss is a soft
#: constraint: with its defaults a torque-off arm would creep 0.02 rad/s under gravity,
#: with these 1e-5 rad/s, as a 353.5:1 train that holds still).
GEAR_FRICTION = 'solreffriction="0.001 1" solimpfriction="0.999 0.9999 0.001"'
#: A marker's felt tip gives: it slides into the pen on a spring, this stiff [N/m] and
#: damped [N s/m], over at most FELT_TRAVEL [m]; so the pen, pressed ``press_mm`` into
#: the board as it draws (1 mm: 1.5 N), stays on it through the arm's sub-millimetre
#: tracking errors, and its own weight (0.1 N) hardly moves it.
FELT_STIFFNESS = 1500.0
FELT_DAMPING = 5.0
FELT_TRAVEL = 0.002
FELT_MASS = 0.0005  # [kg]
JAW_TRAVEL = 0.004  # [m] the pen gripper's jaws close by at most this much
JOINTS = ("joint1", "joint2", "joint3", "joint4")
#: The motor side of each joint when its gears have play (see the module docstring).
ROTORS = ("rotor1", "rotor2", "rotor3", "rotor4")
#: The play's end stops' time constant [s]: as stiff as the contacts.
PLAY_TIMECONST = CONTACT_TIMECONST


def _v(x) -> str:
    return " ".join(f"{float(a):.9g}" for a in np.ravel(x))


def _geom_xml(prim, origin, cls: str, name: str) -> list[str]:
    """MJCF geoms for one primitive, relative to ``origin`` (3,)."""
    o = np.asarray(origin, dtype=float)
    kind = prim[0]
    a = np.asarray(prim[1], dtype=float)  # (0,) where the primitive has no such point
    b = np.asarray(prim[2], dtype=float)
    r = float(prim[3])
    common = f'class="{cls}" name={quoteattr(name)}'
    if kind == "box":
        return [f'<geom {common} type="box" pos="{_v((a + b) / 2 - o)}" size="{_v((b - a) / 2)}"/>']
    if kind == "cylinder":
        return [f'<geom {common} type="cylinder" fromto="{_v(a - o)} {_v(b - o)}" size="{r:.9g}"/>']
    if kind == "sphere":
        return [f'<geom {common} type="sphere" pos="{_v(a - o)}" size="{r:.9g}"/>']
    if kind == "torus":
        axis = b / np.linalg.norm(b)
        u = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 0.0, 1.0])
        u /= np.linalg.norm(u)
        w = np.cross(axis, u)
        angles = np.linspace(0.0, 2 * math.pi, RING_CAPSULES + 1)
        pts = [a + r * (math.cos(t) * u + math.sin(t) * w) - o for t in angles]
        return [f'<geom {common[:-1]}_{k}" type="capsule" fromto="{_v(p)} {_v(q)}" size="{prim[4]:.9g}"/>'
                for k, (p, q) in enumerate(zip(pts[:-1], pts[1:]))]
    raise ValueError(f"unknown primitive {kind!r}")


def _prims(mesh) -> list[tuple]:
    from bob_opt.collision import geometry

    return [tuple(p)[:6] for p in geometry.primitives(mesh)]


def _inertial(mass) -> str:
    ixx, iyy, izz, ixy, ixz, iyz = mass.inertia or (1e-6, 1e-6, 1e-6, 0, 0, 0)
    return (f'<inertial pos="{_v(mass.com)}" mass="{mass.mass:.9g}" '
            f'fullinertia="{_v([ixx, iyy, izz, ixy, ixz, iyz])}"/>')


def tip_payload(mass: float) -> tuple[float, tuple[float, float, float]] | None:
    """:func:`build_mjcf`'s ``payload`` for ``mass`` [kg] centred on the tool tip (None
    for 0)."""
    return (float(mass), (0.0, 0.0, 0.0)) if mass > 0 else None


def build_mjcf(model: ArmModel, scene: dict | None = None, payload=None,
               backlash=None) -> str:
    """The MJCF XML of the arm with ``scene`` (a :meth:`bob_opt.scene.scene.Scene.spec`);
    without one, the standard tool over the bare table. ``payload``: (mass [kg], position
    [m] in the tip frame) of a held object fixed to the tip, for inverse dynamics (a
    25 mm cube's inertia). ``backlash``: each joint's gear play [rad] (4,), or None; a
    joint with play > 0 gets a rotor of its own (the module docstring).

    Generated once per model, scene, payload and program version, then read from the
    cache (:mod:`bob_opt._cache`): the emulated arm starts without loading the mesh code."""
    def plain(value):
        return np.asarray(value).tolist()

    play = [float(b) for b in backlash] if backlash is not None and any(backlash) else None
    if play is not None and (len(play) != len(JOINTS) or min(play) < 0):
        raise ValueError(f"backlash: expected {len(JOINTS)} plays >= 0 [rad], got {backlash!r}")
    key = {"model": repr(model), "scene": scene, "payload": payload,
           "code": source_digest("model", "collision", "kinematics", "physics")}
    if play is not None:  # (so the key, and the cached XML, of every other arm is as it was)
        key["backlash"] = play
    return cached_text("mjcf", json.dumps(key, sort_keys=True, default=plain),
                       lambda: _generate(model, scene, payload, play))


def _generate(model: ArmModel, scene: dict | None, payload, play=None) -> str:
    from bob_opt.collision import geometry
    from bob_opt.kinematics.forward import frames

    scene = scene or {"tool": "standard", "obstacles": [{"name": "table", "pose": np.eye(4).tolist(),
                      "primitives": _prims(geometry.table())}], "objects": []}
    tool = model.tool(scene["tool"])
    g = model.gripper
    F = frames(np.zeros(model.n_joints), tool, model)
    origins = {f"link{j}": F[f"link{j}"][:3, 3] for j in range(1, 5)}
    axes = {f"link{j}": F[f"link{j}"][:3, 2] for j in range(1, 5)}
    tip = F[f"{tool.name}_tip"][:3, 3]
    masses = {m.frame: m for m in model.masses}
    design = {name: mesh for name, _, mesh in geometry.robot_design(model)}
    parts = geometry.tool_design(model, tool)
    lines = [f'<mujoco model={quoteattr(model.name)}>',
             '<compiler angle="radian" autolimits="true"/>',
             f'<option timestep="{TIMESTEP}" integrator="implicitfast" cone="elliptic" impratio="10"/>',
             '<default>',
             f'  <geom solref="{CONTACT_TIMECONST} 1"/>',
             f'  <default class="robot"><geom contype="2" conaffinity="1" friction="{FRICTION} 0.005 0.0001" '
             f'rgba="0.3 0.3 0.35 1"/></default>',
             f'  <default class="pad"><geom contype="2" conaffinity="1" friction="{PAD_FRICTION} 0.005 0.0001" '
             f'rgba="0.15 0.15 0.15 1"/></default>',
             f'  <default class="scene"><geom contype="1" conaffinity="3" friction="{FRICTION} 0.005 0.0001" '
             f'rgba="0.8 0.7 0.5 1"/></default>',
             '  <default class="wire"><geom contype="1" conaffinity="3" rgba="0.8 0.5 0.1 1"/></default>',
             '</default>', '<asset>']
    assets_end = len(lines)
    lines += ['</asset>', '<worldbody>']
    mesh_assets: list[str] = []

    def geoms(prims, origin, cls, name, mesh=None) -> list[str]:
        if not prims and mesh is not None:  # any mesh: collided by its convex hull
            mesh_assets.append(f'<mesh name={quoteattr(name)} vertex="{_v(mesh["vertices"])}" '
                               f'face="{" ".join(str(int(i)) for i in np.ravel(mesh["faces"]))}"/>')
            return [f'<geom class="{cls}" name={quoteattr(name)} type="mesh" mesh={quoteattr(name)}/>']
        out = [] if prims else geoms(prims, np.zeros(3), "scene", obj["name"], obj.get("mesh"))
        for k, prim in enumerate(prims):
            out += _geom_xml(prim, origin, cls, f"{name}_{k}")
        return out

    for obs in scene["obstacles"]:
        T = np.asarray(obs["pose"], dtype=float)
        quat = quaternion_wxyz(T[:3, :3])
        cls = "wire" if obs["name"] == "wire" else "scene"
        lines.append(f'<body name={quoteattr(obs["name"])} pos="{_v(T[:3, 3])}" quat="{_v(quat)}">')
        lines += geoms(obs["primitives"], np.zeros(3), cls, obs["name"], obs.get("mesh"))
        lines.append('</body>')
    lines += geoms(_prims(design["base"]), np.zeros(3), "robot", "base")
    parent_origin = np.zeros(3)
    for j, joint in enumerate(JOINTS, start=1):
        link = f"link{j}"
        o = origins[link]
        lo, hi = model.lower[j - 1], model.upper[j - 1]
        gears = (f' armature="{model.joint_armature[j - 1]:.9g}"'
                 f' damping="{model.joint_viscous[j - 1]:.9g}"'
                 f' frictionloss="{model.joint_coulomb[j - 1]:.9g}" {GEAR_FRICTION}')
        if play is not None and play[j - 1] > 0:  # the motor side on its own, in the parent
            lines += [f'<body name="{ROTORS[j - 1]}" pos="{_v(o - parent_origin)}">',
                      f'<joint name="{ROTORS[j - 1]}" type="hinge" axis="{_v(axes[link])}"{gears}/>',
                      '<inertial pos="0 0 0" mass="1e-6" diaginertia="1e-9 1e-9 1e-9"/>',
                      '</body>']
            gears = ""
        lines.append(f'<body name="{link}" pos="{_v(o - parent_origin)}">')
        lines.append(f'<joint name="{joint}" type="hinge" axis="{_v(axes[link])}" '
                     f'range="{lo:.9g} {hi:.9g}"{gears}/>')
        if link in masses:
            lines.append(_inertial(masses[link]))
        lines += geoms(_prims(design[link]), o, "robot", link)
        parent_origin = o
    # the tool, on link4
    o4 = origins["link4"]
    body = [p for p in _prims(parts["body"]) if not p[5]]
    lines += geoms(body, o4, "robot", "tool")
    ratio = g.rack  # m per rad
    if "finger" in parts:
        finger = _prims(parts["finger"])
        thick = geometry.FINGER[1]
        for side, sign in (("left", 1.0), ("right", -1.0)):
            lines.append(f'<body name="finger_{side}" pos="{_v([0.0, sign * thick / 2, 0.0])}">')
            lines.append(f'<joint name="finger_{side}" type="slide" axis="0 {sign:g} 0" '
                         f'range="{g.closed_opening / 2:.9g} {g.open_opening / 2:.9g}" '
                         f'armature="{g.inertia / ratio**2 / 2:.9g}" damping="0.5"/>')
            lines.append(f'<inertial pos="{_v(0.5 * (np.array(finger[0][1]) + np.array(finger[0][2])) - o4)}" '
                         f'mass="{g.finger_mass:.9g}" diaginertia="1e-7 1e-7 1e-7"/>')
            lines += geoms(finger, o4, "pad", f"finger_{side}")
            lines.append('</body>')
    jaws = [p for p in _prims(parts["body"]) if p[5]]
    for side in ("left", "right"):
        mine = [p for p in jaws if p[5] == f"jaw_{side}"]
        if mine:
            sign = -1.0 if side == "left" else 1.0  # closing direction
            lines.append(f'<body name="jaw_{side}">')
            lines.append(f'<joint name="jaw_{side}" type="slide" axis="0 {sign:g} 0" range="0 {JAW_TRAVEL}" '
                         f'armature="{g.inertia / ratio**2 / 2:.9g}" damping="0.5"/>')
            lines.append(f'<inertial pos="{_v(0.5 * (np.array(mine[0][1]) + np.array(mine[0][2])) - o4)}" '
                         f'mass="{g.finger_mass:.9g}" diaginertia="1e-7 1e-7 1e-7"/>')
            lines += geoms(mine, o4, "pad", f"jaw_{side}")
            lines.append('</body>')
    if "loop" in parts:
        per_servo = float(scene.get("loop_per_servo") or 1.0)
        lines.append(f'<body name="buzzer_loop" pos="{_v(tip - o4)}">')
        lines.append(f'<joint name="buzzer_loop" type="hinge" axis="1 0 0" range="{-math.pi:.9g} {math.pi:.9g}" '
                     f'armature="{g.inertia / per_servo**2:.9g}" damping="0.05"/>')
        lines.append(f'<inertial pos="0 0 0" mass="{g.finger_mass:.9g}" diaginertia="1e-7 1e-7 1e-7"/>')
        lines += geoms(_prims(parts["loop"]), tip, "robot", "buzzer_loop")
        lines.append('</body>')
    lines.append(f'<site name="tip" pos="{_v(tip - o4)}" size="0.002"/>')  # on link4
    if payload is not None and payload[0] > 0:
        mass, at = float(payload[0]), F[f"{tool.name}_tip"][:3, :3] @ np.asarray(payload[1], dtype=float)
        inertia = mass * 0.025**2 / 6.0
        lines += [f'<body name="payload" pos="{_v(tip + at - o4)}">',
                  f'<inertial pos="0 0 0" mass="{mass:.9g}" diaginertia="{_v([inertia] * 3)}"/>',
                  '</body>']
    lines += ['</body>'] * 4
    for obj in scene["objects"]:
        T = np.asarray(obj["pose"], dtype=float)
        lines.append(f'<body name={quoteattr(obj["name"])} pos="{_v(T[:3, 3])}" quat="{_v(quaternion_wxyz(T[:3, :3]))}">')
        lines.append(f'<freejoint name={quoteattr(obj["name"])}/>')
        prims = obj["primitives"]
        per = float(obj["mass"]) / max(len(prims), 1)
        felt = [p for p in prims if len(p) > 5 and p[5] == "felt"]
        rigid = [p for p in prims if p not in felt]
        per = (float(obj["mass"]) - FELT_MASS * bool(felt)) / max(len(rigid), 1)
        out = geoms(rigid, np.zeros(3), "scene", obj["name"], obj.get("mesh"))
        lines += [x.replace("/>", f' mass="{per:.9g}"/>') for x in out]
        if felt:  # the felt tip on its spring, along the object's z (a pen's axis)
            lines.append(f'<body name={quoteattr(obj["name"] + "_felt")}>')
            lines.append(f'<joint name={quoteattr(obj["name"] + "_felt")} type="slide" axis="0 0 1" '
                         f'range="0 {FELT_TRAVEL:g}" stiffness="{FELT_STIFFNESS:g}" damping="{FELT_DAMPING:g}"/>')
            out = geoms(felt, np.zeros(3), "scene", obj["name"] + "_felt")
            lines += [x.replace("/>", f' mass="{FELT_MASS / len(felt):.9g}"/>') for x in out]
            lines.append('</body>')
        lines.append('</body>')
    lines.append('</worldbody>')
    lines += ['<equality>']
    if "finger" in parts:
        lines.append('<joint joint1="finger_right" joint2="finger_left" polycoef="0 1 0 0 0"/>')
    if jaws:
        lines.append('<joint joint1="jaw_right" joint2="jaw_left" polycoef="0 1 0 0 0"/>')
    lines += ['</equality>']
    rotors = [k for k in range(len(JOINTS)) if play is not None and play[k] > 0]
    if rotors:
        lines.append('<tendon>')
        for k in rotors:
            half = play[k] / 2
            lines += [f'<fixed name="play{k + 1}" limited="true" range="{-half:.9g} {half:.9g}" '
                      f'solreflimit="{PLAY_TIMECONST} 1">',
                      f'<joint joint="{JOINTS[k]}" coef="1"/>', f'<joint joint="{ROTORS[k]}" coef="-1"/>',
                      '</fixed>']
        lines.append('</tendon>')
    lines.append('<actuator>')
    for k, joint in enumerate(JOINTS):
        lines.append(f'<motor name="{joint}" joint="{ROTORS[k] if k in rotors else joint}"/>')
    drive = "finger_left" if "finger" in parts else "jaw_left" if jaws else "buzzer_loop" if "loop" in parts else None
    if drive:
        lines.append(f'<motor name="gripper" joint="{drive}"/>')
    lines += ['</actuator>', '</mujoco>']
    lines[assets_end:assets_end] = mesh_assets
    return "\n".join(lines) + "\n"
