"""Steps: what a task asks of the arm, in the order it asks it. Planning
(:func:`bob_opt.planning.plan`) turns each into one or more phases.

Positions are the tool tip's, in the base frame [m]; pitches are the tool axis's angle
below the horizontal [rad] (pi/2: pointing down); None keeps the current one.

* :class:`Move` -- a collision-free move of the tip (planned: grid A* + refinement);
* :class:`Line` -- the tip along a straight line from where it is;
* :class:`Path` -- the tip along a polyline (pen strokes, a wire);
* :class:`Arc` -- the tip along a circular arc in a horizontal plane;
* :class:`Gripper` -- open, close or turn the gripper servo, the arm standing still;
* :class:`Pick` -- take an object from where it stands (approach, descend, grip, lift);
* :class:`Place` -- put the held object on a support (transfer, descend, release, retreat).

``touching`` names scene bodies the tool or held object may touch on the way (the
whiteboard under a pen).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

LINE_STEP = 0.005  # [m] between IK samples along lines and paths
HOLD_TIME = 0.6  # [s] for the gripper to open or close


@dataclass(frozen=True)
class Move:
    position: tuple
    pitch: float | None = None
    name: str | None = None


@dataclass(frozen=True)
class Line:
    position: tuple
    pitch: float | None = None
    name: str | None = None
    touching: tuple = ()
    drawing: bool = False


@dataclass(frozen=True)
class Path:
    """Through ``points`` (k, 3) [m] with ``pitch`` (one, or k) [rad]. ``drawing`` marks a
    stroke (the report measures the executed tip against it); ``loop`` (k,) [rad] turns
    the buzzer loop along the way and ``servo`` (k,) [rad] is the gripper servo's goal
    per point; ``step`` [m] is the IK sampling along it."""

    points: object
    pitch: object = None
    name: str | None = None
    touching: tuple = ()
    drawing: bool = False
    loop: object = None
    servo: object = None
    step: float = LINE_STEP


@dataclass(frozen=True)
class Arc:
    """From ``start`` (3,) [m] about the vertical through ``centre`` (2 or 3,) [m] by
    ``sweep`` [rad] (counterclockwise positive), ``samples`` points linearly spaced in
    angle, at the height of ``start``."""

    centre: tuple
    start: tuple
    sweep: float
    samples: int = 24
    pitch: float | None = None
    name: str | None = None
    touching: tuple = ()
    drawing: bool = False

    def points(self) -> np.ndarray:
        start = np.asarray(self.start, dtype=float)
        xy = arc_points(self.centre[:2], start[:2], self.sweep, self.samples)
        return np.column_stack([xy, np.full(len(xy), start[2])])


@dataclass(frozen=True)
class Gripper:
    """The gripper servo to ``position`` [rad at the servo], or to leave ``opening`` [m]
    between the fingers (None and None: fully open), over ``duration`` [s]; ``loop``
    [rad] is the buzzer loop's turn it gives, for a buzzer tool."""

    opening: float | None = None
    position: float | None = None
    duration: float = HOLD_TIME
    name: str | None = None
    loop: float | None = None

    @classmethod
    def open(cls, name: str | None = None) -> "Gripper":
        return cls(name=name or "open the gripper")

    @classmethod
    def close(cls, name: str | None = None) -> "Gripper":
        return cls(opening=0.0, name=name or "close the gripper")


@dataclass(frozen=True)
class Pick:
    """Take ``object`` (a scene object's name) at tool pitch ``pitch`` [rad], approaching
    from ``approach`` [m] above it."""

    object: str
    pitch: float = math.pi / 2
    approach: float = 0.05
    name: str | None = None


@dataclass(frozen=True)
class Place:
    """Put the held object on the support ``on`` at tool pitch ``pitch`` [rad] (None:
    the pick's), coming down from ``approach`` [m] above."""

    on: str
    pitch: float | None = None
    approach: float | None = None
    name: str | None = None


STEPS = (Move, Line, Path, Arc, Gripper, Pick, Place)


def arc_points(centre, start, sweep: float, samples: int) -> np.ndarray:
    """Points (samples, 2) on the arc about ``centre`` from ``start`` through ``sweep``
    [rad] (counterclockwise positive), linearly spaced in angle (x = r cos(theta) + x_c,
    y = r sin(theta) + y_c, as the BOB report's helper)."""
    cx, cy = centre
    r = math.hypot(start[0] - cx, start[1] - cy)
    theta0 = math.atan2(start[1] - cy, start[0] - cx)
    theta = theta0 + np.linspace(0.0, sweep, samples)
    return np.column_stack([r * np.cos(theta) + cx, r * np.sin(theta) + cy])
