"""Drawing with a pen (the BOB report's section 3).

Pick the pen from its holder (hover, grip, hover), go to the whiteboard, draw the
strokes -- lines, and arcs from the semicircle helper -- lift between them, then return
the pen to its holder. It draws pressed ``press_mm`` (1 mm) into the board, as a hand
presses a marker: its felt tip gives, and the pen stays on the board through the arm's
tracking errors. The pen tool works at pitch 0; its tip is the pen's tip. The pen
may touch its holder while it is taken out or put back, and the whiteboard while it
draws; nothing else.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bob_opt.collision.dimensions import PEN_LENGTH, PEN_RADIUS
from bob_opt.model.arm_model import ArmModel
from bob_opt.planning.steps import Gripper, Line, Move, Path, Pick, Place, arc_points
from bob_opt.tasks.schema import Table
from bob_opt.planning.tolerance import Tolerance

PITCH = 0.0  # the pen gripper holds the pen upright with the tool axis horizontal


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
    press: float  # [m] the pen tip's depth below the board's surface as it draws
    pen_length: float
    pen_radius: float
    pen_mass: float
    tolerance: float  # [m] largest allowed deviation of the executed pen tip from the strokes
    drawn: float  # the least part of the strokes' length that must be drawn


def parse(root: Table, model: ArmModel) -> DrawingTask:
    tool = root.string("tool", "pen", choices=("pen",))
    hover = root.number("hover_height", 0.03, min=0.01, max=0.1)
    press = root.number("press_mm", 1.0, min=0.0, max=3.0) / 1000.0
    tolerance = root.number("tolerance_mm", 2.0, positive=True, max=50.0) / 1000.0
    drawn = root.number("drawn_fraction", 0.95, min=0.0, max=1.0)
    pen_t = root.table("pen", {})
    length = pen_t.number("length", PEN_LENGTH, positive=True, max=0.2)
    radius = pen_t.number("radius", PEN_RADIUS, positive=True, max=0.02)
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
                       tuple(strokes), hover, press, length, radius, mass, tolerance, drawn)


def tolerances(task: DrawingTask) -> tuple[Tolerance, ...]:
    """The pen's marks stay within ``tolerance_mm`` of the strokes, and cover at least
    ``drawn_fraction`` of them."""
    return (Tolerance("drawing_max_deviation_mm", task.tolerance * 1000.0, True, "tolerance_mm"),
            Tolerance("drawn_fraction", task.drawn, False, "drawn_fraction"))


def describe(task: DrawingTask, model: ArmModel):
    """The pen in its holder and the whiteboard; take the pen, draw, put it back."""
    from bob_opt.scene.scene import Scene

    scene = Scene(task.tool, model)
    scene.add_pen_holder("pen_holder", *task.holder_xy, height=task.holder_height)
    scene.add_whiteboard("whiteboard", *task.board_xy, *task.board_size)
    scene.add_pen("pen", on="pen_holder", length=task.pen_length, radius=task.pen_radius,
                  mass=task.pen_mass)
    surface = task.board_size[2] - task.press  # a marker's felt tip gives as it is pressed
    board = ("whiteboard",)
    steps = [Gripper.open("open the gripper"), Pick("pen", PITCH, task.hover, "take the pen")]
    for k, stroke in enumerate(task.strokes, start=1):
        pts = np.column_stack([stroke, np.full(len(stroke), surface)])
        steps += [Move(pts[0] + [0, 0, task.hover], PITCH, f"stroke {k}: hover over its start"),
                  Line(pts[0], PITCH, f"stroke {k}: pen down", board),
                  Path(pts, PITCH, f"stroke {k}: draw", board, drawing=True),
                  Line(pts[-1] + [0, 0, task.hover], PITCH, f"stroke {k}: pen up", board)]
    steps.append(Place("pen_holder", PITCH, task.hover, "put the pen back"))
    return scene, steps, {"strokes": len(task.strokes)}, tolerances(task)
