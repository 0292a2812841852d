"""A scene: what stands around the arm, in the base frame [m].

* **Obstacles** never move: the table, cube holders, a pen holder, a whiteboard, a wire.
* **Objects** can be picked and placed: cubes and pens. Each stands on (or in) a
  **support** -- a holder -- and knows how the gripper takes it.

A scene is built once and passed to planning (:func:`bob_opt.planning.plan`), which keeps
track of where its objects go; the scene itself does not change. Every collision world a
phase is checked in is made here (:meth:`Scene.world`), from the scene and what the plan
has done to it so far.

>>> scene = Scene(tool="standard")
>>> scene.add_holder("A", x=0.20, y=0.10, cube="cube_A")
>>> scene.add_holder("C", x=0.125, y=0.15)
>>> sorted(scene.objects)
['cube_A']
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import trimesh

from bob_opt.collision import geometry
from bob_opt.collision.world import Attachment, CollisionWorld, Obstacle
from bob_opt.errors import InputError
from bob_opt.model.arm_model import ArmModel, default_model
from bob_opt.scene.library import pose

#: The gripper grips a cube this far short of its centre along the tool axis [m]: the
#: fingertips stay clear of the holder.
CUBE_GRASP_INSET = 0.004
#: The jaws squeeze a cube by this much [m] below its edge (the current limit decides how hard).
CUBE_SQUEEZE = 0.002
#: The pen gripper holds a pen this far [m] below its top: the jaws must clear the top to
#: come down over it.
PEN_GRIP_DEPTH = 0.045


@dataclass(frozen=True)
class Support:
    """Where an object can stand: a holder's seat at (x, y, z) [m], turned ``yaw`` [rad]."""

    name: str
    x: float
    y: float
    z: float
    yaw: float = 0.0


@dataclass(frozen=True)
class SceneObject:
    """An object the gripper can pick.

    Attributes:
        name: Its body name in collision worlds.
        kind: ``"cube"`` or ``"pen"``.
        mesh: In its own frame: a cube about its centre, a pen standing on its tip.
        pose: 4x4 in the base frame (the cube's centre; the pen's tip).
        mass: [kg].
        support: The support it stands on, or None.
        width: Across the jaws [m] (the cube's edge, the pen's diameter).
        above: How far [m] the tip must rise above its grasp point to clear the object.
        seat: Its reference point's height [m] above the seat of the support it stands
            on (a cube's centre: half its edge; a pen's tip: 0).
        inset: The grasp point sits this far short of the reference point along the tool
            axis [m].
        grip_opening: The fingers' target gap when gripping it [m] (0: close fully).
        slides_in_jaws: The jaws slide along it when they take it or leave it (a pen in
            its holder), so the tool may touch it while it stands there.
    """

    name: str
    kind: str
    mesh: trimesh.Trimesh
    pose: np.ndarray
    mass: float
    support: str | None
    width: float
    above: float
    seat: float
    inset: float
    grip_opening: float
    slides_in_jaws: bool


class Scene:
    """Obstacles, supports and objects around the arm, and the tool it works with.

    Args:
        tool: Tool name from the arm model.
        model: The arm model (default: the package's).
        table: Add the 1 m x 1 m table the arm stands on.
    """

    def __init__(self, tool: str = "standard", model: ArmModel | None = None,
                 table: bool = True) -> None:
        self.model = model or default_model()
        self.tool = self.model.tool(tool).name
        self.obstacles: list[Obstacle] = []
        self.supports: dict[str, Support] = {}
        self.objects: dict[str, SceneObject] = {}
        self.buzzer_angle = 0.0  # the buzzer loop's turn at the start [rad]
        #: The buzzer loop's turn per rad of the gripper servo (its gearing), if any.
        self.loop_per_servo: float | None = None
        if table:
            self.add_obstacle("table", geometry.table())

    # ------------------------------------------------------------------ building

    @staticmethod
    def _sizes(what: str, **values) -> None:
        """Each value a finite number (None allowed where the default applies) within a
        sensible range: coordinates [m] within 10 m, sizes and masses > 0 and within
        10 m / 100 kg, angles within 100 rad. InputError names ``what.key``."""
        for key, value in values.items():
            if value is None:
                continue
            kind = ("angle" if key in ("angle", "yaw") else "mass" if key.endswith("mass")
                    else "coordinate" if key in ("x", "y") or key.startswith("center") else "size")
            limit, unit = {"angle": (100.0, "rad"), "mass": (100.0, "kg")}.get(kind, (10.0, "m"))
            try:
                v = float(value)
            except (TypeError, ValueError):
                raise InputError(f"{what}.{key}", f"expected a number [{unit}], got {value!r}") from None
            if not math.isfinite(v):
                raise InputError(f"{what}.{key}", f"must be finite, got {v}")
            if abs(v) > limit:
                raise InputError(f"{what}.{key}", f"{v:.4g} {unit} is beyond any sensible value "
                                                  f"(|x| <= {limit:g} {unit})")
            if kind in ("size", "mass") and v <= 0:
                raise InputError(f"{what}.{key}", f"must be > 0 {unit}, got {v:.4g}")

    def _name(self, name: str) -> str:
        if not isinstance(name, str) or not name:
            raise InputError("name", f"expected a non-empty name, got {name!r}")
        taken = {o.name for o in self.obstacles} | set(self.objects)
        if name in taken:
            raise InputError("name", f"{name!r} is already in the scene")
        return name

    def add_obstacle(self, name: str, mesh, pose_in_base: np.ndarray | None = None) -> Obstacle:
        """A fixed obstacle: a trimesh mesh, placed by a 4x4 pose (identity when None)."""
        obstacle = Obstacle(self._name(name), mesh, np.eye(4) if pose_in_base is None
                            else np.asarray(pose_in_base, dtype=float))
        self.obstacles.append(obstacle)
        return obstacle

    def add_box(self, name: str, size, center, yaw: float = 0.0) -> Obstacle:
        """A box of ``size`` (3,) [m] centred at ``center`` (3,) [m], turned ``yaw`` [rad]."""
        for key, values in (("size", size), ("center", center)):
            if np.ndim(values) != 1 or len(values) != 3:
                raise InputError(f"box {name!r}.{key}", f"expected 3 numbers [m], got {values!r}")
        self._sizes(f"box {name!r}", yaw=yaw, **{f"size[{i}]": v for i, v in enumerate(size)},
                    **{f"center[{i}]": v for i, v in enumerate(center)})
        return self.add_obstacle(name, geometry.box(size), pose(float(center[0]), float(center[1]), float(center[2]), yaw))

    def add_holder(self, name: str, x: float, y: float, angle: float | None = None,
                   height: float = 0.03, width: float = 0.035, cube: str | bool | None = None,
                   cube_edge: float = 0.025, cube_mass: float = 0.01) -> Support:
        """A cube holder on the table at (x, y) [m], its faces turned ``angle`` [rad]
        (default: facing the arm), with a cube on it when ``cube`` names one (True:
        ``cube_<name>``)."""
        self._sizes(f"holder {name!r}", x=x, y=y, angle=angle, height=height, width=width,
                    cube_edge=cube_edge, cube_mass=cube_mass)
        yaw = math.atan2(y, x) if angle is None else float(angle)
        self.add_obstacle(name, geometry.cube_holder(width, height), pose(x, y, 0.0, yaw))
        support = Support(name, float(x), float(y), float(height), yaw)
        self.supports[name] = support
        if cube:
            self.add_cube(f"cube_{name}" if cube is True else cube, on=name, edge=cube_edge,
                          mass=cube_mass)
        return support

    def add_cube(self, name: str, on: str, edge: float = 0.025, mass: float = 0.01) -> SceneObject:
        """A cube of ``edge`` [m] standing on the support ``on``."""
        self._sizes(f"cube {name!r}", edge=edge, mass=mass)
        s = self._support(on, "on")
        cube = SceneObject(self._name(name), "cube", geometry.cube(edge),
                           pose(s.x, s.y, s.z + edge / 2, s.yaw), float(mass), on, float(edge),
                           edge / 2, edge / 2, CUBE_GRASP_INSET, max(edge - CUBE_SQUEEZE, 0.0),
                           False)
        self.objects[name] = cube
        return cube

    def add_pen_holder(self, name: str, x: float, y: float, height: float = 0.04,
                       floor: float = 0.003) -> Support:
        """A pen holder (a cup) on the table at (x, y) [m]; a pen stands on its floor."""
        self._sizes(f"pen holder {name!r}", x=x, y=y, height=height, floor=floor)
        self.add_obstacle(name, geometry.pen_holder(height=height), pose(x, y, 0.0))
        support = Support(name, float(x), float(y), float(floor))
        self.supports[name] = support
        return support

    def add_pen(self, name: str, on: str, length: float = geometry.PEN_LENGTH,
                radius: float = geometry.PEN_RADIUS, mass: float = 0.01) -> SceneObject:
        """A pen standing tip down in the pen holder ``on`` (the pen tool holds it)."""
        self._sizes(f"pen {name!r}", length=length, radius=radius, mass=mass)
        s = self._support(on, "on")
        pen = SceneObject(self._name(name), "pen", geometry.pen(length, radius),
                          pose(s.x, s.y, s.z), float(mass), on, 2 * float(radius),
                          length - PEN_GRIP_DEPTH, 0.0, 0.0, 0.0, True)
        self.objects[name] = pen
        return pen

    def add_whiteboard(self, name: str, x: float, y: float, width: float, depth: float,
                       thickness: float = 0.005) -> Obstacle:
        """A whiteboard lying on the table, centred at (x, y) [m]; its surface is at z =
        ``thickness``."""
        self._sizes(f"whiteboard {name!r}", x=x, y=y, width=width, depth=depth, thickness=thickness)
        return self.add_obstacle(name, geometry.whiteboard(width, depth, thickness), pose(x, y, 0.0))

    def add_wire(self, name: str, points, radius: float = 0.0015) -> Obstacle:
        """A wire along the polyline ``points`` (k, 3) [m], a tube of ``radius``."""
        return self.add_obstacle(name, geometry.tube(np.asarray(points, dtype=float), radius))

    def _support(self, name: str, key: str) -> Support:
        if name not in self.supports:
            raise InputError(key, f"unknown support {name!r}; supports: "
                             f"{', '.join(self.supports) or 'none'}")
        return self.supports[name]

    # ------------------------------------------------------------------ the physics

    def spec(self, poses: dict[str, np.ndarray] | None = None) -> dict:
        """The scene as plain data for the emulated arm's physics: each obstacle's and
        object's pose (4x4) and primitives (a mesh with none: its vertices and faces),
        the objects' masses (``poses`` may move objects from where they stand)."""
        def body(name, mesh, pose_in_base):
            out = {"name": name, "pose": np.asarray(pose_in_base, dtype=float).tolist(),
                   "primitives": [[p.kind, list(p.a), list(p.b), p.radius, p.minor, p.tag]
                                  for p in geometry.primitives(mesh)]}
            if not out["primitives"]:
                out["mesh"] = {"vertices": np.asarray(mesh.vertices).tolist(),
                               "faces": np.asarray(mesh.faces).tolist()}
            return out

        poses = poses or {}
        objects = []
        for name, obj in self.objects.items():
            entry = body(name, obj.mesh, poses.get(name, obj.pose))
            entry.update(kind=obj.kind, mass=obj.mass)
            objects.append(entry)
        return {"tool": self.tool, "obstacles": [body(o.name, o.mesh, o.pose) for o in self.obstacles],
                "objects": objects, "loop_per_servo": self.loop_per_servo}

    # ------------------------------------------------------------------ worlds

    def world(self, poses: dict[str, np.ndarray] | None = None, held: str | None = None,
              tip_to_held: np.ndarray | None = None, allowed=(), opening: float | None = None,
              buzzer_angle: float | None = None) -> CollisionWorld:
        """The collision world with the objects at ``poses`` (default: where they stand),
        ``held`` attached to the tip at ``tip_to_held``, the pairs in ``allowed`` free to
        touch, the fingers ``opening`` apart (default: fully open)."""
        poses = poses or {}
        obstacles = list(self.obstacles)
        for name, obj in self.objects.items():
            if name != held:
                obstacles.append(Obstacle(name, obj.mesh, poses.get(name, obj.pose)))
        attached = None
        if held is not None:
            obj = self.objects[held]
            attached = Attachment(held, obj.mesh, np.eye(4) if tip_to_held is None else tip_to_held)
        return CollisionWorld(self.model, self.tool, obstacles, allowed=allowed, opening=opening,
                              buzzer_angle=self.buzzer_angle if buzzer_angle is None else buzzer_angle,
                              attached=attached)


@dataclass
class SceneState:
    """What a plan has done to its scene so far: where each object is, which is held."""

    poses: dict[str, np.ndarray] = field(default_factory=dict)
    support_of: dict[str, str | None] = field(default_factory=dict)
    held: str | None = None
    tip_to_held: np.ndarray | None = None

    @classmethod
    def of(cls, scene: Scene) -> "SceneState":
        return cls({n: o.pose.copy() for n, o in scene.objects.items()},
                   {n: o.support for n, o in scene.objects.items()})
