"""``bob bench timing``: per method, compute time, duration and jerk on fixed via sets."""

from __future__ import annotations

import numpy as np

from bob_opt.bench.common import time_call
from bob_opt.timing import METHODS, JointLimits, motion_metrics, quintic_spline, time_path
from bob_opt.timing.via_sets import VIA_SETS, via_set


def run(repeat: int = 15, echo=print) -> dict:
    limits = JointLimits.from_model()
    figures: dict = {}
    header = (f"{'via set':14s} {'method':22s} {'compute ms':>10s} {'duration s':>10s} "
              f"{'ISJ':>12s} {'peak jerk':>10s} {'v/a/j ratio':>17s}")
    echo(header)
    echo("-" * len(header))
    for name in VIA_SETS:
        vias = via_set(name)
        for method in METHODS:
            time_path(vias, method, limits)  # warm imports and caches
            times = time_call(lambda: time_path(vias, method, limits), repeat)
            traj = time_path(vias, method, limits)
            m = motion_metrics(traj, limits)
            figures[(name, method)] = {"compute_ms": float(np.median(times) * 1e3),
                                       "duration": m.duration, "isj": m.integrated_squared_jerk,
                                       "info": traj.info}
            ratios = (f"{m.velocity_ratio.max():.2f}/{m.acceleration_ratio.max():.2f}/"
                      f"{m.jerk_ratio.max():.2f}")
            echo(f"{name:14s} {method:22s} {np.median(times) * 1e3:10.3f} {m.duration:10.3f} "
                 f"{m.integrated_squared_jerk:12.4g} {m.peak_jerk.max():10.4g} {ratios:>17s}")
    # The component figures the targets are stated for.
    vias = via_set("transfer_20")
    t_toppra = np.median(time_call(lambda: time_path(vias, "toppra", limits), repeat))
    traj = time_path(vias, "quintic-acceleration", limits)
    t_quintic = np.median(time_call(lambda: quintic_spline(vias, traj.via_times), 50))
    per_segment = [time_path(vias, "ruckig", limits).info["calculate_time_per_segment"]
                   for _ in range(repeat)]
    echo("")
    echo(f"TOPP-RA, 20-via move (transfer_20, {figures[('transfer_20', 'toppra')]['info']['gridpoints']}"
         f" gridpoints): median {t_toppra * 1e3:.2f} ms  (target <= 5 ms)")
    echo(f"Ruckig, offline calculation per segment: median {np.median(per_segment) * 1e6:.1f} us"
         f"  (target <= 20 us)")
    echo(f"quintic C4 solve, 20 vias: median {t_quintic * 1e3:.3f} ms  (target <= 1 ms)")
    rng = np.random.default_rng(0)
    big = np.cumsum(rng.normal(0, 0.1, (1000, 4)), axis=0)
    big_t = np.cumsum(rng.uniform(0.05, 0.3, 1000))
    t_big = np.median(time_call(lambda: quintic_spline(big, big_t), 15))
    echo(f"quintic C4 solve, 1000 vias: median {t_big * 1e3:.2f} ms  (target <= 50 ms)")
    figures["targets"] = {"toppra_20_ms": t_toppra * 1e3,
                          "ruckig_per_segment_us": float(np.median(per_segment) * 1e6),
                          "quintic_20_ms": t_quintic * 1e3, "quintic_1000_ms": t_big * 1e3}
    return figures
