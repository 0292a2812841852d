"""The BOB report's occupancy grid over (x', y', theta1) (section 2.3, Figure 6).

Cells index the tool tip in the arm's own coordinates: x' = r, the radial distance from
the joint-1 axis; y' = h, the height above the shoulder (joint-2) axis; theta1, the base
angle. A cell is occupied when

* it lies inside the bounding volume of a scene object, inflated by the size of the tool
  and of any held object: the r and h bounds of the object's corners, and theta1 between
  the angles to its corners around its own angle (the BOB report's Figure 6), widened by the
  inflation over the object's nearest radius;
* the tip there would be below the table top plus the inflation;
* the closed-form IK (elbow up) cannot reach it at the pitches the move needs.

Everything is filled with array slices per object and one vectorised IK over the (r, h)
plane: no loop over cells.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bob_opt.collision.world import Obstacle, box_corners
from bob_opt.errors import InputError
from bob_opt.ik.closed_form import solve_closed_form
from bob_opt.kinematics.planar import planar_arm
from bob_opt.model.arm_model import ArmModel, Tool


#: The grid's top [m] above the table: the highest a tip is planned through.
Z_TOP = 0.35


@dataclass(frozen=True)
class GridSpec:
    """Grid limits and resolution. Lengths [m], angles [rad].

    Attributes:
        h_min, h_max: Height range of the tip above the shoulder axis.
        theta_min, theta_max: Base angle range.
        r_min, r_max: Radial range of the tip.
        dr, dh, dtheta: Cell sizes (5 mm x 5 mm x 1 deg by default).
        rho: The radius [m] that turns angle into length in the search metric.

    :meth:`for_model` gives the grid of an arm: from the table top (z = 0) to z =
    :data:`Z_TOP`, over joint 1's range.
    """

    h_min: float
    h_max: float
    theta_min: float
    theta_max: float
    r_min: float = 0.04
    r_max: float = 0.40
    dr: float = 0.005
    dh: float = 0.005
    dtheta: float = math.radians(1.0)
    rho: float = 0.20

    @classmethod
    def for_model(cls, model: ArmModel, **overrides) -> "GridSpec":
        """The grid for ``model``'s arm: heights from the table top to :data:`Z_TOP` above
        its shoulder axis, base angles over joint 1's limits; ``overrides`` any field."""
        shoulder = planar_arm(model).shoulder_height
        values = {"h_min": 0.0 - shoulder, "h_max": Z_TOP - shoulder,
                  "theta_min": float(model.lower[0]), "theta_max": float(model.upper[0])}
        values.update(overrides)
        return cls(**values)

    def __post_init__(self) -> None:
        for name in ("dr", "dh", "dtheta", "rho"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"grid.{name}", f"must be > 0, got {v}")
        for lo, hi in (("r_min", "r_max"), ("h_min", "h_max"), ("theta_min", "theta_max")):
            if not getattr(self, lo) < getattr(self, hi):
                raise InputError(f"grid.{lo}", f"must be below grid.{hi}")

    @property
    def shape(self) -> tuple[int, int, int]:
        return (int(round((self.r_max - self.r_min) / self.dr)) + 1,
                int(round((self.h_max - self.h_min) / self.dh)) + 1,
                int(round((self.theta_max - self.theta_min) / self.dtheta)) + 1)

    @property
    def scale(self) -> np.ndarray:
        """Metric length [m] of one cell step along (r, h, theta)."""
        return np.array([self.dr, self.dh, self.dtheta * self.rho])

    def r(self, i) -> np.ndarray:
        return self.r_min + np.asarray(i) * self.dr

    def h(self, j) -> np.ndarray:
        return self.h_min + np.asarray(j) * self.dh

    def theta(self, k) -> np.ndarray:
        return self.theta_min + np.asarray(k) * self.dtheta

    def index_of(self, r: float, h: float, theta: float) -> tuple[int, int, int] | None:
        """The nearest cell, or None when outside the grid."""
        i = int(round((r - self.r_min) / self.dr))
        j = int(round((h - self.h_min) / self.dh))
        k = int(round((theta - self.theta_min) / self.dtheta))
        n = self.shape
        if not (0 <= i < n[0] and 0 <= j < n[1] and 0 <= k < n[2]):
            return None
        return i, j, k


def tip_to_grid(position, shoulder_height: float) -> tuple[float, float, float]:
    """(r, h, theta1) of a tip position (x, y, z) [m]."""
    x, y, z = (float(v) for v in position)
    return math.hypot(x, y), z - shoulder_height, math.atan2(y, x)


def grid_to_tip(r, h, theta, shoulder_height: float) -> np.ndarray:
    """Tip positions (..., 3) [m] of grid coordinates."""
    r, h, theta = np.broadcast_arrays(np.asarray(r, float), np.asarray(h, float), np.asarray(theta, float))
    return np.stack([r * np.cos(theta), r * np.sin(theta), h + shoulder_height], axis=-1)


@dataclass
class OccupancyGrid:
    """A boolean grid (True = occupied) over :class:`GridSpec`, and what filled it.

    ``padded`` is the grid with one occupied layer around it (what A* walks on, so
    neighbours never leave the array); ``occupied`` is its interior, a view.
    """

    spec: GridSpec
    padded: np.ndarray  # (nr + 2, nh + 2, ntheta + 2) bool
    owner: dict  # obstacle name -> the slices it filled

    @property
    def occupied(self) -> np.ndarray:
        return self.padded[1:-1, 1:-1, 1:-1]

    @property
    def free_fraction(self) -> float:
        return float(1.0 - self.occupied.mean())


def object_bounds(obstacle: Obstacle, shoulder_height: float) -> tuple[float, float, float, float, float, float]:
    """(r_lo, r_hi, h_lo, h_hi, theta_lo, theta_hi) of an obstacle's oriented bounding
    box corners; theta bounds around the object's own angle (Figure 6)."""
    lo, hi = obstacle.mesh.bounds
    corners = box_corners(obstacle.mesh) @ np.asarray(obstacle.pose).T
    xyz = corners[:, :3]
    centre = xyz.mean(axis=0)
    r = np.hypot(xyz[:, 0], xyz[:, 1])
    alpha2 = math.atan2(centre[1], centre[0])  # the object's own angle
    rel = np.angle(np.exp(1j * (np.arctan2(xyz[:, 1], xyz[:, 0]) - alpha2)))
    r_lo = float(r.min())
    # An object over the joint-1 axis covers every angle.
    if np.hypot(centre[0], centre[1]) < 0.5 * (hi - lo)[:2].max():
        r_lo = 0.0
        return r_lo, float(r.max()), float(xyz[:, 2].min() - shoulder_height), \
            float(xyz[:, 2].max() - shoulder_height), -math.pi, math.pi
    return (r_lo, float(r.max()), float(xyz[:, 2].min() - shoulder_height),
            float(xyz[:, 2].max() - shoulder_height), alpha2 + float(rel.min()),
            alpha2 + float(rel.max()))


@dataclass(frozen=True)
class ObstacleLayer:
    """The cells a scene's objects fill, inflated (and the slices each filled): what an
    occupancy grid holds besides reachability. It depends on the scene and the
    inflations only, so a planner builds it once per scene and inflation and keeps it;
    ``occupied`` is read-only."""

    occupied: np.ndarray  # (nr, nh, ntheta) bool
    owner: dict  # obstacle name -> the slices it filled


def obstacle_layer(
    spec: GridSpec,
    model: ArmModel,
    obstacles: list[Obstacle],
    inflation: float,
    extra_inflation: dict[str, float] | None = None,
    table_height: float = 0.0,
    skip: tuple[str, ...] = ("table",),
) -> ObstacleLayer:
    """The cells ``obstacles`` fill, each inflated by ``inflation`` plus its
    ``extra_inflation`` [m] (see :func:`build_grid`)."""
    extra_inflation = extra_inflation or {}
    zs = planar_arm(model).shoulder_height
    nr, nh, nt = spec.shape
    occ = np.zeros((nr, nh, nt), dtype=bool)
    owner: dict = {}
    # The table: the tip stays ``inflation`` above it.
    table_pad = inflation + extra_inflation.get("table", 0.0)
    j_table = int(math.ceil((table_height + table_pad - zs - spec.h_min) / spec.dh))
    if j_table > 0:
        occ[:, :min(j_table, nh), :] = True

    for obs in obstacles:
        if obs.name in skip:
            continue
        pad = inflation + extra_inflation.get(obs.name, 0.0)
        r_lo, r_hi, h_lo, h_hi, t_lo, t_hi = object_bounds(obs, zs)
        r_lo, r_hi, h_lo, h_hi = r_lo - pad, r_hi + pad, h_lo - pad, h_hi + pad
        dt = pad / max(r_lo, 0.02)
        t_lo, t_hi = t_lo - dt, t_hi + dt
        i0, i1 = _span(r_lo, r_hi, spec.r_min, spec.dr, nr)
        j0, j1 = _span(h_lo, h_hi, spec.h_min, spec.dh, nh)
        if i0 >= i1 or j0 >= j1:
            continue
        filled = []
        for a, b in _angle_spans(t_lo, t_hi, spec):
            occ[i0:i1, j0:j1, a:b] = True
            filled.append((slice(i0, i1), slice(j0, j1), slice(a, b)))
        owner[obs.name] = filled
    occ.setflags(write=False)
    return ObstacleLayer(occ, owner)


def build_grid(
    spec: GridSpec,
    model: ArmModel,
    tool: Tool,
    obstacles: list[Obstacle],
    pitches: list[float],
    inflation: float,
    extra_inflation: dict[str, float] | None = None,
    table_height: float = 0.0,
    skip: tuple[str, ...] = ("table",),
    layer: ObstacleLayer | None = None,
) -> OccupancyGrid:
    """Fill the occupancy grid for a move at the given tool ``pitches`` [rad].

    Args:
        inflation: Tool (and held object) size [m] added around every object.
        extra_inflation: More inflation [m] for named obstacles (the refinement adds it
            where the full-arm check found contact).
        table_height: z [m] of the table top; the tip keeps ``inflation`` above it.
        skip: Obstacles that are not boxes to inflate (the table is handled as a plane).
        layer: The obstacles' cells when the caller keeps them (:func:`obstacle_layer`
            of the same arguments); built here when None.
    """
    if layer is None:
        layer = obstacle_layer(spec, model, obstacles, inflation, extra_inflation,
                               table_height, skip)
    nr, nh, nt = spec.shape
    padded = np.ones((nr + 2, nh + 2, nt + 2), dtype=bool)
    occ = padded[1:-1, 1:-1, 1:-1]
    # Reachability in the (r, h) plane, for every pitch the move passes through.
    reach = np.ones((nr, nh), dtype=bool)
    for phi in pitches:
        reach &= reachable_plane(spec, model, tool, float(phi))
    np.logical_or(layer.occupied, ~reach[:, :, None], out=occ)
    return OccupancyGrid(spec, padded, dict(layer.owner))


_REACH: dict = {}
_REACH_KEEP = 64


def reachable_plane(spec: GridSpec, model: ArmModel, tool: Tool, pitch: float) -> np.ndarray:
    """Where the closed-form IK (elbow up) reaches the (r, h) plane of the grid at tool
    ``pitch`` [rad], (nr, nh) bool. Kept for the last few (arm, tool, grid, pitch): the
    moves of a task mostly share their pitches. Treat the result as read-only."""
    key = (id(model), tool.name, spec, pitch)
    hit = _REACH.get(key)
    if hit is not None and hit[0] is model:
        return hit[1]
    nr, nh, _ = spec.shape
    rr, hh = np.meshgrid(spec.r(np.arange(nr)), spec.h(np.arange(nh)), indexing="ij")
    tip = np.stack([rr, np.zeros_like(rr), hh + planar_arm(model).shoulder_height], axis=-1)
    ok = solve_closed_form(tip, pitch, tool=tool, model=model).ok
    ok.setflags(write=False)
    if len(_REACH) >= _REACH_KEEP:
        _REACH.pop(next(iter(_REACH)))
    _REACH[key] = (model, ok)
    return ok


def _span(lo: float, hi: float, origin: float, step: float, n: int) -> tuple[int, int]:
    a = int(math.floor((lo - origin) / step))
    b = int(math.ceil((hi - origin) / step)) + 1
    return max(a, 0), min(b, n)


def _angle_spans(t_lo: float, t_hi: float, spec: GridSpec) -> list[tuple[int, int]]:
    """Cell ranges covering [t_lo, t_hi], split where it wraps past +-pi."""
    if t_hi - t_lo >= 2 * math.pi:
        return [(0, spec.shape[2])]
    spans = []
    for shift in (-2 * math.pi, 0.0, 2 * math.pi):
        a, b = _span(t_lo + shift, t_hi + shift, spec.theta_min, spec.dtheta, spec.shape[2])
        if a < b:
            spans.append((a, b))
    return spans
