"""The BOB report's via-time heuristics (section 2.4) and the limit-aware option.

* **Total time** T = c * sum over segments of the largest joint displacement. By default
  c = 1.875 / v_max (v_max the smallest joint velocity limit): 1.875 is the peak-to-mean
  velocity ratio of a rest-to-rest quintic, so a single segment would just reach v_max.
* **Allocation** of T over the segments:
  - ``linear``: even spacing;
  - ``velocity``: proportional to each segment's largest joint displacement;
  - ``acceleration``: from a 1-D Laplace filter of the joint angles, the discrete second
    difference |q[i-1] - 2 q[i] + q[i+1]| per joint at each via, which estimates the
    acceleration there. A segment's weight is the time its slowest joint needs, either
    to cover its displacement at the velocity limit or to make the turn the filter
    measures at its ends at the acceleration limit, sqrt(2 |second difference| / a_max),
    whichever is longer. (Weights proportional to the filter alone starve every segment
    of a smooth, densely sampled path and give the end segments, which start and stop at
    rest, nearly all the time; the spline then rings.) The end vias are at rest, so their
    ghost neighbour equals themselves and their filter value is |q[1] - q[0]|.
  Every weight is floored at 5 % of the mean weight so that no segment collapses to zero
  time (a straight run of evenly spaced vias has a zero second difference).
* **Limit-aware**: the whole timing is then scaled uniformly (faster or slower) until
  the binding one of the velocity, acceleration and jerk limits is met exactly (less a
  small margin), so heuristics can be compared fairly with the retimers.
"""

from __future__ import annotations

import time

import numpy as np

from bob_opt.errors import InputError
from bob_opt.timing.limits import JointLimits
from bob_opt.timing.metrics import limit_scale_factor
from bob_opt.timing.quintic import check_vias, quintic_spline
from bob_opt.timing.trajectory import Trajectory

ALLOCATIONS = ("linear", "velocity", "acceleration")

#: Peak ratio the limit-aware scaling aims at: just under 1 so that sampling at any
#: resolution stays within the limits.
LIMIT_MARGIN = 0.995

#: A rest-to-rest quintic's peak velocity over its mean velocity.
QUINTIC_PEAK_TO_MEAN = 1.875

_WEIGHT_FLOOR = 0.05


def segment_displacements(vias: np.ndarray) -> np.ndarray:
    """Largest joint displacement per segment [rad], shape (k-1,)."""
    return np.abs(np.diff(vias, axis=0)).max(axis=1)


def total_time(vias, limits: JointLimits, constant: float | None = None) -> float:
    """The BOB report's total time [s]: ``constant`` [s/rad] times the summed largest joint
    displacements. ``constant`` defaults to 1.875 / min(velocity limit)."""
    v = check_vias(vias)
    if constant is None:
        constant = QUINTIC_PEAK_TO_MEAN / float(limits.velocity.min())
    elif not np.isfinite(constant) or constant <= 0:
        raise InputError("time_constant", f"must be finite and > 0, got {constant}")
    total = constant * float(segment_displacements(v).sum())
    if total <= 0:
        raise InputError("vias", "all vias are the same configuration: nothing to time")
    return total


def allocation_weights(vias, allocation: str, limits: JointLimits | None = None) -> np.ndarray:
    """Relative segment durations, shape (k-1,), summing to 1.

    ``limits`` weigh velocity against acceleration in the ``acceleration`` allocation
    (unit limits when None)."""
    v = check_vias(vias)
    n_seg = v.shape[0] - 1
    if allocation == "linear":
        w = np.ones(n_seg)
    elif allocation == "velocity":
        w = segment_displacements(v)
    elif allocation == "acceleration":
        if limits is None:
            limits = JointLimits(np.ones(v.shape[1]), np.ones(v.shape[1]), np.ones(v.shape[1]))
        padded = np.vstack([v[:1], v, v[-1:]])  # at rest at both ends: ghost = end via
        lap = np.abs(padded[:-2] - 2.0 * padded[1:-1] + padded[2:])  # (k, n) Laplace filter
        turn = np.maximum(lap[:-1], lap[1:])  # per segment, the larger of its two ends
        cruise = np.abs(np.diff(v, axis=0)) / limits.velocity
        accelerate = np.sqrt(2.0 * turn / limits.acceleration)
        w = np.maximum(cruise, accelerate).max(axis=1)
    else:
        raise InputError("allocation", f"unknown allocation {allocation!r}; "
                                       f"expected one of {', '.join(ALLOCATIONS)}")
    mean = w.mean()
    if mean <= 0:
        w = np.ones(n_seg)
    else:
        w = np.maximum(w, _WEIGHT_FLOOR * mean)
    return w / w.sum()


def via_times(vias, allocation: str, limits: JointLimits,
              constant: float | None = None) -> np.ndarray:
    """Via times [s], shape (k,), starting at 0: the total time split by ``allocation``."""
    w = allocation_weights(vias, allocation, limits)
    total = total_time(vias, limits, constant)
    return np.concatenate([[0.0], np.cumsum(w) * total])


def quintic_timing(vias, allocation: str, limits: JointLimits, scale_to_limits: bool = False,
                   constant: float | None = None) -> Trajectory:
    """Time ``vias`` with the BOB report's heuristics and the C4 quintic spline.

    Args:
        vias: Joint configurations [rad], shape (k, n).
        allocation: ``linear``, ``velocity`` or ``acceleration``.
        limits: Joint limits (:meth:`JointLimits.from_model`).
        scale_to_limits: Scale the timing uniformly so the binding limit is just met.
        constant: Total-time constant [s/rad]; from the velocity limit when None.
    """
    t0 = time.perf_counter()
    v = check_vias(vias)
    if v.shape[1] != limits.n:
        raise InputError("vias", f"expected {limits.n} joints per via, got {v.shape[1]}")
    times = via_times(v, allocation, limits, constant)
    method = f"quintic-{allocation}"
    traj = quintic_spline(v, times, method, allocation=allocation, scaled=False)
    if scale_to_limits:
        k = limit_scale_factor(traj, limits, margin=LIMIT_MARGIN)
        traj = traj.time_scaled(k, method=f"{method}-scaled", scaled=True, scale_factor=k)
    traj.info["compute_time"] = time.perf_counter() - t0
    return traj
