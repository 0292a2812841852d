"""Sample times of a trajectory: shared by the timing, the collision checks of timed
paths and the reports (a leaf: numpy only)."""

from __future__ import annotations

import numpy as np


def sample_times(duration: float, dt: float) -> np.ndarray:
    """0, dt, 2 dt, ... and the end time itself."""
    n = int(np.floor(duration / dt + 1e-9))
    t = np.arange(n + 1) * dt
    if duration - t[-1] > 1e-12:
        t = np.append(t, duration)
    return t
