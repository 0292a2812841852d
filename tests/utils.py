"""Assertion helpers shared by the tests."""

from __future__ import annotations

import contextlib
import subprocess
import sys

import numpy as np


def assert_within_limits(traj, limits, dt: float = 1e-3, jerk: bool = True, rtol: float = 1e-6):
    """Sample at ``dt`` [s] and check |v|, |a| (and |j|) against the limits."""
    s = traj.sample(dt=dt)
    checks = [("velocity", s.velocity, limits.velocity),
              ("acceleration", s.acceleration, limits.acceleration)]
    if jerk:
        checks.append(("jerk", s.jerk, limits.jerk))
    for name, values, lim in checks:
        worst = (np.abs(values) / lim).max()
        assert worst <= 1.0 + rtol, f"{traj.method}: {name} reaches {worst:.4f} of its limit"


def one_sided(traj, t: np.ndarray, order: int):
    """The order-th derivative at each breakpoint time in ``t`` from the piece that ends
    there and from the piece that starts there, evaluated exactly (no finite offsets)."""
    f = traj.pp.derivative(order) if order else traj.pp
    idx = np.searchsorted(f.x, t)
    assert np.allclose(f.x[idx], t), "times must be breakpoints"
    c = f.c
    h = f.x[idx] - f.x[idx - 1]
    before = np.zeros((len(t), c.shape[2]))
    for coeff in c:
        before = before * h[:, None] + coeff[idx - 1]
    after = c[-1][idx]
    return before, after


@contextlib.contextmanager
def cpu_load(n: int = 2):
    """``n`` CPU-bound competitor processes for the duration of the block."""
    procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]
    try:
        yield
    finally:
        for proc in procs:
            proc.kill()
        for proc in procs:
            proc.wait()
