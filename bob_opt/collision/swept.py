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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bob_opt._validate import finite_array
from bob_opt.collision.world import CollisionWorld
from bob_opt.errors import InputError

DEFAULT_RESOLUTION = 1e-3  # [m]
DEFAULT_CUTOFF = 0.05  # [m] distances beyond this are not refined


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
        checks: Number of clearance queries made.
        resolution: The contact distance and step bound [m].
    """

    ok: bool
    min_clearance: float
    min_pair: tuple[str, str]
    contact_index: float | None
    contact_pair: tuple[str, str] | None
    contact_q: np.ndarray | None
    checks: int
    resolution: float


def motion_radii(world: CollisionWorld) -> np.ndarray:
    """R_i [m] per coordinate of ``world`` (:meth:`CollisionWorld.motion_radii`)."""
    return world.motion_radii()


def check_path(world: CollisionWorld, path, resolution: float = DEFAULT_RESOLUTION,
               cutoff: float = DEFAULT_CUTOFF) -> SweptResult:
    """Swept check of the piecewise-linear joint path through ``path`` (m, 4) [rad]."""
    qs = finite_array(path, "path")
    if qs.ndim != 2 or len(qs) < 1 or qs.shape[1] not in (world.model.n_joints, world.n_dof):
        raise InputError("path", f"expected shape (m, {world.model.n_joints}), got {qs.shape}")
    if not resolution > 0:
        raise InputError("resolution", f"must be > 0 m, got {resolution}")
    cutoff = max(cutoff, 2.0 * resolution)
    if len(qs) == 1:
        qs = np.vstack([qs, qs])
    radii = motion_radii(world)[: qs.shape[1]]
    seg = np.abs(np.diff(qs, axis=0)) @ radii
    ell = np.concatenate([[0.0], np.cumsum(seg)])
    total = float(ell[-1])
    # Candidate check points every ``resolution`` of motion, their body transforms
    # computed in one batch; the advancement below visits a few of them.
    n = int(np.ceil(total / resolution))
    pos_grid = np.linspace(0.0, total, n + 1)
    k = np.clip(np.searchsorted(ell, pos_grid, side="right") - 1, 0, len(qs) - 2)
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.where(seg[k] > 0, (pos_grid - ell[k]) / seg[k], 1.0)
    u = np.clip(u, 0.0, 1.0)
    q_grid = qs[k] + u[:, None] * (qs[k + 1] - qs[k])
    T_all = world.body_transforms(q_grid)
    idx, checks = 0, 0
    min_c, min_pair = np.inf, ("", "")
    while True:
        c = world.clearance_of(T_all[idx], cutoff)
        checks += 1
        if c.distance < min_c:
            min_c, min_pair = c.distance, c.pair
        if c.distance < resolution:
            return SweptResult(False, min_c, min_pair, float(k[idx] + u[idx]), c.pair,
                               q_grid[idx], checks, resolution)
        if idx == n:
            break
        # advance by max(c - resolution, resolution) of motion, at least one grid step
        step = max(c.distance - resolution, resolution)
        idx = min(n, max(idx + 1, int(np.searchsorted(pos_grid, pos_grid[idx] + step, side="right") - 1)))
    return SweptResult(True, float(min_c), min_pair, None, None, None, checks, resolution)


def check_trajectory(world: CollisionWorld, traj, resolution: float = DEFAULT_RESOLUTION,
                     dt: float = 1e-3, cutoff: float = DEFAULT_CUTOFF) -> SweptResult:
    """Swept check of a :class:`~bob_opt.timing.Trajectory`, as its ``dt`` polyline.

    ``contact_index`` in the result is then a time [s]."""
    from bob_opt.timing.trajectory import sample_times

    t = sample_times(traj.duration, dt)
    res = check_path(world, traj.position(t), resolution, cutoff)
    if res.contact_index is None:
        return res
    k = int(res.contact_index)
    frac = res.contact_index - k
    t_contact = float(t[k] + frac * (t[min(k + 1, len(t) - 1)] - t[k]))
    return SweptResult(res.ok, res.min_clearance, res.min_pair, t_contact, res.contact_pair,
                       res.contact_q, res.checks, res.resolution)
