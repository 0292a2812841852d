"""The project's own collision geometry, generated from dimensions.

Everything is built from trimesh primitives (boxes, cylinders, spheres, a torus) joined
by boolean union (manifold3d, trimesh's boolean engine), so every mesh is one watertight
solid. All lengths in [m].

Robot links are designed in the base frame at q = 0, where the layout is simplest
(x forward, z up), and then moved into the frame of the link that carries them with the
model's own FK at q = 0 -- so the meshes follow the model data and stay consistent with
FK by construction. Tools are carried by joint 4's frame (``link4``); their fingers and
the buzzer loop are separate bodies so that the opening and the loop angle are set at
run time. Props are built in their own frames (documented per function).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, NamedTuple

import numpy as np
import trimesh

from bob_opt.collision.dimensions import (  # noqa: F401 (re-exported)
    XM430,
    XM430_AXIS_FROM_END,
    PLATE,
    FINGER,
    FINGER_OVERHANG,
    PEN_RADIUS,
    PEN_LENGTH,
    PEN_PLAY,
    LOOP_RADIUS,
    LOOP_WIRE,
    CYLINDER_SECTIONS,
)
from bob_opt.errors import InputError
from bob_opt.kinematics.forward import frames
from bob_opt.kinematics.planar import planar_arm
from bob_opt.model.arm_model import ArmModel, Tool


class Primitive(NamedTuple):
    """One convex piece of a generated mesh, in the mesh's own frame [m]: the meshes are
    exactly the union of their primitives, so a physics engine can collide those instead
    (:mod:`bob_opt.physics.mjcf`).

    ``kind``: ``"box"`` (``a``, ``b`` its low and high corners), ``"cylinder"`` (``a``,
    ``b`` the centres of its ends, ``radius``), ``"sphere"`` (``a`` its centre,
    ``radius``) or ``"torus"`` (``a`` its centre, ``b`` its axis, ``radius`` the ring's,
    ``minor`` the tube's). ``tag`` names a part that moves on its own (a jaw) or is soft
    (a pen's felt tip).
    """

    kind: str
    a: tuple
    b: tuple = ()
    radius: float = 0.0
    minor: float = 0.0
    tag: str = ""


def primitives(mesh: trimesh.Trimesh) -> list[Primitive]:
    """The primitives a generated mesh was built from (empty for a mesh loaded from disk)."""
    return list(mesh.metadata.get("primitives", []))


def _tagged(mesh: trimesh.Trimesh, tag: str) -> trimesh.Trimesh:
    mesh.metadata["primitives"] = [p._replace(tag=tag) for p in primitives(mesh)]
    return mesh


def box(size) -> trimesh.Trimesh:
    """A box of ``size`` (3,) [m] centred on its origin."""
    size = np.asarray(size, float)
    return box_between(-size / 2, size / 2)


def box_between(lo, hi) -> trimesh.Trimesh:
    """An axis-aligned box from corner ``lo`` to corner ``hi`` [m] (3,), tagged as a box."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    mesh = trimesh.creation.box(extents=hi - lo,
                                transform=trimesh.transformations.translation_matrix((lo + hi) / 2))
    mesh.metadata = {"primitives": [Primitive("box", tuple(lo), tuple(hi))]}
    return mesh


def _cylinder(p0, p1, radius: float, sections: int = CYLINDER_SECTIONS) -> trimesh.Trimesh:
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    mesh = trimesh.creation.cylinder(radius=radius, segment=np.stack([p0, p1]), sections=sections)
    mesh.metadata = {"primitives": [Primitive("cylinder", tuple(p0), tuple(p1), float(radius))]}
    return mesh


def _join(*parts: trimesh.Trimesh) -> trimesh.Trimesh:
    """The boolean union of closed parts (manifold3d): one watertight mesh, which keeps
    the parts' primitives."""
    kept = [p for part in parts for p in primitives(part)]
    if len(parts) == 1:
        mesh = parts[0]
    else:
        mesh = trimesh.boolean.union(list(parts), engine="manifold")
    mesh.metadata = {"primitives": kept}
    return mesh


def _moved(mesh: trimesh.Trimesh, T: np.ndarray) -> trimesh.Trimesh:
    out = mesh.copy()
    out.apply_transform(T)
    return out


def positive(value: float, field: str) -> float:
    """``value`` checked > 0 and finite; a degenerate prop names its field."""
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise InputError(field, f"must be a positive size in metres, got {value!r}")
    return float(value)


# --------------------------------------------------------------------------- robot


@dataclass(frozen=True)
class BodySpec:
    """A rigid body of the robot: its mesh, expressed in the frame ``frame``."""

    name: str
    frame: str
    mesh: trimesh.Trimesh


def _servo(axis_xyz, axis_dir: str, body_dir: str) -> trimesh.Trimesh:
    """An XM430 body whose horn axis passes through ``axis_xyz`` along ``axis_dir``
    (``"x"``, ``"y"`` or ``"z"``), its height running from the axis towards ``body_dir``
    (e.g. ``"-z"``), the axis 12 mm from that end of the body."""
    w, h, d = XM430
    c = np.asarray(axis_xyz, float)
    half = np.full(3, w / 2)
    half["xyz".index(axis_dir)] = d / 2
    lo, hi = c - half, c + half
    k, sign = "xyz".index(body_dir[1]), (1.0 if body_dir[0] == "+" else -1.0)
    near, far = c[k] - sign * XM430_AXIS_FROM_END, c[k] + sign * (h - XM430_AXIS_FROM_END)
    lo[k], hi[k] = min(near, far), max(near, far)
    return box_between(lo, hi)


def robot_design(model: ArmModel) -> list[tuple[str, str, trimesh.Trimesh]]:
    """(name, frame, mesh in the base frame at q = 0) for the base and the four links."""
    arm = planar_arm(model)
    zs = arm.shoulder_height
    z1 = float(frames(np.zeros(model.n_joints), model.tool_names[0], model)["link1"][2, 3])
    shoulder = np.array([0.0, 0.0, zs])
    elbow = shoulder + [arm.L2, 0.0, arm.L1]
    wrist = elbow + [arm.L3, 0.0, 0.0]
    w, h, d = XM430
    s = d / 2  # half depth of a servo along its axis: the brackets sit just outside it

    base = _join(
        box_between([-0.045, -0.04, 0.0], [0.035, 0.04, PLATE]),
        box_between([-h + XM430_AXIS_FROM_END, -w / 2, PLATE], [XM430_AXIS_FROM_END, w / 2, z1 - 0.001]),
    )
    link1 = _join(
        box_between([-0.012, -0.012, z1], [0.012, 0.012, zs - h + XM430_AXIS_FROM_END + 0.012]),
        _servo(shoulder, "y", "-z"),
    )
    link2 = _join(
        box_between([-0.010, s, zs - 0.012], [arm.L2 + 0.010, s + PLATE, elbow[2] - 0.020]),
        box_between([-0.010, -s - PLATE, zs - 0.012], [arm.L2 + 0.010, -s, elbow[2] - 0.020]),
        _servo(elbow, "y", "-z"),
    )
    link3 = _join(
        box_between([elbow[0] - 0.012, s, elbow[2] - 0.010], [wrist[0] - h + 0.013, s + PLATE, elbow[2] + 0.010]),
        box_between([elbow[0] - 0.012, -s - PLATE, elbow[2] - 0.010], [wrist[0] - h + 0.013, -s, elbow[2] + 0.010]),
        _servo(wrist, "y", "-x"),
    )
    link4 = _join(
        box_between([wrist[0] - 0.010, s, wrist[2] - 0.012], [wrist[0] + 0.022, s + PLATE, wrist[2] + 0.012]),
        box_between([wrist[0] - 0.010, -s - PLATE, wrist[2] - 0.012], [wrist[0] + 0.022, -s, wrist[2] + 0.012]),
    )
    return [("base", "base", base), ("link1", "link1", link1), ("link2", "link2", link2),
            ("link3", "link3", link3), ("link4", "link4", link4)]


def tool_design(model: ArmModel, tool: Tool) -> dict[str, trimesh.Trimesh]:
    """Tool parts in the base frame at q = 0, fingers closed onto the tool axis plane.

    Returns ``{"body": ..., "finger": ...}`` for grippers (one finger, centred on y = 0,
    to be offset by +-(opening + thickness) / 2 along y), ``{"body", "loop"}`` for the
    buzzer (the loop in the x-z plane, to be turned about the tool axis), and
    ``{"body"}`` for the pen gripper (its jaws are part of the body).
    """
    arm = planar_arm(model)
    wrist = np.array([arm.L2 + arm.L3, 0.0, arm.shoulder_height + arm.L1])
    tip = wrist + [tool.L4, 0.0, -tool.L5]
    w, h, d = XM430
    # The gripper servo (ID 15) along the tool axis, horn towards the tip.
    servo_lo = wrist[0] + 0.024
    servo = box_between([servo_lo, -w / 2, wrist[2] - d / 2], [servo_lo + h, w / 2, wrist[2] + d / 2])
    palm_x = servo_lo + h
    parts: dict[str, trimesh.Trimesh] = {}
    if tool.name == "buzzer":
        rod_end = tip[0] - LOOP_RADIUS
        parts["body"] = _join(servo, _cylinder([palm_x, 0, tip[2]], [rod_end + 0.001, 0, tip[2]], 0.003))
        # At loop angle 0 the ring stands in the vertical plane of the tool axis (its
        # normal horizontal, across the arm); the gripper servo turns it about the axis.
        ring = trimesh.creation.torus(LOOP_RADIUS, LOOP_WIRE, 32, 12)
        ring.apply_transform(trimesh.transformations.rotation_matrix(math.pi / 2, [1, 0, 0]))
        ring.apply_translation(tip)
        ring.metadata = {"primitives": [Primitive("torus", tuple(tip), (0.0, 1.0, 0.0), LOOP_RADIUS,
                                                  LOOP_WIRE)]}
        parts["loop"] = ring
        return parts
    if tool.name == "pen" or tool.L5 > 0.04:
        # A vertical pen held in two jaws; the pen's tip is the tool tip.
        jaw_z = (tip[2] + 0.045, tip[2] + 0.075)
        gap = PEN_RADIUS + PEN_PLAY
        parts["body"] = _join(
            servo,
            box_between([palm_x, -0.025, wrist[2] - 0.012], [palm_x + 0.006, 0.025, wrist[2] + 0.012]),
            box_between([palm_x, -0.025, jaw_z[0]], [palm_x + 0.006, 0.025, wrist[2] - 0.012]),
            _tagged(box_between([palm_x + 0.006, gap, jaw_z[0]],
                         [tip[0] + PEN_RADIUS + 0.004, gap + 0.006, jaw_z[1]]), "jaw_left"),
            _tagged(box_between([palm_x + 0.006, -gap - 0.006, jaw_z[0]],
                         [tip[0] + PEN_RADIUS + 0.004, -gap, jaw_z[1]]), "jaw_right"),
        )
        return parts
    # Grippers: a palm plate, fingers from the palm to 12 mm past the tip.
    length, thick, height = FINGER
    finger_hi = tip[0] + FINGER_OVERHANG
    palm_end = palm_x + 0.006
    length = min(length, finger_hi - palm_end)  # a short tool gets shorter fingers
    if length < 0.025:
        raise InputError(f"tools.{tool.name}.L4", "too short for the gripper servo and fingers")
    finger_lo = finger_hi - length
    palm = box_between([palm_x, -0.030, min(tip[2], wrist[2]) - 0.012],
                [palm_end, 0.030, max(tip[2], wrist[2]) + 0.012])
    parts["body"] = _join(servo, palm)
    parts["finger"] = box_between([finger_lo, -thick / 2, tip[2] - height / 2],
                           [finger_hi, thick / 2, tip[2] + height / 2])
    return parts


def to_frame(model: ArmModel, tool: str | Tool, frame: str, mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """A mesh designed in the base frame at q = 0, expressed in ``frame``."""
    T = frames(np.zeros(model.n_joints), tool, model)[frame]
    return _moved(mesh, np.linalg.inv(T))


# --------------------------------------------------------------------------- props


def cube(edge: float = 0.025) -> trimesh.Trimesh:
    """A wooden cube, origin at its centre."""
    e = positive(edge, "cube.edge")
    return box_between([-e / 2] * 3, [e / 2] * 3)


def cube_holder(width: float = 0.035, height: float = 0.03) -> trimesh.Trimesh:
    """A cube holder: a square stand, origin at the centre of its foot (top at z = height)."""
    wd, ht = positive(width, "holder.width"), positive(height, "holder.height")
    return box_between([-wd / 2, -wd / 2, 0.0], [wd / 2, wd / 2, ht])


def pen(length: float = PEN_LENGTH, radius: float = PEN_RADIUS) -> trimesh.Trimesh:
    """A pen, origin at its tip, body along +z; the tip (tagged ``felt``) is soft in the
    physics."""
    ln, r = positive(length, "pen.length"), positive(radius, "pen.radius")
    return _join(_cylinder([0, 0, 0.003], [0, 0, ln], r),
                 _tagged(_cylinder([0, 0, 0.0], [0, 0, 0.0035], r / 3), "felt"))


def pen_holder(inner: float = 0.016, height: float = 0.05, wall: float = 0.003) -> trimesh.Trimesh:
    """A square cup that holds the pen upright, origin at the centre of its bottom."""
    a = positive(inner, "pen_holder.inner") / 2
    ht, t = positive(height, "pen_holder.height"), positive(wall, "pen_holder.wall")
    return _join(
        box_between([-a - t, -a - t, 0.0], [a + t, a + t, t]),
        box_between([-a - t, -a - t, t], [-a, a + t, ht]),
        box_between([a, -a - t, t], [a + t, a + t, ht]),
        box_between([-a, -a - t, t], [a, -a, ht]),
        box_between([-a, a, t], [a, a + t, ht]),
    )


def whiteboard(width: float = 0.20, depth: float = 0.30, thickness: float = 0.005) -> trimesh.Trimesh:
    """A whiteboard lying flat, origin at the centre of its underside (surface at z =
    thickness); width along x, depth along y."""
    wd, dp = positive(width, "whiteboard.width"), positive(depth, "whiteboard.depth")
    th = positive(thickness, "whiteboard.thickness")
    return box_between([-wd / 2, -dp / 2, 0.0], [wd / 2, dp / 2, th])


def table(size_x: float = 1.0, size_y: float = 1.0, thickness: float = 0.02) -> trimesh.Trimesh:
    """The table, origin at the centre of its top surface (z = 0 is the table top)."""
    sx, sy = positive(size_x, "table.size_x"), positive(size_y, "table.size_y")
    th = positive(thickness, "table.thickness")
    return box_between([-sx / 2, -sy / 2, -th], [sx / 2, sy / 2, 0.0])


def tube(points, radius: float = 0.0015, sections: int = 12) -> trimesh.Trimesh:
    """A tube of ``radius`` swept along a 3-D polyline: a cylinder per segment and a
    sphere at every bend (each part closed). Points in the tube's frame [m]."""
    r = positive(radius, "wire.radius")
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 2:
        raise InputError("wire.bends", f"needs at least 2 points, got shape {pts.shape}")
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    if np.any(seg <= 0):
        raise InputError("wire.bends", f"bend {int(np.argmin(seg)) + 1} repeats the one before it")
    parts = [_cylinder(a, b, r, sections) for a, b in zip(pts[:-1], pts[1:])]
    for p in pts[1:-1]:
        ball = trimesh.creation.icosphere(subdivisions=1, radius=r)
        ball.apply_translation(p)
        ball.metadata = {"primitives": [Primitive("sphere", tuple(p), (), r)]}
        parts.append(ball)
    return _join(*parts)


def buzz_wire(bends_2d=((0.0, 0.0), (0.04, 0.03), (0.08, 0.0), (0.12, 0.03)),
              radius: float = 0.0015) -> trimesh.Trimesh:
    """The buzz wire: a tube through 2-D bends (u, v) in the wire's vertical plane
    (u along the plane's x axis, v up), in the plane's own frame (the plane is x-z)."""
    b = np.asarray(bends_2d, dtype=float)
    if b.ndim != 2 or b.shape[1] != 2:
        raise InputError("wire.bends", f"expected (u, v) pairs, got shape {b.shape}")
    return tube(np.column_stack([b[:, 0], np.zeros(len(b)), b[:, 1]]), radius)


#: The default props written into meshes/props/.
DEFAULT_PROPS: dict[str, Callable[[], trimesh.Trimesh]] = {
    "cube": cube,
    "cube_holder": cube_holder,
    "pen": pen,
    "pen_holder": pen_holder,
    "whiteboard": whiteboard,
    "table": table,
    "buzz_wire": buzz_wire,
}
