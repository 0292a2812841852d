"""Forward kinematics of a DH chain, batched over leading dimensions.

The chain comes from the arm model (``ArmModel.chain_with_tool``); this module is the
numeric side, :mod:`bob_opt.ik.nlp` builds the symbolic side from the same rows with
:func:`row_constant`.

Example (standard tool)::

    >>> forward_kinematics([0, 0, 0, 0])[:3, 3]
    array([0.274, 0.   , 0.205])
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numba import njit

from bob_opt._validate import finite_array
from bob_opt.model.arm_model import ArmModel, DHRow, Tool, default_model


_EYE = np.eye(4)
_EYE.flags.writeable = False


@lru_cache(maxsize=256)
def row_constant(row: DHRow) -> np.ndarray:
    """The joint-independent left factor ``Rx(alpha) Tx(a)`` of a row, shape (4, 4).

    Cached per row: treat the returned array as read-only."""
    ca, sa = np.cos(row.alpha), np.sin(row.alpha)
    return np.array(
        [
            [1.0, 0.0, 0.0, row.a],
            [0.0, ca, -sa, 0.0],
            [0.0, sa, ca, 0.0],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def _rz_tz(theta: np.ndarray, d: float) -> np.ndarray:
    """``Rz(theta) Tz(d)`` batched over theta's shape: (..., 4, 4)."""
    c, s = np.cos(theta), np.sin(theta)
    out = np.zeros(theta.shape + (4, 4))
    out[..., 0, 0] = c
    out[..., 0, 1] = -s
    out[..., 1, 0] = s
    out[..., 1, 1] = c
    out[..., 2, 2] = 1.0
    out[..., 2, 3] = d
    out[..., 3, 3] = 1.0
    return out


def chain_transforms(rows: tuple[DHRow, ...], q: np.ndarray) -> np.ndarray:
    """Every frame of the chain in the base frame.

    Args:
        rows: DH rows, base to tip.
        q: Joint angles [rad], shape (..., n).

    Returns:
        Frames, shape (..., len(rows), 4, 4); entry k is frame ``rows[k].frame``.
    """
    batch = q.shape[:-1]
    out = np.empty(batch + (len(rows), 4, 4))
    T = np.broadcast_to(np.eye(4), batch + (4, 4))
    for k, row in enumerate(rows):
        theta = np.full(batch, row.theta) if row.joint is None else row.theta + q[..., row.joint]
        T = T @ row_constant(row) @ _rz_tz(np.asarray(theta, dtype=float), row.d)
        out[..., k, :, :] = T
    return out


@dataclass(frozen=True)
class Frames:
    """All frames of the arm and tool at some configurations.

    Attributes:
        names: Frame names, base to tip (the first is ``"base"``).
        transforms: Shape (..., len(names), 4, 4), each frame in the base frame [m].
    """

    names: tuple[str, ...]
    transforms: np.ndarray

    def __getitem__(self, name: str) -> np.ndarray:
        return self.transforms[..., self.names.index(name), :, :]

    @property
    def origins(self) -> np.ndarray:
        """Frame origins, shape (..., len(names), 3) [m]."""
        return self.transforms[..., :3, 3]

    @property
    def tip(self) -> np.ndarray:
        return self.transforms[..., -1, :, :]


def frames(q, tool: str | Tool = "standard", model: ArmModel | None = None) -> Frames:
    """Every intermediate frame from the base to the tool tip, for plots and collision."""
    model = model or default_model()
    q = finite_array(q, "q", last_dim=model.n_joints)
    rows = model.chain_with_tool(tool)
    inner = chain_transforms(rows, q)
    base = np.broadcast_to(np.eye(4), q.shape[:-1] + (1, 4, 4))
    return Frames(("base",) + tuple(r.frame for r in rows), np.concatenate([base, inner], axis=-3))


def forward_kinematics(q, tool: str | Tool = "standard", model: ArmModel | None = None) -> np.ndarray:
    """Tool-tip pose in the base frame.

    Args:
        q: Joint angles [rad], shape (..., 4).
        tool: Tool name (see ``ArmModel.tool_names``) or a :class:`Tool`.
        model: Arm model; the package default when None.

    Returns:
        Homogeneous transforms, shape (..., 4, 4), translation in [m]. The tip frame's
        x axis is the tool axis; at q = 0 it is aligned with the base frame.

    Example:
        q = 0 -> tip at (0.274, 0, 0.205) m with the standard tool;
        q = (0, 0, 0, pi/2) -> tool pointing straight down, tip at (0.148, 0, 0.079) m.
    """
    model = model or default_model()
    q = finite_array(q, "q", last_dim=model.n_joints)
    return chain_transforms(model.chain_with_tool(tool), q)[..., -1, :, :]


def tool_pitch(q) -> np.ndarray:
    """Tool pitch phi = q2 + q3 + q4 [rad]: the tool axis's angle below the horizontal."""
    q = np.asarray(q, dtype=float)
    return q[..., 1] + q[..., 2] + q[..., 3]


class FrameEvaluator:
    """Fast evaluation of selected frames of a chain, batched or single.

    Fixed rows are folded into constants once, so each evaluation costs one rotation
    and one product per joint plus one product per requested frame: what the collision
    world and the planner need in their inner loops.

    Args:
        rows: The DH chain (e.g. ``model.chain_with_tool(tool)``).
        names: Frame names to return, in order (``"base"`` is the identity).
    """

    def __init__(self, rows: tuple[DHRow, ...], names: tuple[str, ...]) -> None:
        self.names = tuple(names)
        frame_names = ("base",) + tuple(r.frame for r in rows)
        for name in self.names:
            if name not in frame_names:
                raise KeyError(f"unknown frame {name!r}; known frames: {', '.join(frame_names)}")
        # Split the chain at each joint rotation: F = K_0 Rz(q_a) K_1 Rz(q_b) ...
        self._steps: list[tuple[np.ndarray, int | None]] = []  # (constant, joint after it)
        self._frame_at: dict[str, tuple[int, np.ndarray]] = {"base": (0, np.eye(4))}
        const = np.eye(4)
        stage = 0
        for row in rows:
            if row.joint is None:
                const = const @ row_constant(row) @ _rz_tz(np.array(row.theta), row.d)
            else:
                const = const @ row_constant(row) @ _rz_tz(np.array(row.theta), 0.0)
                self._steps.append((const, row.joint))
                stage += 1
                const = _rz_tz(np.array(0.0), row.d)
            self._frame_at[row.frame] = (stage, const.copy())
        self._tail = [self._frame_at[n] for n in self.names]

    def __call__(self, q: np.ndarray) -> np.ndarray:
        """Frames, shape (..., len(names), 4, 4), for q of shape (..., n)."""
        q = np.asarray(q, dtype=float)
        if q.ndim == 1:
            return self._one(q)
        batch = q.shape[:-1]
        stages = [np.broadcast_to(np.eye(4), batch + (4, 4))]
        T = stages[0]
        for const, joint in self._steps:
            T = T @ const @ _rz_tz(q[..., joint], 0.0)
            stages.append(T)
        out = np.empty(batch + (len(self.names), 4, 4))
        for k, (stage, offset) in enumerate(self._tail):
            out[..., k, :, :] = stages[stage] @ offset
        return out

    def _one(self, q: np.ndarray) -> np.ndarray:
        """One configuration: the same products as the batched path (the same values,
        bit for bit), without its broadcasting: the control loop's tip, every cycle."""
        stages = [_EYE]
        T = _EYE
        for const, joint in self._steps:
            theta = q[..., joint]
            c, s = np.cos(theta), np.sin(theta)
            T = T @ const @ np.array([[c, -s, 0.0, 0.0], [s, c, 0.0, 0.0],
                                      [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
            stages.append(T)
        return np.array([stages[stage] @ offset for stage, offset in self._tail])

    def placed(self, frames, offsets: np.ndarray) -> "PlacedFrames":
        """A compiled evaluator of ``frame(frames[k]) @ offsets[k]`` for each k: the
        collision world's bodies, each carried by a frame at a fixed offset."""
        return PlacedFrames(self, frames, offsets)


class PlacedFrames:
    """Bodies carried by frames of a :class:`FrameEvaluator` at fixed offsets,
    evaluated by a compiled loop (numba): microseconds for one configuration, where
    numpy's per-call overhead would cost tens.

    Attributes (the arguments of :func:`place_bodies`, for compiled callers):
        consts: (n_steps, 4, 4) constant factors, one before each joint rotation.
        joints: (n_steps,) the joint each rotation turns by.
        stage: (n_bodies,) the stage (number of rotations from the base) carrying each body.
        tail: (n_bodies, 4, 4) each body's fixed transform from its stage.
    """

    def __init__(self, evaluator: FrameEvaluator, frames, offsets: np.ndarray) -> None:
        steps = evaluator._steps
        self.consts = np.ascontiguousarray(np.array([c for c, _ in steps]).reshape(-1, 4, 4))
        self.joints = np.array([j for _, j in steps], dtype=np.int64)
        stage_of, tail = [], []
        for f, off in zip(frames, offsets):
            stage, offset = evaluator._tail[int(f)]
            stage_of.append(stage)
            tail.append(offset @ off)
        self.stage = np.array(stage_of, dtype=np.int64)
        self.tail = np.ascontiguousarray(np.array(tail, dtype=float).reshape(-1, 4, 4))

    def __call__(self, q: np.ndarray) -> np.ndarray:
        """Transforms (..., n_bodies, 4, 4) for q (..., n_joints)."""
        q = np.asarray(q, dtype=float)
        flat = np.ascontiguousarray(q.reshape(-1, q.shape[-1]))
        out = np.empty((len(flat), len(self.stage), 4, 4))
        place_bodies(flat, self.consts, self.joints, self.stage, self.tail, out)
        return out.reshape(q.shape[:-1] + out.shape[1:])


@njit(cache=True)
def place_bodies(q, consts, joints, stage_of, tail, out):
    """``out[i, b] = stage(q[i])[stage_of[b]] @ tail[b]``: the bodies' world transforms
    (n, n_bodies, 4, 4) for configurations ``q`` (n, n_joints), compiled; the stages are
    ``consts[s] @ Rz(q[joints[s]])`` products from the base."""
    n_steps = consts.shape[0]
    # stage s is stages[16 s: 16 s + 16] (row-major), the product's temporary the last
    # 16: one flat scratch (a 3-d array and a matrix each cost a compiled allocation of
    # their own on a first run)
    stages = np.empty(16 * (n_steps + 2))
    tmp = 16 * (n_steps + 1)
    for i in range(q.shape[0]):
        for r in range(4):  # (element by element, like the rest: array expressions and
            for c in range(4):  # views here cost seconds of compilation on a first run)
                stages[4 * r + c] = 1.0 if r == c else 0.0
        for s in range(n_steps):
            # stage s + 1 = stage s @ consts[s] @ Rz(q[joint])
            a, z = 16 * s, 16 * (s + 1)
            for r in range(4):
                for c in range(4):
                    acc = 0.0
                    for k in range(4):
                        acc += stages[a + 4 * r + k] * consts[s, k, c]
                    stages[tmp + 4 * r + c] = acc
            th = q[i, joints[s]]
            ct, st = np.cos(th), np.sin(th)
            for r in range(4):
                t0, t1 = stages[tmp + 4 * r], stages[tmp + 4 * r + 1]
                stages[z + 4 * r] = t0 * ct + t1 * st
                stages[z + 4 * r + 1] = -t0 * st + t1 * ct
                stages[z + 4 * r + 2] = stages[tmp + 4 * r + 2]
                stages[z + 4 * r + 3] = stages[tmp + 4 * r + 3]
        for b in range(stage_of.shape[0]):
            a = 16 * stage_of[b]
            for r in range(4):
                for c in range(4):
                    acc = 0.0
                    for k in range(4):
                        acc += stages[a + 4 * r + k] * tail[b, k, c]
                    out[i, b, r, c] = acc
