"""Swept collision checks of joint paths and trajectories that cannot tunnel.

Motion bound: when joint i turns by dq_i, no robot point moves more than R_i |dq_i|,
where R_i bounds the distance from joint i's axis to any point of the bodies it carries
(the chain of joint-to-joint distances plus the body's own radius, both constant). So
along a joint path no point moves more than ``ell = sum_i R_i * integral |dq_i|``.

Checking is conservative advancement along that measure: at a configuration with
clearance c (the exact minimum distance over all checked pairs), the next check is
``max(c - resolution, resolution)`` further along. Between two checks no point moves
more than that step, so nothing is passed through: where c >= 2 * resolution the bodies
keep at least ``resolution`` of clearance in between, and near obstacles the checks are
at most ``resolution`` of motion apart. Any check closer than ``resolution`` (default
1 mm) counts as a contact.

A trajectory is checked as the polyline of its positions sampled every ``dt`` (1 ms
default), which deviates from the true motion by far less than the resolution.

**With the sphere covers** (a world built with ``spheres=True``, the default) the
clearance at a check point is first bounded from below by :mod:`.bounds`, for all the
points of a pass in one compiled call, and FCL is asked only where the bound cannot
decide:

1. Points every :data:`COARSE_STRIDE` resolutions of motion are bounded. Between two of
   them ``m`` apart, no point is closer than ``(L_a + L_b - m) / 2``, so an interval
   with ``L_a + L_b - m >= 2 * resolution`` holds at least ``resolution`` throughout.
2. Every grid point (one ``resolution`` of motion apart) of the other intervals is
   bounded: where the bound is at least ``resolution`` there is no contact, and the
   grid is as dense as the advancement above is near obstacles.
3. FCL gives the exact clearance where the bound is below ``resolution`` (a contact
   when FCL agrees), and then at the point of smallest value until that value is
   exact: the figure. Clearance changes no faster than the motion, so each exact value
   also bounds the points around it, which then need no query.

The outcome -- contact or not, and where -- is the same as FCL's at every grid point.
``min_clearance`` is FCL's exact minimum over the checked points (the first pass's
where an interval was cleared, every grid point elsewhere) when it is below
``exact_below``; above that the spheres' bound may stand in, never above the truth. The
planner asks for exactness below its margin only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bob_opt._validate import finite_array
from bob_opt.collision.bodies import Clearance
from bob_opt.collision.world import CollisionWorld
from bob_opt.errors import InputError

DEFAULT_RESOLUTION = 1e-3  # [m]
DEFAULT_CUTOFF = 0.05  # [m] distances beyond this are not refined
#: Grid points between the points of the first pass of the sphere-bound check.
COARSE_STRIDE = 8


@dataclass(frozen=True)
class SweptResult:
    """Outcome of a swept check.

    Attributes:
        ok: No check came closer than ``resolution``.
        min_clearance: Smallest clearance seen [m] (capped at the cutoff).
        min_pair: The pair at that clearance.
        contact_index: Path index (fractional: segment + position in it) of the first
            contact, or None.
        contact_pair: The pair in contact, or None.
        contact_q: The configuration in contact [rad], or None.
        checks: Number of FCL clearance queries made.
        resolution: The contact distance and step bound [m].
        bounded: Number of sphere-bound evaluations made (0 without spheres).
    """

    ok: bool
    min_clearance: float
    min_pair: tuple[str, str]
    contact_index: float | None
    contact_pair: tuple[str, str] | None
    contact_q: np.ndarray | None
    checks: int
    resolution: float
    bounded: int = 0

    @property
    def contact(self) -> str:
        """The contact in words, ``"a meets b"`` ("" when the path is clear)."""
        if self.contact_pair is None:
            return ""
        return f"{self.contact_pair[0]} meets {self.contact_pair[1]}"


def motion_radii(world: CollisionWorld) -> np.ndarray:
    """R_i [m] per coordinate of ``world`` (:meth:`CollisionWorld.motion_radii`)."""
    return world.motion_radii()


def check_points(qs: np.ndarray, radii: np.ndarray, resolution: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The points :func:`check_path` checks along the joint polyline ``qs`` (m >= 2, n):
    evenly spaced, at most ``resolution`` [m] of motion measure (``radii``, per joint)
    apart, both ends included. Returns them (k, n), their positions [m of motion] and
    their fractional vertex indices."""
    step = np.diff(qs, axis=0)
    seg = np.abs(step) @ radii
    ell = np.empty(len(qs))
    ell[0] = 0.0
    np.cumsum(seg, out=ell[1:])
    total = float(ell[-1])
    n = math.ceil(total / resolution)
    if n > 0:  # np.linspace(0.0, total, n + 1), as it computes it, without its overhead
        pos = np.arange(n + 1, dtype=float) * (total / n)
        pos[-1] = total
    else:
        pos = np.zeros(1)
    k = np.searchsorted(ell, pos, side="right") - 1
    np.minimum(np.maximum(k, 0, out=k), len(qs) - 2, out=k)
    sk = seg[k]
    u = np.ones(len(pos))
    np.divide(pos - ell[k], sk, out=u, where=sk > 0)
    np.minimum(np.maximum(u, 0.0, out=u), 1.0, out=u)
    return qs[k] + u[:, None] * step[k], pos, k + u


def check_path(world: CollisionWorld, path, resolution: float = DEFAULT_RESOLUTION,
               cutoff: float = DEFAULT_CUTOFF, exact_below: float | None = None,
               first_contact: bool = True) -> SweptResult:
    """Swept check of the piecewise-linear joint path through ``path`` (m, 4) [rad].

    ``exact_below`` [m] (default: the cutoff): ``min_clearance`` is FCL's exact value
    where it is below this; above it the sphere bound may stand in. With
    ``first_contact=False`` a failing check reports *a* contact (the likeliest first,
    which is cheaper), not necessarily the first along the path."""
    qs = finite_array(path, "path")
    if qs.ndim != 2 or len(qs) < 1 or qs.shape[1] not in (world.model.n_joints, world.n_dof):
        raise InputError("path", f"expected shape (m, {world.model.n_joints}), got {qs.shape}")
    if not resolution > 0:
        raise InputError("resolution", f"must be > 0 m, got {resolution}")
    cutoff = max(cutoff, 2.0 * resolution)
    if len(qs) == 1:
        qs = np.vstack([qs, qs])
    # Candidate check points every ``resolution`` of motion, their body transforms
    # computed in one batch; the advancement below visits a few of them.
    q_grid, pos_grid, where = check_points(qs, motion_radii(world)[: qs.shape[1]], resolution)
    n = len(pos_grid) - 1
    if world.bounds is not None:
        exact_below = cutoff if exact_below is None else min(float(exact_below), cutoff)
        return _check_bounded(world, q_grid, pos_grid, where, resolution, cutoff, exact_below,
                              first_contact)
    T_all = world.body_transforms(q_grid)
    idx, checks = 0, 0
    min_c, min_pair = np.inf, ("", "")
    while True:
        c = world.clearance_of(T_all[idx], cutoff)
        checks += 1
        if c.distance < min_c:
            min_c, min_pair = c.distance, c.pair
        if c.distance < resolution:
            return SweptResult(False, min_c, min_pair, float(where[idx]), c.pair,
                               q_grid[idx], checks, resolution)
        if idx == n:
            break
        # advance by max(c - resolution, resolution) of motion, at least one grid step
        step = max(c.distance - resolution, resolution)
        idx = min(n, max(idx + 1, int(np.searchsorted(pos_grid, pos_grid[idx] + step, side="right") - 1)))
    return SweptResult(True, float(min_c), min_pair, None, None, None, checks, resolution)


def _check_bounded(world: CollisionWorld, q_grid: np.ndarray, pos: np.ndarray,
                   where: np.ndarray, resolution: float, cutoff: float,
                   exact_below: float, first_contact: bool = True) -> SweptResult:
    """The sphere-bound check of the grid ``q_grid`` at motion ``pos`` (see the module
    docstring); ``where`` is each grid point's fractional path index."""
    n = len(q_grid) - 1
    # Bounds are tight below ``refine``: enough to clear a first-pass interval (both ends
    # at least half its length plus the resolution) and for the exact figure.
    refine = max(exact_below, (COARSE_STRIDE / 2 + 1.5) * resolution)
    coarse = np.unique(np.r_[np.arange(0, n + 1, COARSE_STRIDE), n])
    Tc = world.body_transforms(q_grid[coarse])
    Dc = world.clearance_bounds(Tc, refine)
    Lc = Dc.min(axis=1) if Dc.shape[1] else np.full(len(coarse), np.inf)
    if not first_contact and Lc.min() <= 0.0:
        # Any contact will do: try the deepest point of the first pass before the second.
        j = int(np.argmin(Lc))
        i = int(coarse[j])
        c = world.clearance_of(Tc[j], resolution, world.split_pairs(Dc[j]))
        if c.distance < resolution:
            return SweptResult(False, float(c.distance), c.pair, float(where[i]), c.pair,
                               q_grid[i], 1, resolution, len(coarse))
    open_iv = Lc[:-1] + Lc[1:] - np.diff(pos[coarse]) < 2 * resolution
    inner = [np.arange(a + 1, b) for a, b in zip(coarse[:-1][open_iv], coarse[1:][open_iv])]
    if inner:
        fine = np.concatenate(inner)
        Tf = world.body_transforms(q_grid[fine])
        Df = world.clearance_bounds(Tf, refine)
        order = np.argsort(np.r_[coarse, fine], kind="stable")
        seen = np.r_[coarse, fine][order]
        T_seen, D = np.concatenate([Tc, Tf])[order], np.concatenate([Dc, Df])[order]
        values = np.r_[Lc, Df.min(axis=1) if Df.shape[1] else np.full(len(fine), np.inf)][order]
    else:
        seen, T_seen, D, values = coarse, Tc, Dc, Lc.copy()
    at = pos[seen]
    # FCL gives exact values up to ``limit``: the contact test needs ``resolution``, the
    # figure ``exact_below``; the pairs' sphere bounds prune its pairs. Clearance changes
    # by at most the motion, so an exact value c at one point bounds every other point
    # by c - |motion between them|.
    limit = min(max(resolution, exact_below), cutoff)
    exact: dict[int, Clearance] = {}

    def query(j: int) -> Clearance:
        i = int(seen[j])
        exact[i] = c = world.clearance_of(T_seen[j], limit, world.split_pairs(D[j]))
        np.maximum(values, c.distance - np.abs(at - at[j]), out=values)
        values[j] = c.distance
        return c

    candidates = np.flatnonzero(values < resolution)  # possible contacts, in path order
    if not first_contact:
        candidates = candidates[np.argsort(values[candidates], kind="stable")]
    for jj in candidates:
        j = int(jj)
        if values[j] >= resolution:
            continue
        c = query(j)
        if c.distance < resolution:
            i = int(seen[j])
            return SweptResult(False, float(values[: j + 1].min() if first_contact else c.distance),
                               c.pair, float(where[i]),
                               c.pair, q_grid[i], len(exact), resolution, len(seen))
    # The figure: make the smallest value exact (an exact value is at least the bound, so
    # it is then the minimum), while it is below exact_below.
    while True:
        j = int(np.argmin(values))
        if int(seen[j]) in exact or values[j] >= exact_below:
            break
        query(j)
    j = int(np.argmin(values))
    i = int(seen[j])
    min_c = float(min(values[j], cutoff))
    if i in exact and exact[i].pair != ("", ""):
        pair = exact[i].pair
    else:
        pair = world.checked_pairs[int(np.argmin(D[j]))] if D.shape[1] else ("", "")
    return SweptResult(True, min_c, pair, None, None, None, len(exact), resolution, len(seen))


def check_trajectory(world: CollisionWorld, traj, resolution: float = DEFAULT_RESOLUTION,
                     dt: float = 1e-3, cutoff: float = DEFAULT_CUTOFF) -> SweptResult:
    """Swept check of a :class:`~bob_opt.timing.Trajectory`, as its ``dt`` polyline.

    ``contact_index`` in the result is then a time [s]."""
    from bob_opt._sampling import sample_times

    t = sample_times(traj.duration, dt)
    res = check_path(world, traj.position(t), resolution, cutoff)
    if res.contact_index is None:
        return res
    k = int(res.contact_index)
    frac = res.contact_index - k
    t_contact = float(t[k] + frac * (t[min(k + 1, len(t) - 1)] - t[k]))
    return SweptResult(res.ok, res.min_clearance, res.min_pair, t_contact, res.contact_pair,
                       res.contact_q, res.checks, res.resolution)
