"""Golden timing metrics for the fixed via sets: compute, compare, re-bless.

The committed baseline is ``tests/golden/timing.json``. ``bob bench timing --bless``
rewrites it after an intended change; the test suite fails when a method's duration or
integrated squared jerk on any via set is more than 5 % worse than the baseline.
"""

from __future__ import annotations

import json
from pathlib import Path

from bob_opt.timing import METHODS, JointLimits, motion_metrics, time_path
from bob_opt.timing.via_sets import VIA_SETS, via_set

TOLERANCE = 0.05
GOLDEN_KEYS = ("duration", "integrated_squared_jerk", "peak_jerk")


def compute_golden() -> dict:
    """{via set: {method: {duration, integrated_squared_jerk, peak_jerk}}}."""
    limits = JointLimits.from_model()
    out: dict = {}
    for name in VIA_SETS:
        vias = via_set(name)
        out[name] = {}
        for method in METHODS:
            m = motion_metrics(time_path(vias, method, limits), limits)
            out[name][method] = {
                "duration": m.duration,
                "integrated_squared_jerk": m.integrated_squared_jerk,
                "peak_jerk": float(m.peak_jerk.max()),
            }
    return out


def regressions(current: dict, baseline: dict, tol: float = TOLERANCE) -> list[str]:
    """Every figure more than ``tol`` worse (larger) than the baseline, as messages."""
    found = []
    for name, methods in baseline.items():
        for method, figures in methods.items():
            now = current.get(name, {}).get(method)
            if now is None:
                found.append(f"{name}/{method}: missing from the current results")
                continue
            for key in GOLDEN_KEYS:
                old, new = figures[key], now[key]
                if new > old * (1.0 + tol) + 1e-12:
                    found.append(f"{name}/{method}: {key} {new:.6g} is "
                                 f"{(new / old - 1) * 100 if old else float('inf'):.1f} % worse "
                                 f"than the baseline {old:.6g}")
    return found


def write_golden(path: str | Path) -> dict:
    data = compute_golden()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
    return data
