"""Where the tool tip can be at a given tool pitch: the reachable region, by height.

At a fixed pitch the arm's reach is a solid of revolution about the base's z axis (within
joint 1's limits): the tip at (r, z) in the arm's vertical plane is reachable when the
closed form (:func:`~bob_opt.ik.closed_form.solve_closed_form`, one elbow branch) finds
joint angles within every limit. :func:`reachable` samples that plane on a fine grid and
keeps, per height, the radial intervals where it is; a target can then be tested, and
the nearest reachable spot to an unreachable one found.

The region is kinematic: joint limits and the arm's lengths, not collisions (the tip
straight above the base is "reachable" at 90 deg, though the gripper would meet the
base there; the planner's collision checks judge that).

Example (standard gripper, the package's model)::

    region = reachable(pitch=math.pi / 2)   # picking straight down
    region.radial_bounds(0.05)              # [(0.0, 0.2265)]: up to 22.65 cm out at z = 5 cm
    region.nearest([0.25, 0.0, 0.05])       # the nearest spot it reaches: (0.231, 0, 0.041)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from bob_opt.errors import InputError
from bob_opt.ik.closed_form import solve_closed_form
from bob_opt.model.arm_model import ArmModel, Tool, default_model

#: Grid steps [m] of the sampled plane: radius and height.
R_STEP = 0.0005
Z_STEP = 0.0025


@dataclass(frozen=True)
class ReachableRegion:
    """The tip's reachable region at one tool pitch.

    Attributes:
        pitch: Tool pitch [rad] (0 horizontal, pi/2 pointing down).
        tool: The tool's name.
        elbow: The IK branch.
        heights: Sampled tip heights z [m] in the base frame, ascending, (k,).
        intervals: Per height, the radial intervals (r_lo, r_hi) [m] reached there
            (empty where none), to within :data:`R_STEP`.
        azimuth: Joint 1's range [rad]: the tip's azimuth atan2(y, x) must lie in it.
        model: The arm model it was computed for.
    """

    pitch: float
    tool: str
    elbow: str
    heights: np.ndarray
    intervals: tuple[tuple[tuple[float, float], ...], ...]
    azimuth: tuple[float, float]
    model: ArmModel = field(repr=False, compare=False)

    def radial_bounds(self, z: float) -> list[tuple[float, float]]:
        """The radial intervals [m] reached at the sampled height nearest ``z`` [m]
        (empty outside the sampled heights)."""
        k = int(round((float(z) - self.heights[0]) / Z_STEP))
        if not 0 <= k < len(self.heights):
            return []
        return list(self.intervals[k])

    def z_range(self) -> tuple[float, float]:
        """The lowest and highest sampled heights [m] with any reach."""
        ks = [k for k, iv in enumerate(self.intervals) if iv]
        return float(self.heights[ks[0]]), float(self.heights[ks[-1]])

    def contains(self, point) -> bool:
        """Whether the tip can be at ``point`` (x, y, z) [m] with this pitch (exactly, by
        the closed form, not the sampled grid)."""
        p = _point(point)
        return bool(solve_closed_form(p, self.pitch, tool=self.tool, elbow=self.elbow,
                                      model=self.model).ok)

    def nearest(self, point) -> np.ndarray:
        """The reachable tip position nearest ``point`` (x, y, z) [m] at this pitch: a
        sampled point of the region (so within ~2 mm of the exact nearest), with the
        point's own azimuth where joint 1 allows it, else the nearer end of its range."""
        p = _point(point)
        theta = math.atan2(p[1], p[0])
        lo, hi = self.azimuth
        if not lo <= theta <= hi:
            theta = lo if abs(_wrap(theta - lo)) <= abs(_wrap(theta - hi)) else hi
        r, z = math.hypot(p[0], p[1]), p[2]
        best, best_d = None, math.inf
        for zk, ivs in zip(self.heights, self.intervals):
            for a, b in ivs:
                rr = min(max(r, a), b)
                d = math.hypot(rr - r, zk - z)
                if d < best_d:
                    best, best_d = (rr, float(zk)), d
        if best is None:
            raise InputError("pitch", f"no tip position is reachable at pitch "
                                      f"{math.degrees(self.pitch):.1f} deg")
        rr, zk = best
        # the plane's distance is the 3-D one only at the point's own azimuth
        return np.array([rr * math.cos(theta), rr * math.sin(theta), zk])


def _point(point) -> np.ndarray:
    p = np.asarray(point, dtype=float)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise InputError("point", f"expected a finite (x, y, z) in m, got {point!r}")
    return p


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def reachable(where=None, pitch: float = math.pi / 2, tool: str | Tool | None = None,
              elbow: str = "up") -> ReachableRegion:
    """The tip's reachable region at tool ``pitch`` [rad].

    Args:
        where: A :class:`~bob_opt.scene.scene.Scene` (its arm model and tool), an
            :class:`ArmModel`, or None (the package's model).
        pitch: Tool pitch [rad] (0 horizontal, pi/2 pointing down).
        tool: Tool name or Tool (default: the scene's, else ``"standard"``).
        elbow: IK branch, ``"up"`` (as the planner uses) or ``"down"``.
    """
    if not (isinstance(pitch, (int, float)) and math.isfinite(pitch)):
        raise InputError("pitch", f"must be a finite angle in rad, got {pitch!r}")
    if isinstance(where, ArmModel) or where is None:
        model = where or default_model()
        tool = tool or "standard"
    elif hasattr(where, "model") and hasattr(where, "tool"):
        model = where.model
        tool = tool or where.tool
    else:
        raise InputError("where", f"expected a Scene, an ArmModel or None, got {type(where).__name__}")
    tool = model.tool(tool)
    # the tip's reach: at most the arm's and tool's lengths from the shoulder
    reach = sum(abs(r.a) + abs(r.d) for r in model.chain_with_tool(tool))
    rs = np.arange(0.0, reach + R_STEP, R_STEP)
    zs = np.round(np.arange(-reach, reach + Z_STEP, Z_STEP), 9)
    rr, zz = np.meshgrid(rs, zs)
    tips = np.stack([rr, np.zeros_like(rr), zz], axis=-1)
    ok = np.asarray(solve_closed_form(tips, float(pitch), tool=tool, elbow=elbow, model=model).ok)
    keep: np.ndarray = np.asarray(ok.any(axis=1))
    intervals = []
    for row in ok[keep]:
        edges = np.flatnonzero(np.diff(np.r_[False, row, False].astype(np.int8)))
        intervals.append(tuple((float(rs[a]), float(rs[b - 1])) for a, b in zip(edges[::2], edges[1::2])))
    if not intervals:
        raise InputError("pitch", f"no tip position is reachable at pitch {math.degrees(pitch):.1f} deg")
    first, last = np.flatnonzero(keep)[[0, -1]]
    heights = zs[first:last + 1]
    full = [intervals[i] if keep[first + k] else () for k, i in
            zip(range(len(heights)), np.cumsum(keep[first:last + 1]) - 1)]
    return ReachableRegion(float(pitch), tool.name, elbow, heights, tuple(full),
                           (float(model.lower[0]), float(model.upper[0])), model)
