"""The FCL collision world: robot links, tool, held object and scene obstacles.

Every body is an FCL BVH model of its mesh. Per query the robot's frames come from one
batched FK evaluation, then a vectorised axis-aligned-box test over all checked pairs
picks the few pairs that can touch, and only those go to FCL's narrow phase
(``fcl.collide`` / ``fcl.distance``). That keeps both the Python overhead and the FCL
calls per query small, and gives full control over which pairs are checked.

Checked pairs: every robot body (links, tool, fingers, held object) against every
obstacle, and robot bodies against each other, minus the allowed contacts: adjacent
links, the tool's parts among themselves and with joint 4, the base on the table, the
fingers and tool on the held object, plus any pairs the caller adds (the pen tip on the
whiteboard while drawing, a cube on its holder while it is picked, ...).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from itertools import combinations
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np
import trimesh

from bob_opt._validate import finite_array
from bob_opt.collision import geometry
from bob_opt.collision.meshes import MESH_DIR, generate, load_mesh
from bob_opt.errors import InputError
from bob_opt.kinematics.forward import FrameEvaluator, frames
from bob_opt.model.arm_model import ArmModel, Tool, default_model

log = logging.getLogger(__name__)

ROBOT_LINKS = ("base", "link1", "link2", "link3", "link4")


@dataclass(frozen=True)
class Obstacle:
    """A scene object: ``mesh`` in its own frame, placed at ``pose`` (4x4) in the base frame."""

    name: str
    mesh: trimesh.Trimesh
    pose: np.ndarray = field(default_factory=lambda: np.eye(4))


@dataclass(frozen=True)
class Attachment:
    """An object held by the tool: ``mesh`` at ``tip_to_object`` (4x4) from the tip frame."""

    name: str
    mesh: trimesh.Trimesh
    tip_to_object: np.ndarray = field(default_factory=lambda: np.eye(4))


@dataclass(frozen=True)
class CollisionResult:
    """Whether a configuration collides, and every colliding pair by name."""

    colliding: bool
    pairs: tuple[tuple[str, str], ...]


@dataclass(frozen=True)
class Clearance:
    """The minimum distance [m] over all checked pairs (<= 0 in contact), the pair, and
    the witness points on each body in the base frame [m]."""

    distance: float
    pair: tuple[str, str]
    points: tuple[np.ndarray, np.ndarray]


def _bvh(mesh: trimesh.Trimesh):
    import fcl

    model = fcl.BVHModel()
    model.beginModel(len(mesh.vertices), len(mesh.faces))
    model.addSubModel(np.asarray(mesh.vertices, dtype=float), np.asarray(mesh.faces, dtype=np.int32))
    model.endModel()
    return model


def box_corners(mesh: trimesh.Trimesh) -> np.ndarray:
    """The 8 corners of a mesh's axis-aligned bounding box, homogeneous, shape (8, 4)."""
    lo, hi = mesh.bounds
    return np.array([[x, y, z, 1.0] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                     for z in (lo[2], hi[2])])


class _Body:
    __slots__ = ("name", "frame", "offset", "obj", "corners")

    def __init__(self, name: str, frame: int, offset: np.ndarray, mesh: trimesh.Trimesh) -> None:
        import fcl

        self.name = name
        self.frame = frame
        self.offset = offset
        self.obj = fcl.CollisionObject(_bvh(mesh), fcl.Transform())
        self.corners = box_corners(mesh)


def _pair(a: str, b: str) -> frozenset:
    return frozenset((a, b))


class CollisionWorld:
    """Robot + tool (+ held object) against a scene, with named results.

    Args:
        model: Arm model; the package default when None.
        tool: Tool name or Tool.
        obstacles: Scene objects.
        allowed: Extra pairs of body names allowed to touch.
        opening: Gap between the finger pads [m] (grippers); fully open when None.
        buzzer_angle: Turn of the buzzer loop about the tool axis [rad].
        attached: A held object, moving with the tool tip.
        mesh_dir: Where the robot and tool STL files are (``meshes/``); when the folder
            does not exist (an installed package without the source tree) the meshes are
            generated in memory.
    """

    def __init__(
        self,
        model: ArmModel | None = None,
        tool: str | Tool = "standard",
        obstacles: Sequence[Obstacle] = (),
        allowed: Iterable[tuple[str, str]] = (),
        opening: float | None = None,
        buzzer_angle: float = 0.0,
        attached: Attachment | None = None,
        mesh_dir: str | Path | None = MESH_DIR,
    ) -> None:
        import fcl

        self._fcl = fcl
        self.model = model = model or default_model()
        self.tool = tool = model.tool(tool)
        tip_frame = f"{tool.name}_tip"
        self._frame_names = ROBOT_LINKS + (tip_frame,)
        self._frames = FrameEvaluator(model.chain_with_tool(tool), self._frame_names)
        home = frames(np.zeros(model.n_joints), tool, model)
        link4_home = home["link4"]

        meshes = self._robot_meshes(mesh_dir)
        bodies: list[_Body] = []
        for k, name in enumerate(ROBOT_LINKS):
            bodies.append(_Body(name, k, np.eye(4), meshes[f"robot/{name}.stl"]))
        link4 = ROBOT_LINKS.index("link4")
        bodies.append(_Body("tool", link4, np.eye(4), meshes[f"tools/{tool.name}.stl"]))
        allowed_pairs = {_pair(a, b) for a, b in zip(ROBOT_LINKS[:-1], ROBOT_LINKS[1:])}
        allowed_pairs |= {_pair("link4", "tool"), _pair("link3", "tool")}
        tool_parts = ["tool"]
        finger_key = f"tools/{tool.name}_finger.stl"
        if finger_key in meshes:
            if opening is None:
                opening = model.gripper.open_opening
            if not np.isfinite(opening) or opening < 0:
                raise InputError("opening", f"must be >= 0 m, got {opening}")
            half = opening / 2 + geometry.FINGER[1] / 2
            side = np.linalg.inv(link4_home)[:3, :3] @ np.array([0.0, 1.0, 0.0])
            for label, sign in (("finger_left", 1.0), ("finger_right", -1.0)):
                offset = np.eye(4)
                offset[:3, 3] = sign * half * side
                bodies.append(_Body(label, link4, offset, meshes[finger_key]))
                tool_parts.append(label)
        loop_key = f"tools/{tool.name}_loop.stl"
        self._loop_index = None
        if loop_key in meshes:
            self._loop_tip = (np.linalg.inv(link4_home) @ home[tip_frame])[:3, 3]
            turn = self._loop_offset(np.asarray(buzzer_angle, dtype=float))
            self._loop_index = len(bodies)
            bodies.append(_Body("buzzer_loop", link4, turn, meshes[loop_key]))
            tool_parts.append("buzzer_loop")
        for a, b in combinations(tool_parts + ["link4"], 2):
            allowed_pairs.add(_pair(a, b))
        self.attached = attached
        if attached is not None:
            if attached.name in {b.name for b in bodies}:
                raise InputError("attached", f"name {attached.name!r} is taken by a robot body")
            tip = len(self._frame_names) - 1
            offset = finite_array(attached.tip_to_object, "attached.tip_to_object")
            bodies.append(_Body(attached.name, tip, offset, attached.mesh))
            for part in tool_parts:
                allowed_pairs.add(_pair(part, attached.name))
        self._robot = bodies
        self._robot_names = [b.name for b in bodies]

        names = set(self._robot_names)
        self.obstacles = tuple(obstacles)
        self._obstacles = []
        for obs in obstacles:
            if obs.name in names:
                raise InputError("obstacles", f"two bodies are named {obs.name!r}")
            names.add(obs.name)
            pose = finite_array(obs.pose, f"{obs.name}.pose")
            o = fcl.CollisionObject(_bvh(obs.mesh), fcl.Transform(pose[:3, :3], pose[:3, 3]))
            corners = box_corners(obs.mesh) @ pose.T
            self._obstacles.append((obs.name, o, corners[:, :3].min(0), corners[:, :3].max(0)))
        if "table" in names:
            allowed_pairs.add(_pair("base", "table"))
        for a, b in allowed:
            for n in (a, b):
                if n not in names:
                    raise InputError("allowed", f"unknown body {n!r}; bodies: {', '.join(sorted(names))}")
            allowed_pairs.add(_pair(a, b))
        self.allowed = frozenset(allowed_pairs)

        # The pairs to check: (robot index, obstacle index) and (robot i, robot j).
        nr = len(bodies)
        self._rs_pairs = np.array([(i, j) for i in range(nr) for j in range(len(self._obstacles))
                                   if _pair(bodies[i].name, self._obstacles[j][0]) not in self.allowed],
                                  dtype=int).reshape(-1, 2)
        self._rr_pairs = np.array([(i, j) for i, j in combinations(range(nr), 2)
                                   if _pair(bodies[i].name, bodies[j].name) not in self.allowed],
                                  dtype=int).reshape(-1, 2)
        self._rs_mask = np.zeros((nr, len(self._obstacles)), dtype=bool)
        self._rs_mask[tuple(self._rs_pairs.T)] = True
        self._rr_mask = np.zeros((nr, nr), dtype=bool)
        self._rr_mask[tuple(self._rr_pairs.T)] = True
        self._corners = np.stack([b.corners for b in bodies])  # (nr, 8, 4), local
        self._frame_of = np.array([b.frame for b in bodies])
        self._offsets = np.stack([b.offset for b in bodies])
        if self._obstacles:
            self._obs_lo = np.stack([o[2] for o in self._obstacles])
            self._obs_hi = np.stack([o[3] for o in self._obstacles])
        else:
            self._obs_lo = self._obs_hi = np.zeros((0, 3))
        self._creq = fcl.CollisionRequest()
        self._dreq = fcl.DistanceRequest(enable_nearest_points=True)

    # ------------------------------------------------------------------ set-up helpers

    def _robot_meshes(self, mesh_dir) -> dict[str, trimesh.Trimesh]:
        needed = [f"robot/{n}.stl" for n in ROBOT_LINKS] + [
            f"tools/{self.tool.name}{s}.stl" for s in ("", "_finger", "_loop")]
        if mesh_dir is not None and Path(mesh_dir).is_dir():
            out = {}
            for rel in needed:
                path = Path(mesh_dir) / rel
                if rel.endswith(("_finger.stl", "_loop.stl")) and not path.exists():
                    continue
                out[rel] = load_mesh(path)
            return out
        log.info("mesh folder %s not found: generating the robot meshes in memory", mesh_dir)
        return {k: v for k, v in generate(self.model).items() if k in needed}

    @property
    def body_names(self) -> list[str]:
        """Robot bodies, then obstacles."""
        return self._robot_names + [o[0] for o in self._obstacles]

    # ------------------------------------------------------------------ per configuration

    @property
    def n_dof(self) -> int:
        """Coordinates of a configuration: the joints, plus the buzzer loop's angle [rad]
        when the tool has one (its turn about the tool axis, driven by the gripper servo)."""
        return self.model.n_joints + (1 if self._loop_index is not None else 0)

    def _loop_offset(self, angle: np.ndarray) -> np.ndarray:
        """Loop body offset(s) in the link4 frame: a turn ``angle`` about the tool axis
        (link4's x axis) through the tip, shape angle.shape + (4, 4)."""
        c, s = np.cos(angle), np.sin(angle)
        T = np.zeros(np.shape(angle) + (4, 4))
        T[..., 0, 0] = 1.0
        T[..., 1, 1], T[..., 1, 2], T[..., 2, 1], T[..., 2, 2] = c, -s, s, c
        T[..., 3, 3] = 1.0
        tip = self._loop_tip
        # T(tip) R T(-tip): translation = tip - R tip
        T[..., :3, 3] = tip - np.einsum("...ij,j->...i", T[..., :3, :3], tip)
        return T

    def body_transforms(self, q) -> np.ndarray:
        """World transforms of the robot bodies, shape (..., n_bodies, 4, 4).

        ``q`` has the joints (..., 4), and optionally the buzzer loop angle as a fifth
        coordinate; without it the loop keeps the world's ``buzzer_angle``."""
        q = np.asarray(q, dtype=float)
        n = self.model.n_joints
        F = self._frames(q[..., :n])
        offsets = self._offsets
        if q.shape[-1] > n and self._loop_index is not None:
            offsets = np.broadcast_to(offsets, q.shape[:-1] + offsets.shape).copy()
            offsets[..., self._loop_index, :, :] = self._loop_offset(q[..., n])
        return F[..., self._frame_of, :, :] @ offsets

    def _boxes(self, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World AABBs of the robot bodies: lo, hi, each (..., nr, 3) for T (..., nr, 4, 4)."""
        pts = self._corners @ np.swapaxes(T[..., :3, :], -1, -2)  # (..., nr, 8, 3)
        return pts.min(axis=-2), pts.max(axis=-2)

    def _overlapping(self, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The checked pairs whose bounding boxes overlap: (robot, obstacle), (robot, robot)."""
        lo, hi = self._boxes(T)
        lo_r, hi_r = lo[:, None, :], hi[:, None, :]
        hit_rs = ((self._obs_lo[None] <= hi_r) & (lo_r <= self._obs_hi[None])).all(axis=2)
        hit_rr = ((lo[None] <= hi_r) & (lo_r <= hi[None])).all(axis=2)
        return (np.argwhere(hit_rs & self._rs_mask), np.argwhere(hit_rr & self._rr_mask))

    def _box_gaps(self, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Lower bounds [m] on the distance of every checked pair, from their boxes:
        (..., n_rs) robot-obstacle and (..., n_rr) robot-robot, for T (..., nr, 4, 4)."""
        lo, hi = self._boxes(T)
        rs, rr = self._rs_pairs, self._rr_pairs
        gap_rs = np.maximum(np.maximum(self._obs_lo[rs[:, 1]] - hi[..., rs[:, 0], :],
                                       lo[..., rs[:, 0], :] - self._obs_hi[rs[:, 1]]), 0.0)
        gap_rr = np.maximum(np.maximum(lo[..., rr[:, 1], :] - hi[..., rr[:, 0], :],
                                       lo[..., rr[:, 0], :] - hi[..., rr[:, 1], :]), 0.0)
        return np.sqrt((gap_rs**2).sum(axis=-1)), np.sqrt((gap_rr**2).sum(axis=-1))

    def _place(self, T: np.ndarray, which: Iterable[int]) -> None:
        Transform = self._fcl.Transform
        for i in which:
            self._robot[i].obj.setTransform(Transform(T[i, :3, :3], T[i, :3, 3]))

    def in_collision(self, q) -> CollisionResult:
        """Whether ``q`` [rad] (4,) collides, naming every colliding pair."""
        q = self._config(q, "q")
        if q.ndim != 1:
            raise InputError("q", f"expected shape (4,), use in_collision_batch for {q.shape}")
        return self._collide(self.body_transforms(q))

    def _collide(self, T: np.ndarray) -> CollisionResult:
        fcl = self._fcl
        rs, rr = self._overlapping(T)
        if len(rs) == 0 and len(rr) == 0:
            return CollisionResult(False, ())
        self._place(T, set(rs[:, 0].tolist()) | set(rr.ravel().tolist()))
        pairs = []
        for i, j in rs:
            if fcl.collide(self._robot[i].obj, self._obstacles[j][1], self._creq, fcl.CollisionResult()):
                pairs.append((self._robot_names[i], self._obstacles[j][0]))
        for i, j in rr:
            if fcl.collide(self._robot[i].obj, self._robot[j].obj, self._creq, fcl.CollisionResult()):
                pairs.append((self._robot_names[i], self._robot_names[j]))
        return CollisionResult(bool(pairs), tuple(pairs))

    def in_collision_batch(self, qs) -> list[CollisionResult]:
        """:meth:`in_collision` for each row of ``qs`` (m, 4); FK is done in one batch."""
        qs = self._config(qs, "qs")
        qs = qs.reshape(-1, qs.shape[-1])
        T = self.body_transforms(qs)
        return [self._collide(T[k]) for k in range(len(qs))]

    def clearance(self, q, cutoff: float = np.inf) -> Clearance:
        """Minimum distance [m] between any checked pair at ``q`` (4,), with the pair
        and witness points. Pairs whose bounding boxes are further apart than the best
        distance found so far (or than ``cutoff``) are skipped: the result is exact up
        to ``cutoff``."""
        q = self._config(q, "q")
        if q.ndim != 1:
            raise InputError("q", f"expected shape (4,), use clearance_batch for {q.shape}")
        return self._clearance(self.body_transforms(q), cutoff)

    def _clearance(self, T: np.ndarray, cutoff: float = np.inf, gaps=None) -> Clearance:
        """Clearance for body transforms ``T`` (nr, 4, 4); ``gaps`` are the pairs' box
        gaps when the caller computed them in a batch."""
        fcl = self._fcl
        d_rs, d_rr = gaps if gaps is not None else self._box_gaps(T)
        bounds = np.concatenate([d_rs, d_rr])
        order = np.argsort(bounds, kind="stable")
        best = Clearance(float(cutoff), ("", ""), (np.full(3, np.nan), np.full(3, np.nan)))
        n_rs = len(d_rs)
        placed: set[int] = set()
        for k in order:
            if bounds[k] >= best.distance:
                break
            if k < n_rs:
                i, j = self._rs_pairs[k]
                other, other_name = self._obstacles[j][1], self._obstacles[j][0]
                need = {int(i)}
            else:
                i, j = self._rr_pairs[k - n_rs]
                other, other_name = self._robot[j].obj, self._robot_names[j]
                need = {int(i), int(j)}
            if not need <= placed:
                self._place(T, need - placed)
                placed |= need
            res = fcl.DistanceResult()
            d = fcl.distance(self._robot[i].obj, other, self._dreq, res)
            if d < best.distance:
                best = Clearance(float(d), (self._robot_names[i], other_name),
                                 (np.array(res.nearest_points[0]), np.array(res.nearest_points[1])))
        return best

    def clearance_batch(self, qs, cutoff: float = np.inf) -> list[Clearance]:
        qs = self._config(qs, "qs")
        qs = qs.reshape(-1, qs.shape[-1])
        T = self.body_transforms(qs)
        return [self._clearance(T[k], cutoff) for k in range(len(qs))]

    def _config(self, q, name: str) -> np.ndarray:
        arr = finite_array(q, name)
        if arr.ndim == 0 or arr.shape[-1] not in (self.model.n_joints, self.n_dof):
            raise InputError(name, f"expected shape (..., {self.model.n_joints})"
                             + (f" or (..., {self.n_dof})" if self.n_dof > self.model.n_joints else "")
                             + f", got {arr.shape}")
        return arr
