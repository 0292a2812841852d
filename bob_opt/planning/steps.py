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
from numpy.typing import ArrayLike

LINE_STEP = 0.005  # [m] between IK samples along lines and paths
HOLD_TIME = 0.6  # [s] for the gripper to open or close


@dataclass(frozen=True)
class Move:
    position: ArrayLike
    pitch: float | None = None
    name: str | None = None


@dataclass(frozen=True)
class Line:
    position: ArrayLike
    pitch: float | None = None
    name: str | None = None
    touching: tuple[str, ...] = ()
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
    touching: tuple[str, ...] = ()
    drawing: bool = False
    loop: object = None
    servo: object = None
    step: float = LINE_STEP


@dataclass(frozen=True)
class Arc:
    """From ``start`` (3,) [m] about the vertical through ``centre`` (2 or 3,) [m] by
    ``sweep`` [rad] (counterclockwise positive), ``samples`` points linearly spaced in
    angle, at the height of ``start``."""

    centre: ArrayLike
    start: ArrayLike
    sweep: float
    samples: int = 24
    pitch: float | None = None
    name: str | None = None
    touching: tuple[str, ...] = ()
    drawing: bool = False

    def points(self) -> np.ndarray:
        start = np.asarray(self.start, dtype=float)
        xy = arc_points(np.asarray(self.centre, dtype=float)[:2], start[:2], self.sweep,
                        self.samples)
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
#: Any one step of a task.
Step = Move | Line | Path | Arc | Gripper | Pick | Place


def arc_points(centre, start, sweep: float, samples: int) -> np.ndarray:
    """Points (samples, 2) on the arc about ``centre`` from ``start`` through ``sweep``
    [rad] (counterclockwise positive), linearly spaced in angle (x = r cos(theta) + x_c,
    y = r sin(theta) + y_c, as the BOB report's helper)."""
    cx, cy = centre
    r = math.hypot(start[0] - cx, start[1] - cy)
    theta0 = math.atan2(start[1] - cy, start[0] - cx)
    theta = theta0 + np.linspace(0.0, sweep, samples)
    return np.column_stack([r * np.cos(theta) + cx, r * np.sin(theta) + cy])


#: [m] No coordinate of a step may lie farther out than this: the arm reaches 0.4 m.
MAX_COORDINATE = 10.0
#: [rad] No angle of a step may be larger than this (several turns).
MAX_ANGLE = 100.0


def _short(value) -> str:
    """``value`` for a message: numbers to 4 significant digits, at most 60 characters."""
    try:
        arr = np.asarray(value, dtype=float)
        text = np.array2string(arr, precision=4, max_line_width=10**6, threshold=8) \
            if arr.ndim else f"{float(arr):.4g}"
    except (TypeError, ValueError):
        text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _numbers(key: str, value, shape: tuple, limit: float, unit: str, low: float | None = None):
    """``value`` as a float array of ``shape`` (-1: any length >= 2), finite, within
    +-``limit`` (and >= ``low``), else an InputError on ``key``."""
    from bob_opt.errors import InputError

    what = (f"{shape[-1]} numbers" if shape and shape[-1] > 0 else "numbers") if shape else "a number"
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(key, f"expected {what} [{unit}], got {_short(value)}") from None
    if len(arr.shape) != len(shape) or any(s > 0 and a != s for a, s in zip(arr.shape, shape)):
        raise InputError(key, f"expected {what} [{unit}], got {_short(value)}")
    if shape and shape[0] == -1 and arr.shape[0] < 2:
        raise InputError(key, f"expected at least 2 points, got {arr.shape[0]}")
    if not np.all(np.isfinite(arr)):
        raise InputError(key, f"must be finite, got {_short(value)}")
    if np.any(np.abs(arr) > limit):
        raise InputError(key, f"{_short(value)} {unit} is beyond any sensible value "
                              f"(|x| <= {limit:g} {unit})")
    if low is not None and np.any(arr < low):
        raise InputError(key, f"must be >= {low:g} {unit}, got {_short(value)}")
    return arr


def check_step(step, k: int) -> None:
    """Every number of ``step`` (the ``k``-th, 1-based) finite, of the right shape and of
    a sensible size; every name a string. Raises InputError naming ``steps[k-1].field``."""
    from bob_opt.errors import InputError

    key = f"steps[{k - 1}]"
    if not isinstance(step, STEPS):
        raise InputError(key, f"not a step: {_short(step)}; steps are "
                         f"{', '.join(s.__name__ for s in STEPS)}")
    if step.name is not None and not isinstance(step.name, str):
        raise InputError(f"{key}.name", f"expected a string, got {_short(step.name)}")
    m, rad = MAX_COORDINATE, MAX_ANGLE
    pitch = getattr(step, "pitch", None)
    if isinstance(step, (Move, Line)):
        _numbers(f"{key}.position", step.position, (3,), m, "m")
    if isinstance(step, Path):
        points = _numbers(f"{key}.points", step.points, (-1, 3), m, "m")
        for name in ("loop", "servo"):
            if getattr(step, name) is not None:
                _numbers(f"{key}.{name}", getattr(step, name), (len(points),), rad, "rad")
        if pitch is not None and np.ndim(pitch) > 0:
            _numbers(f"{key}.pitch", pitch, (len(points),), rad, "rad")
            pitch = None
        _numbers(f"{key}.step", step.step, (), m, "m", low=1e-4)
    if isinstance(step, Arc):
        if np.ndim(step.centre) != 1 or np.size(step.centre) not in (2, 3):
            raise InputError(f"{key}.centre", f"expected 2 or 3 numbers [m], got {_short(step.centre)}")
        _numbers(f"{key}.centre", step.centre, (np.size(step.centre),), m, "m")
        _numbers(f"{key}.start", step.start, (3,), m, "m")
        _numbers(f"{key}.sweep", step.sweep, (), rad, "rad")
        if not isinstance(step.samples, (int, np.integer)) or step.samples < 2:
            raise InputError(f"{key}.samples", f"expected an integer >= 2, got {_short(step.samples)}")
    if isinstance(step, Gripper):
        for name in ("opening", "position", "loop"):
            if getattr(step, name) is not None:
                _numbers(f"{key}.{name}", getattr(step, name), (), m if name == "opening" else rad,
                         "m" if name == "opening" else "rad", low=0.0 if name == "opening" else None)
        _numbers(f"{key}.duration", step.duration, (), 3600.0, "s", low=0.0)
    if isinstance(step, (Pick, Place)):
        target = step.object if isinstance(step, Pick) else step.on
        if not isinstance(target, str):
            field = "object" if isinstance(step, Pick) else "on"
            raise InputError(f"{key}.{field}", f"expected a name, got {_short(target)}")
        if step.approach is not None:
            _numbers(f"{key}.approach", step.approach, (), m, "m", low=0.0)
    if pitch is not None:
        _numbers(f"{key}.pitch", pitch, (), rad, "rad")
    for name in getattr(step, "touching", ()):
        if not isinstance(name, str):
            raise InputError(f"{key}.touching", f"expected names of scene bodies, got {_short(name)}")
