"""The buzz-wire game (the BOB report's section 4): the loop follows the wire without touching.

The wire is a 2-D polyline of bends (u, v) in a vertical plane placed at ``origin``,
its u axis heading ``angle_deg`` in the horizontal plane and v up; the path is the
linear interpolation between bends. The buzzer works at pitch 0 with the tool axis
through the plane.

Buzzer orientation (the BOB report's 4.3): theta_B is the direction between adjacent path
points -- in the plane, plus 90 deg, so that a level wire seen square on reads 90 deg as
the BOB report's wire "parallel to the y axis" -- and theta_bz = theta_B - theta_1, with
theta_1 the base angle measured from the plane's facing direction. It is smoothed with a
moving average (np.convolve) and read ``lookahead`` points ahead so the loop turns before
a corner. The gripper servo turns the loop by theta_bz - neutral (default neutral
-90 deg, the ring standing across the arm), wrapped to +-90 deg since a ring is the same
after a half turn, and maps that linearly onto its range: neutral at mid range,
+-``range_deg`` at the ends, respected as a joint limit.

The BOB report's wire lay flat under a vertical buzzer, where the base angle turns the loop
about the tool axis one for one. With the wire in a vertical plane the base angle only
tilts the tool axis against the plane, so the -theta_1 term here is an approximation the
swept check of loop against wire keeps honest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bob_opt.errors import UnreachableError
from bob_opt.model.arm_model import ArmModel
from bob_opt.planning.steps import Gripper, Move, Path
from bob_opt.tasks.schema import Table
from bob_opt.planning.tolerance import Tolerance

PITCH = 0.0
WIRE_STEP = 0.002  # [m] between vias along the wire


@dataclass(frozen=True)
class BuzzWireTask:
    source: str
    tool: str
    origin: tuple[float, float, float]
    angle: float  # [rad] heading of the plane's u axis
    bends: np.ndarray  # (k, 2) [m]
    radius: float
    points_per_segment: int
    lookahead: int
    filter_width: int
    neutral: float  # [rad]
    range: float  # [rad]
    standoff: float  # [m] approach distance in front of the plane
    max_buzzes: int = 0  # separate touches of the loop on the wire allowed


def parse(root: Table, model: ArmModel) -> BuzzWireTask:
    tool = root.string("tool", "buzzer", choices=("buzzer",))
    w = root.table("wire")
    origin = w.vector3("origin", min=-0.5, max=0.5)
    angle = math.radians(w.number("angle_deg", min=-360.0, max=360.0))
    bends = np.array(w.points("bends", 2, min_count=2))
    if np.abs(bends).max() > 0.3:
        raise w.error("bends", "bends must lie within 0.3 m of the wire's origin")
    seg = np.linalg.norm(np.diff(bends, axis=0), axis=1)
    if np.any(seg < 1e-3):
        raise w.error("bends", f"bend {int(np.argmin(seg)) + 1} is within 1 mm of the one before")
    radius = w.number("radius", 0.0015, positive=True, max=0.01)
    pps = w.integer("points_per_segment", 8, min=1, max=500)
    w.done()
    b = root.table("buzzer", {})
    lookahead = b.integer("lookahead", 2, min=0, max=50)
    width = b.integer("filter", 3, min=1, max=51)
    neutral = math.radians(b.number("neutral_deg", -90.0, min=-180.0, max=180.0))
    rng = math.radians(b.number("range_deg", 90.0, positive=True, max=180.0))
    standoff = b.number("standoff", 0.04, min=0.01, max=0.2)
    b.done()
    max_buzzes = root.integer("max_buzzes", 0, min=0, max=1000)
    return BuzzWireTask(root.source, tool, origin, angle, bends, radius, pps, lookahead,
                        width, neutral, rng, standoff, max_buzzes)


def tolerances(task: BuzzWireTask) -> tuple[Tolerance, ...]:
    """The loop touches the wire at most ``max_buzzes`` times (default never)."""
    return (Tolerance("buzzes", task.max_buzzes, True, "max_buzzes"),)


def wire_points(task: BuzzWireTask, bends=None) -> np.ndarray:
    """3-D points of bends (k, 2) in the wire's plane."""
    b = task.bends if bends is None else bends
    u = np.array([math.cos(task.angle), math.sin(task.angle), 0.0])
    return np.asarray(task.origin) + b[:, :1] * u + b[:, 1:2] * np.array([0.0, 0.0, 1.0])


def path_2d(task: BuzzWireTask) -> np.ndarray:
    """The linear interpolation between bends, ``points_per_segment`` per segment."""
    out = [task.bends[:1]]
    for a, b in zip(task.bends[:-1], task.bends[1:]):
        s = np.linspace(0.0, 1.0, task.points_per_segment + 1)[1:, None]
        out.append(a + s * (b - a))
    return np.vstack(out)


def buzzer_angles(task: BuzzWireTask, pts2d: np.ndarray, theta1: np.ndarray) -> np.ndarray:
    """theta_bz per path point: direction between adjacent points minus theta_1,
    moving-average filtered, read ``lookahead`` points ahead."""
    d = np.diff(pts2d, axis=0)
    theta_b = np.arctan2(d[:, 1], d[:, 0]) + math.pi / 2
    theta_b = np.append(theta_b, theta_b[-1])
    facing = task.angle - math.pi / 2  # the base angle square on to the plane
    raw = np.unwrap(theta_b - (theta1 - facing))
    k = task.filter_width
    padded = np.concatenate([np.full(k // 2, raw[0]), raw, np.full(k - 1 - k // 2, raw[-1])])
    smooth = np.convolve(padded, np.ones(k) / k, mode="valid")
    ahead = np.minimum(np.arange(len(smooth)) + task.lookahead, len(smooth) - 1)
    return smooth[ahead]


def describe(task: BuzzWireTask, model: ArmModel):
    """The wire in the scene; turn the loop, thread it on, follow the wire, take it off."""
    from bob_opt.scene.scene import Scene

    g = model.gripper
    mid = 0.5 * (g.open_position + g.closed_position)
    half = 0.5 * abs(g.open_position - g.closed_position)
    pts2d = path_2d(task)
    pts = wire_points(task, pts2d)
    theta1 = np.arctan2(pts[:, 1], pts[:, 0])
    bz = buzzer_angles(task, pts2d, theta1)
    # the loop's turn about the tool axis; a ring is the same after a half turn
    loop = (bz - task.neutral + math.pi / 2) % math.pi - math.pi / 2
    over = np.abs(loop) - task.range
    if np.any(over > 1e-9):
        k = int(np.argmax(over))
        raise UnreachableError(f"{task.source}: wire point {k} needs the buzzer at "
                               f"{math.degrees(bz[k]):.0f} deg, {math.degrees(over[k]):.0f} deg "
                               f"past its +-{math.degrees(task.range):.0f} deg range",
                               reason="joint_limit", joint=5, excess=float(over[k]))
    servo = mid + loop / task.range * half * np.sign(g.open_position - g.closed_position)
    scene = Scene(task.tool, model)
    scene.add_wire("wire", wire_points(task), task.radius)
    scene.loop_per_servo = task.range / half  # the loop's turn per rad of the servo
    # The ring threads onto the wire along the wire itself, from beyond its free end.
    t_start = (pts[1] - pts[0]) / np.linalg.norm(pts[1] - pts[0])
    t_end = (pts[-1] - pts[-2]) / np.linalg.norm(pts[-1] - pts[-2])
    before, after = pts[0] - task.standoff * t_start, pts[-1] + task.standoff * t_end
    steps = [
        Gripper(position=float(servo[0]), loop=float(loop[0]), name="turn the buzzer to the wire's start"),
        Move(before, PITCH, "go beyond the wire's start"),
        Path([before, pts[0]], PITCH, "thread the loop onto the wire", loop=[loop[0], loop[0]]),
        # 2 mm vias: the timed trajectory may not stray between them with 3 mm to spare
        Path(pts, PITCH, "follow the wire", loop=loop, servo=servo, step=WIRE_STEP),
        Path([pts[-1], after], PITCH, "take the loop off the wire", loop=[loop[-1], loop[-1]]),
    ]
    figures = {"wire_points": int(len(pts)),
               "buzzer_range_deg": [float(np.degrees(bz.min())), float(np.degrees(bz.max()))]}
    return scene, steps, figures, tolerances(task)
