"""Drawing with a pen (the BOB report's section 3).

Pick the pen from its holder (hover, grip, hover), go to the whiteboard, draw the
strokes -- lines, and arcs from the semicircle helper -- lift between them, then return
the pen to its holder. The pen tool works at pitch 0; its tip is the pen's tip. The pen
may touch its holder while it is taken out or put back, and the whiteboard while it
draws; nothing else.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bob_opt.collision import geometry
from bob_opt.collision.world import Attachment, CollisionWorld, Obstacle
from bob_opt.model.arm_model import ArmModel
from bob_opt.scene.library import pose
from bob_opt.tasks.figures import Tolerance
from bob_opt.tasks.phases import Sequence
from bob_opt.tasks.schema import Table

PITCH = 0.0  # the pen gripper holds the pen upright with the tool axis horizontal


def arc_points(centre, start, sweep: float, samples: int) -> np.ndarray:
    """Points on the arc about ``centre`` from ``start`` through ``sweep`` [rad]
    (counterclockwise positive), ``samples`` of them, linearly spaced in angle
    (x = r cos(theta) + x_c, y = r sin(theta) + y_c, as the BOB report's helper)."""
    cx, cy = centre
    r = math.hypot(start[0] - cx, start[1] - cy)
    theta0 = math.atan2(start[1] - cy, start[0] - cx)
    theta = theta0 + np.linspace(0.0, sweep, samples)
    return np.column_stack([r * np.cos(theta) + cx, r * np.sin(theta) + cy])


@dataclass(frozen=True)
class DrawingTask:
    source: str
    tool: str
    holder_xy: tuple[float, float]
    holder_height: float
    board_xy: tuple[float, float]
    board_size: tuple[float, float, float]  # width (x), depth (y), thickness
    strokes: tuple[np.ndarray, ...]  # each (k, 2) on the board surface
    hover: float
    pen_length: float
    pen_radius: float
    pen_mass: float
    tolerance: float  # [m] largest allowed deviation of the executed pen tip from the strokes


def parse(root: Table, model: ArmModel) -> DrawingTask:
    tool = root.string("tool", "pen", choices=("pen",))
    hover = root.number("hover_height", 0.03, min=0.01, max=0.1)
    tolerance = root.number("tolerance_mm", 2.0, positive=True, max=50.0) / 1000.0
    pen_t = root.table("pen", {})
    length = pen_t.number("length", geometry.PEN_LENGTH, positive=True, max=0.2)
    radius = pen_t.number("radius", geometry.PEN_RADIUS, positive=True, max=0.02)
    mass = pen_t.number("mass", 0.01, min=0.0, max=0.2)
    pen_t.done()
    h = root.table("pen_holder")
    holder_xy = (h.number("x", min=-0.4, max=0.4), h.number("y", min=-0.4, max=0.4))
    holder_height = h.number("height", 0.04, positive=True, max=0.1)
    h.done()
    b = root.table("whiteboard")
    board_xy = (b.number("x", min=-0.4, max=0.4), b.number("y", min=-0.4, max=0.4))
    size = (b.number("width", 0.12, positive=True, max=0.5), b.number("depth", 0.16, positive=True, max=0.5),
            b.number("thickness", 0.005, positive=True, max=0.05))
    b.done()
    gap = math.hypot(holder_xy[0] - board_xy[0], holder_xy[1] - board_xy[1])
    if abs(holder_xy[0] - board_xy[0]) < size[0] / 2 + 0.02 and abs(holder_xy[1] - board_xy[1]) < size[1] / 2 + 0.02:
        raise h.error("x", f"the pen holder overlaps the whiteboard ({gap * 1000:.0f} mm apart)")
    strokes = []
    for t in root.tables("strokes", min_count=1):
        kind = t.string("kind", choices=("line", "arc"))
        if kind == "line":
            pts = np.array([t.vector("from", 2), t.vector("to", 2)])
            if np.linalg.norm(pts[1] - pts[0]) < 1e-4:
                raise t.error("to", "a line needs two different points")
        else:
            sweep = math.radians(t.number("sweep_deg", min=-360.0, max=360.0))
            samples = t.integer("samples", 24, min=3, max=2000)
            centre, start = t.vector("centre", 2), t.vector("start", 2)
            if math.hypot(start[0] - centre[0], start[1] - centre[1]) < 1e-3 or abs(sweep) < 1e-6:
                raise t.error("start", "an arc needs a radius and a sweep")
            pts = arc_points(centre, start, sweep, samples)
        for p in pts:
            if abs(p[0] - board_xy[0]) > size[0] / 2 - 0.005 or abs(p[1] - board_xy[1]) > size[1] / 2 - 0.005:
                raise t.error(kind, f"point ({p[0]:.3f}, {p[1]:.3f}) m is off the whiteboard")
        t.done()
        strokes.append(pts)
    return DrawingTask(root.source, tool, holder_xy, holder_height, board_xy, size,
                       tuple(strokes), hover, length, radius, mass, tolerance)


def tolerances(task: DrawingTask) -> tuple[Tolerance, ...]:
    """The executed pen tip stays within ``tolerance_mm`` of the strokes."""
    return (Tolerance("drawing_max_deviation_mm", task.tolerance * 1000.0, True, "tolerance_mm"),)


def build(task: DrawingTask, model: ArmModel, seq: Sequence) -> dict:
    g = model.gripper
    floor = 0.003  # the pen holder's bottom plate
    pen_tip = np.array([*task.holder_xy, floor])
    pen_mesh = geometry.pen(task.pen_length, task.pen_radius)
    holder = Obstacle("pen_holder", geometry.pen_holder(height=task.holder_height),
                      pose(*task.holder_xy, 0.0))
    board = Obstacle("whiteboard", geometry.whiteboard(*task.board_size), pose(*task.board_xy, 0.0))
    table = Obstacle("table", geometry.table())
    pen_in_holder = Obstacle("pen", pen_mesh, pose(*pen_tip))
    surface = task.board_size[2]
    # the jaws must come down over the top of the pen
    above_pen = pen_tip + [0, 0, task.pen_length - 0.045 + task.hover]
    free = CollisionWorld(model, task.tool, [table, holder, board, pen_in_holder])
    into = CollisionWorld(model, task.tool, [table, holder, board, pen_in_holder],
                          allowed=[("tool", "pen")])
    held = Attachment("pen", pen_mesh)  # the pen stands on the tip, along the tip's z
    carry_out = CollisionWorld(model, task.tool, [table, holder, board], attached=held,
                               allowed=[("pen", "pen_holder")])
    carry = CollisionWorld(model, task.tool, [table, holder, board], attached=held)
    draw = CollisionWorld(model, task.tool, [table, holder, board], attached=held,
                          allowed=[("pen", "whiteboard")])
    seq.hold("open the gripper", free, g.open_position)
    seq.move("hover above the pen", free, above_pen, PITCH)
    seq.line("lower the gripper over the pen", into, pen_tip, PITCH)
    seq.hold("grip the pen", into, g.closed_position, event=("grasp", 2 * task.pen_radius, task.pen_mass))
    seq.line("lift the pen out", carry_out, above_pen, PITCH)
    for k, stroke in enumerate(task.strokes, start=1):
        pts = np.column_stack([stroke, np.full(len(stroke), surface)])
        hover = pts[0] + [0, 0, task.hover]
        seq.move(f"stroke {k}: hover over its start", carry, hover, PITCH)
        seq.line(f"stroke {k}: pen down", draw, pts[0], PITCH)
        seq.path(f"stroke {k}: draw", draw, pts, np.full(len(pts), PITCH), drawing=True)
        seq.line(f"stroke {k}: pen up", draw, pts[-1] + [0, 0, task.hover], PITCH)
    seq.move("hover above the pen holder", carry, above_pen, PITCH)
    seq.line("put the pen back", carry_out, pen_tip, PITCH)
    seq.hold("let go of the pen", carry_out, g.open_position, event=("release",))
    seq.line("lift the gripper off the pen", into, above_pen, PITCH)
    return {"strokes": len(task.strokes)}
