"""Named, fixed via sets that tests, golden regressions and benchmarks share.

Each is a deterministic (k, 4) array of joint configurations [rad] within the default
joint limits, shaped like what the planner produces.
"""

from __future__ import annotations

import numpy as np


def _smooth_move(k: int, start, end, bend: float, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 1.0, k)[:, None]
    start, end = np.asarray(start, float), np.asarray(end, float)
    wiggle = rng.normal(0.0, bend, size=(1, 4)) * np.sin(np.pi * s)
    wiggle2 = rng.normal(0.0, bend / 2, size=(1, 4)) * np.sin(2 * np.pi * s)
    return start + (end - start) * s + wiggle + wiggle2


def via_set(name: str) -> np.ndarray:
    """One of :data:`VIA_SETS` by name."""
    try:
        return VIA_SETS[name]()
    except KeyError:
        raise KeyError(f"unknown via set {name!r}; known: {', '.join(VIA_SETS)}") from None


VIA_SETS = {
    # a single point-to-point move
    "reach_2": lambda: np.array([[0.0, -0.3, 0.4, 0.5], [0.8, 0.4, 0.1, 0.9]]),
    # a transfer between two holders, up and over: 20 vias
    "transfer_20": lambda: _smooth_move(20, [-0.6, 0.5, 0.2, 0.9], [0.7, 0.4, 0.3, 0.8], 0.25, 1),
    # the wrist turning a cube a quarter turn in place: 15 vias per 90 deg (the BOB report's rule)
    "rotate_16": lambda: np.column_stack([
        np.full(16, 0.3), np.linspace(0.2, 0.6, 16), np.linspace(0.1, -0.3, 16),
        np.linspace(0.0, 1.5707963, 16)]),
    # an A* path: short, slightly jagged steps
    "grid_path_40": lambda: _smooth_move(40, [0.9, 0.1, 0.5, 0.6], [-0.4, 0.6, -0.1, 1.1], 0.15, 2)
    + np.random.default_rng(3).normal(0.0, 0.01, size=(40, 4)),
    # a long drawing stroke sequence
    "drawing_200": lambda: _smooth_move(200, [-0.3, 0.3, 0.3, 0.2], [0.3, 0.1, 0.5, 0.1], 0.3, 4),
}
