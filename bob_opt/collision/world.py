"""The FCL collision world: robot links, tool, held object and scene obstacles.

Every body is an FCL BVH model of its mesh. Per query the robot's frames come from one
batched FK evaluation, then a vectorised axis-aligned-box test over all checked pairs
picks the few pairs that can touch, and only those go to FCL's narrow phase
(``fcl.collide`` / ``fcl.distance``). That keeps both the Python overhead and the FCL
calls per query small, and gives full control over which pairs are checked.

With ``spheres=True`` (the default) every robot body also has a sphere cover
(:mod:`.spheres`) and every obstacle a box, and :mod:`.bounds` gives vectorised lower
bounds on each pair's distance for thousands of configurations at once.
:meth:`CollisionWorld.in_collision` then sends to FCL only the pairs those bounds cannot
clear, so a configuration is free only when the spheres clear it or FCL says so: the
answer is FCL's. :func:`bob_opt.collision.swept.check_path` advances on the same bounds.

Checked pairs: every robot body (links, tool, fingers, held object) against every
obstacle, and robot bodies against each other, minus the allowed contacts: adjacent
links, the tool's parts among themselves and with joint 4, the base on the table, the
fingers and tool on the held object, plus any pairs the caller adds (the pen tip on the
whiteboard while drawing, a cube on its holder while it is picked, ...).
"""

from __future__ import annotations

import logging
from itertools import combinations
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from bob_opt._validate import finite_array
from bob_opt.collision.bodies import (Attachment, Clearance, CollisionResult, Obstacle,
                                      box_corners, bvh, pair_key)
from bob_opt.collision.bounds import SphereBounds
from bob_opt.collision.robot import ROBOT_LINKS, build_robot, loop_offset
from bob_opt.collision.meshes import MESH_DIR
from bob_opt.collision.spheres import file_digest, mesh_digest, spheres_for
from bob_opt.errors import InputError
from bob_opt.kinematics.forward import FrameEvaluator, PlacedFrames
from bob_opt.model.arm_model import ArmModel, Tool, default_model

log = logging.getLogger(__name__)

#: Up to this cutoff [m] a single clearance query prunes its pairs with the sphere bounds
#: (cheap when refined only that far); beyond it with the bodies' bounding boxes.
_SPHERE_CUTOFF = 0.02



def _mesh_box(mesh, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The box of ``mesh`` in its own frame, placed at ``pose``: (pose of its centre 4x4,
    half extents (3,))."""
    lo, hi = mesh.bounds
    centre = np.eye(4)
    centre[:3, 3] = (lo + hi) / 2
    return pose @ centre, (hi - lo) / 2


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
        spheres: Use the sphere covers for the vectorised bounds (False: FCL with
            bounding boxes only, the earlier path, kept for comparison).
    """

    def __init__(
        self,
        model: ArmModel,
        tool: str | Tool = "standard",
        obstacles: Sequence[Obstacle] = (),
        allowed: Iterable[tuple[str, str]] = (),
        opening: float | None = None,
        buzzer_angle: float = 0.0,
        attached: Attachment | None = None,
        mesh_dir: str | Path | None = MESH_DIR,
        spheres: bool = True,
    ) -> None:
        import fcl

        self._fcl = fcl
        self.model = model
        self.tool = tool = model.tool(tool)
        tip_frame = f"{tool.name}_tip"
        self._frame_names = ROBOT_LINKS + (tip_frame,)
        self._frames = FrameEvaluator(model.chain_with_tool(tool), self._frame_names)
        robot = build_robot(model, tool, opening, buzzer_angle, attached, mesh_dir)
        bodies, allowed_pairs = robot.bodies, set(robot.allowed)
        self._loop_index, self._loop_tip = robot.loop_index, robot.loop_tip
        self.attached = attached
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
            o = fcl.CollisionObject(bvh(obs.mesh), fcl.Transform(pose[:3, :3], pose[:3, 3]))
            corners = box_corners(obs.mesh) @ pose.T
            self._obstacles.append((obs.name, o, corners[:, :3].min(0), corners[:, :3].max(0)))
        if "table" in names:
            allowed_pairs.add(pair_key("base", "table"))
        for a, b in allowed:
            for n in (a, b):
                if n not in names:
                    raise InputError("allowed", f"unknown body {n!r}; bodies: {', '.join(sorted(names))}")
            allowed_pairs.add(pair_key(a, b))
        self.allowed = frozenset(allowed_pairs)

        # The pairs to check: (robot index, obstacle index) and (robot i, robot j).
        nr = len(bodies)
        self._rs_pairs = np.array([(i, j) for i in range(nr) for j in range(len(self._obstacles))
                                   if pair_key(bodies[i].name, self._obstacles[j][0]) not in self.allowed],
                                  dtype=int).reshape(-1, 2)
        self._rr_pairs = np.array([(i, j) for i, j in combinations(range(nr), 2)
                                   if pair_key(bodies[i].name, bodies[j].name) not in self.allowed],
                                  dtype=int).reshape(-1, 2)
        self._rs_mask = np.zeros((nr, len(self._obstacles)), dtype=bool)
        self._rs_mask[tuple(self._rs_pairs.T)] = True
        self._rr_mask = np.zeros((nr, nr), dtype=bool)
        self._rr_mask[tuple(self._rr_pairs.T)] = True
        self._corners = np.stack([b.corners for b in bodies])  # (nr, 8, 4), local
        self._frame_of = np.array([b.frame for b in bodies])
        self._offsets = np.stack([b.offset for b in bodies])
        self._placed = self._frames.placed(self._frame_of, self._offsets)
        self._tip = self._frames.placed([len(self._frame_names) - 1], np.eye(4)[None])
        self._radii: np.ndarray | None = None
        if self._obstacles:
            self._obs_lo = np.stack([o[2] for o in self._obstacles])
            self._obs_hi = np.stack([o[3] for o in self._obstacles])
        else:
            self._obs_lo = self._obs_hi = np.zeros((0, 3))
        self._creq = fcl.CollisionRequest()
        self._dreq = fcl.DistanceRequest(enable_nearest_points=True)
        self._pair_names: list[tuple[str, str]] | None = None
        self.bounds: SphereBounds | None = None
        if spheres:
            folder = Path(mesh_dir) if mesh_dir is not None and Path(mesh_dir).is_dir() else None
            covers = []
            for body, rel in zip(bodies, robot.sources):
                if rel is None:
                    covers.append(spheres_for(body.mesh))
                    continue
                digest = file_digest(folder / rel) if folder is not None else mesh_digest(body.mesh)
                covers.append(spheres_for(body.mesh, digest, folder, rel))
            boxes = [_mesh_box(obs.mesh, np.asarray(obs.pose, float)) for obs in self.obstacles]
            # the base never moves: its box, in the world
            fixed = {i: _mesh_box(b.mesh, b.offset) for i, b in enumerate(bodies) if b.frame == 0}
            self.bounds = SphereBounds(covers, boxes, self._rs_pairs, self._rr_pairs, fixed)

    # ------------------------------------------------------------------ set-up helpers

    @property
    def body_names(self) -> list[str]:
        """Robot bodies, then obstacles."""
        return self._robot_names + [o[0] for o in self._obstacles]

    @property
    def placed_frames(self) -> PlacedFrames:
        """The compiled evaluator of the robot bodies' transforms (without the buzzer
        loop's own coordinate): what :meth:`body_transforms` runs for joint configurations."""
        return self._placed

    @property
    def robot_names(self) -> list[str]:
        """The robot's bodies: links, tool parts, the held object."""
        return list(self._robot_names)

    @property
    def checked_pairs(self) -> list[tuple[str, str]]:
        """The pairs every query checks: (robot body, obstacle) pairs, then (robot body,
        robot body) pairs, by name."""
        if self._pair_names is None:
            names, obstacles = self._robot_names, [o[0] for o in self._obstacles]
            self._pair_names = ([(names[i], obstacles[j]) for i, j in self._rs_pairs]
                                + [(names[i], names[j]) for i, j in self._rr_pairs])
        return self._pair_names

    def tip_positions(self, q) -> np.ndarray:
        """Tool tip positions [m], shape (..., 3), for joint configurations (..., 4): the
        tool's forward kinematics, compiled."""
        q = np.asarray(q, dtype=float)
        return self._tip(q[..., : self.model.n_joints])[..., 0, :3, 3]

    def clearance_bounds(self, T: np.ndarray, refine_below: float = np.inf) -> np.ndarray:
        """Lower bounds [m] on each checked pair's distance (columns in the order of
        :attr:`checked_pairs`) for body transforms ``T`` (n, n_bodies, 4, 4), from the
        sphere covers (:mod:`.bounds`); tight (within the covers' slack) below
        ``refine_below``. Needs ``spheres=True``."""
        if self.bounds is None:
            raise InputError("spheres", "this collision world was built without sphere covers")
        d_rs, d_rr = self.bounds.pair_bounds(T, refine_below)
        return np.concatenate([d_rs, d_rr], axis=1)

    def split_pairs(self, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per-pair values in :attr:`checked_pairs` order as (robot-obstacle,
        robot-robot): the ``gaps`` :meth:`clearance_of` takes."""
        n_rs = len(self._rs_pairs)
        return values[..., :n_rs], values[..., n_rs:]

    def robot_corners(self) -> list[np.ndarray]:
        """Each robot body's bounding-box corners (8, 4), homogeneous, in its own frame
        (posed by :meth:`body_transforms`), in the order of :attr:`robot_names`."""
        return [b.corners.copy() for b in self._robot]

    def exact_clearance(self, q) -> float:
        """The smallest distance [m] over every checked pair at ``q`` (<= 0 in contact),
        by FCL on each pair, nothing culled or bounded: the brute force that
        :meth:`clearance` and the sphere bounds answer faster, for testing them. Slow."""
        objs, nr = self._posed(q), len(self._robot)
        pairs = [(i, nr + j) for i, j in self._rs_pairs] + [(i, j) for i, j in self._rr_pairs]
        return min((self._distance(objs[a], objs[b]) for a, b in pairs), default=np.inf)

    def distance_between(self, q, a: str, b: str) -> float:
        """The distance [m] between the bodies named ``a`` and ``b`` at ``q`` by FCL,
        whether or not the pair is checked (an allowed contact included)."""
        names = self.body_names
        for name in (a, b):
            if name not in names:
                raise InputError("body", f"no body named {name!r}; there are {', '.join(names)}")
        objs = self._posed(q)
        return self._distance(objs[names.index(a)], objs[names.index(b)])

    def _posed(self, q) -> list:
        """Every body's FCL object in :attr:`body_names` order, the robot's placed at ``q``."""
        self._place(self.body_transforms(q), range(len(self._robot)))
        return [r.obj for r in self._robot] + [o[1] for o in self._obstacles]

    def _distance(self, a, b) -> float:
        """FCL's distance [m] between two placed objects (<= 0 in contact)."""
        fcl = self._fcl
        return float(fcl.distance(a, b, fcl.DistanceRequest(), fcl.DistanceResult()))

    def robot_meshes(self) -> list:
        """Each robot body's mesh, in its own frame (posed by :meth:`body_transforms`),
        in the order of :attr:`robot_names`."""
        return [b.mesh for b in self._robot]

    def motion_radii(self) -> np.ndarray:
        """R_i [m] per coordinate: a bound on the distance from joint i's axis to any
        point that joint i moves, over all configurations (and, for a buzzer tool, from
        the tool axis to the loop). When joint i turns by dq_i no robot point moves more
        than R_i |dq_i|."""
        if self._radii is None:
            self._radii = self._motion_radii()
        return self._radii.copy()

    def _motion_radii(self) -> np.ndarray:
        F = self._frames(np.zeros(self.model.n_joints))  # frames: base, link1..4, tip
        origins = F[:, :3, 3]
        hops = np.linalg.norm(np.diff(origins, axis=0), axis=1)  # frame k to k+1
        n = self.model.n_joints
        radii = np.zeros(self.n_dof)
        for body in self._robot:
            f = body.frame
            if f == 0:
                continue
            local = body.corners @ body.offset.T  # box corners in the carrying frame
            r_body = float(np.linalg.norm(local[:, :3], axis=1).max())
            # joint i's axis passes through frame i+1's origin (link_{i+1}).
            for i in range(min(f, n)):
                radii[i] = max(radii[i], hops[i + 1:f].sum() + r_body)
        if self._loop_index is not None:  # the buzzer loop turning about the tool axis
            assert self._loop_tip is not None
            loop = self._robot[self._loop_index]
            local = loop.corners[:, :3] - self._loop_tip
            radii[n] = float(np.linalg.norm(local[:, 1:], axis=1).max())
        return radii

    # ------------------------------------------------------------------ per configuration

    @property
    def n_dof(self) -> int:
        """Coordinates of a configuration: the joints, plus the buzzer loop's angle [rad]
        when the tool has one (its turn about the tool axis, driven by the gripper servo)."""
        return self.model.n_joints + (1 if self._loop_index is not None else 0)

    def _loop_offset(self, angle: np.ndarray) -> np.ndarray:
        assert self._loop_tip is not None, "a tool without a buzzer loop"
        return loop_offset(angle, self._loop_tip)

    def body_transforms(self, q) -> np.ndarray:
        """World transforms of the robot bodies, shape (..., n_bodies, 4, 4).

        ``q`` has the joints (..., 4), and optionally the buzzer loop angle as a fifth
        coordinate; without it the loop keeps the world's ``buzzer_angle``."""
        q = np.asarray(q, dtype=float)
        n = self.model.n_joints
        if q.shape[-1] == n or self._loop_index is None:
            return self._placed(q[..., :n])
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
        return self.in_collision_batch(q[None])[0]

    def _candidates(self, T: np.ndarray) -> list[tuple[int, np.ndarray, np.ndarray]]:
        """For body transforms T (n, nr, 4, 4): (configuration index, robot-obstacle
        pairs, robot-robot pairs) for each configuration with pairs that the sphere
        bounds cannot clear."""
        assert self.bounds is not None, "called only on a world with sphere bounds"
        d_rs, d_rr = self.bounds.pair_bounds(T, refine_below=1e-9)
        near_rs, near_rr = d_rs <= 0.0, d_rr <= 0.0
        return [(int(k), self._rs_pairs[near_rs[k]], self._rr_pairs[near_rr[k]])
                for k in np.flatnonzero(near_rs.any(axis=1) | near_rr.any(axis=1))]

    def _collide(self, T: np.ndarray, pairs=None, first: bool = False) -> CollisionResult:
        """FCL on ``pairs`` ((robot, obstacle), (robot, robot) index arrays; default: the
        pairs whose boxes overlap) at body transforms ``T``; with ``first`` it stops at
        the first colliding pair."""
        fcl = self._fcl
        rs, rr = pairs if pairs is not None else self._overlapping(T)
        if len(rs) == 0 and len(rr) == 0:
            return CollisionResult(False, ())
        self._place(T, set(rs[:, 0].tolist()) | set(rr.ravel().tolist()))
        others = ([(i, self._obstacles[j][1], self._obstacles[j][0]) for i, j in rs]
                  + [(i, self._robot[j].obj, self._robot_names[j]) for i, j in rr])
        pairs = []
        for i, other, other_name in others:
            if fcl.collide(self._robot[i].obj, other, self._creq, fcl.CollisionResult()):
                pairs.append((self._robot_names[i], other_name))
                if first:
                    break
        return CollisionResult(bool(pairs), tuple(pairs))

    def in_collision_batch(self, qs) -> list[CollisionResult]:
        """:meth:`in_collision` for each row of ``qs`` (m, 4); FK is done in one batch."""
        qs = self._config(qs, "qs")
        qs = qs.reshape(-1, qs.shape[-1])
        T = self.body_transforms(qs)
        if self.bounds is None:
            return [self._collide(T[k]) for k in range(len(qs))]
        free = CollisionResult(False, ())
        out = [free] * len(qs)
        for k, rs, rr in self._candidates(T):
            out[k] = self._collide(T[k], (rs, rr))
        return out

    def collision_free_batch(self, qs) -> np.ndarray:
        """Whether each row of ``qs`` (m, 4) is free, (m,) bool: FCL's answer, as
        :meth:`in_collision_batch`, but without naming pairs, so each configuration stops
        at its first colliding pair. What a sampling planner's validity check needs."""
        qs = self._config(qs, "qs")
        qs = qs.reshape(-1, qs.shape[-1])
        T = self.body_transforms(qs)
        if self.bounds is None:
            return np.array([not self._collide(T[k], first=True).colliding
                             for k in range(len(qs))], dtype=bool)
        free = np.ones(len(qs), dtype=bool)
        for k, rs, rr in self._candidates(T):
            free[k] = not self._collide(T[k], (rs, rr), first=True).colliding
        return free

    def clearance(self, q, cutoff: float = np.inf) -> Clearance:
        """Minimum distance [m] between any checked pair at ``q`` (4,), with the pair
        and witness points. Pairs whose bounding boxes are further apart than the best
        distance found so far (or than ``cutoff``) are skipped: the result is exact up
        to ``cutoff``."""
        q = self._config(q, "q")
        if q.ndim != 1:
            raise InputError("q", f"expected shape (4,), use clearance_batch for {q.shape}")
        T = self.body_transforms(q)
        gaps = None
        if self.bounds is not None and cutoff <= _SPHERE_CUTOFF:
            gaps = self.split_pairs(self.clearance_bounds(T[None], cutoff)[0])
        return self.clearance_of(T, cutoff, gaps)

    def clearance_of(self, T: np.ndarray, cutoff: float = np.inf, gaps=None) -> Clearance:
        """Clearance for body transforms ``T`` (nr, 4, 4) from :meth:`body_transforms`;
        ``gaps`` are lower bounds on the pairs' distances (box gaps, sphere bounds) when the
        caller has them, as (robot-obstacle, robot-robot) arrays."""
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

    def pair_distance(self, T: np.ndarray, k: int) -> float:
        """FCL's distance [m] of checked pair ``k`` (in :attr:`checked_pairs` order) at
        body transforms ``T`` (nr, 4, 4), as :meth:`clearance_of` computes it."""
        n_rs = len(self._rs_pairs)
        if k < n_rs:
            i, j = self._rs_pairs[k]
            other = self._obstacles[j][1]
            self._place(T, (int(i),))
        else:
            i, j = self._rr_pairs[k - n_rs]
            other = self._robot[j].obj
            self._place(T, (int(i), int(j)))
        return float(self._fcl.distance(self._robot[i].obj, other, self._dreq,
                                        self._fcl.DistanceResult()))

    def clearance_batch(self, qs, cutoff: float = np.inf) -> list[Clearance]:
        qs = self._config(qs, "qs")
        qs = qs.reshape(-1, qs.shape[-1])
        T = self.body_transforms(qs)
        return [self.clearance_of(T[k], cutoff) for k in range(len(qs))]

    def _config(self, q, name: str) -> np.ndarray:
        arr = finite_array(q, name)
        if arr.ndim == 0 or arr.shape[-1] not in (self.model.n_joints, self.n_dof):
            raise InputError(name, f"expected shape (..., {self.model.n_joints})"
                             + (f" or (..., {self.n_dof})" if self.n_dof > self.model.n_joints else "")
                             + f", got {arr.shape}")
        return arr
