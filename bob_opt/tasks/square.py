"""The BOB report's Task 1 (section 1.4): tracing squares in the three planes with IK.

Tip positions are interpolated linearly along each square's edges; each is solved with
the closed-form IK at the square's tool pitch. ``tasks/square.toml`` defines the squares.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bob_opt.errors import UnreachableError
from bob_opt.ik import ELBOWS
from bob_opt.model.arm_model import ArmModel
from bob_opt.tasks.schema import Table, load_toml

PLANES = ("xy", "xz", "yz")
_AXES = {"xy": (0, 1), "xz": (0, 2), "yz": (1, 2)}


@dataclass(frozen=True)
class Square:
    """A square to trace. Lengths [m], pitch [rad]."""

    plane: str
    centre: tuple[float, float, float]
    side: float
    points_per_side: int
    pitch: float

    def points(self) -> np.ndarray:
        """Tip positions around the square, closed (first == last), shape (4 n + 1, 3)."""
        a, b = _AXES[self.plane]
        h = self.side / 2.0
        corners_2d = np.array([[-h, -h], [h, -h], [h, h], [-h, h], [-h, -h]])
        n = self.points_per_side
        s = np.linspace(0.0, 1.0, n, endpoint=False)
        edges = [c0 + s[:, None] * (c1 - c0) for c0, c1 in zip(corners_2d[:-1], corners_2d[1:])]
        uv = np.vstack(edges + [corners_2d[-1:]])
        pts = np.tile(np.asarray(self.centre, dtype=float), (len(uv), 1))
        pts[:, a] += uv[:, 0]
        pts[:, b] += uv[:, 1]
        return pts


@dataclass(frozen=True)
class SquareTask:
    source: str
    tool: str
    elbow: str
    squares: tuple[Square, ...]


@dataclass(frozen=True)
class SquareTrace:
    """The traced squares: tip targets and joint solutions, one entry per square."""

    task: SquareTask
    targets: tuple[np.ndarray, ...]  # each (n, 3) [m]
    joints: tuple[np.ndarray, ...]  # each (n, 4) [rad]


def parse_square_task(root: Table, model: ArmModel) -> SquareTask:
    """Read a ``kind = "square"`` task table (its tool one of ``model``'s)."""
    tool = root.string("tool", "standard", choices=model.tool_names)
    elbow = root.string("elbow", "up", choices=ELBOWS)
    squares = []
    for t in root.tables("squares", min_count=1):
        squares.append(
            Square(
                plane=t.string("plane", choices=PLANES),
                centre=t.vector3("centre"),
                side=t.number("side", positive=True, max=0.5),
                points_per_side=t.integer("points_per_side", 10, min=1, max=10_000),
                pitch=math.radians(t.number("pitch_deg", 0.0, min=-180.0, max=180.0)),
            )
        )
        t.done()
    return SquareTask(root.source, tool, elbow, tuple(squares))


def load_square_task(path: str | Path, model: ArmModel) -> SquareTask:
    root = load_toml(path)
    root.string("kind", choices=("square",))
    task = parse_square_task(root, model)
    root.done()
    return task


def trace_squares(task: SquareTask, model: ArmModel) -> SquareTrace:
    """Solve ``model``'s IK at every point of every square.

    Raises:
        UnreachableError: naming the file, the square and the failing point.
    """
    from bob_opt.ik.closed_form import inverse_kinematics

    targets, joints = [], []
    for i, sq in enumerate(task.squares):
        pts = sq.points()
        try:
            q = inverse_kinematics(pts, sq.pitch, tool=task.tool, elbow=task.elbow, model=model)
        except UnreachableError as exc:
            raise UnreachableError(f"{task.source}: squares[{i}]: {exc}", reason=exc.reason,
                                   distance=exc.distance, joint=exc.joint,
                                   excess=exc.excess) from None
        targets.append(pts)
        joints.append(q)
    return SquareTrace(task, tuple(targets), tuple(joints))


__all__ = ["PLANES", "Square", "SquareTask", "SquareTrace", "load_square_task",
           "parse_square_task", "trace_squares"]


parse = parse_square_task


def describe(task: SquareTask, model: ArmModel):
    """Through the pipeline: a planned move to each square's first corner, then the
    square itself as a tip path."""
    from bob_opt.planning.steps import Move, Path
    from bob_opt.scene.scene import Scene

    steps = []
    for i, sq in enumerate(task.squares):
        pts = sq.points()
        corners = pts[:: sq.points_per_side]
        steps += [Move(pts[0], sq.pitch, f"square {i + 1} ({sq.plane}): go to its first corner"),
                  Path(corners, sq.pitch, f"square {i + 1} ({sq.plane}): trace")]
    return Scene(task.tool, model), steps, {"squares": len(task.squares)}, ()
