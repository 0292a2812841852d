"""Helpers shared by the benchmarks: seeded random targets and timing summaries."""

from __future__ import annotations

import time
from typing import Callable

import numpy as np

from bob_opt.ik.closed_form import solve_closed_form
from bob_opt.kinematics.forward import forward_kinematics, tool_pitch
from bob_opt.model.arm_model import ArmModel


def reachable_targets(model: ArmModel, tool: str, n: int, seed: int = 0,
                      margin: float = 0.05) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``n`` seeded random (position, pitch, q) with a valid elbow-up closed-form solution.

    Configurations are drawn uniformly inside the joint limits shrunk by ``margin`` [rad],
    mapped through FK, and kept where the closed form (elbow up) reproduces them.
    """
    rng = np.random.default_rng(seed)
    out_p, out_phi, out_q = [], [], []
    count = 0
    while count < n:
        q = rng.uniform(model.lower + margin, model.upper - margin, size=(2 * n, 4))
        p = forward_kinematics(q, tool, model)[:, :3, 3]
        phi = tool_pitch(q)
        sol = solve_closed_form(p, phi, tool=tool, model=model)
        keep = sol.ok & (np.abs(sol.q - q).max(axis=1) < 1e-6)
        out_p.append(p[keep])
        out_phi.append(phi[keep])
        out_q.append(q[keep])
        count += int(keep.sum())
    return (np.concatenate(out_p)[:n], np.concatenate(out_phi)[:n], np.concatenate(out_q)[:n])


def time_call(fn: Callable[[], object], repeat: int) -> np.ndarray:
    """Wall time [s] of ``repeat`` calls of ``fn``, one entry per call."""
    times = np.empty(repeat)
    for i in range(repeat):
        t0 = time.perf_counter()
        fn()
        times[i] = time.perf_counter() - t0
    return times


def summary_ms(times_s: np.ndarray) -> str:
    ms = np.asarray(times_s) * 1e3
    return f"median {np.median(ms):.3f} ms, p95 {np.percentile(ms, 95):.3f} ms"
