"""``bob bench timing``: per method, compute time, duration and jerk on fixed via sets."""

from __future__ import annotations

import time

import numpy as np

from bob_opt.bench.common import time_call
from bob_opt.model.arm_model import default_model
from bob_opt.timing import METHODS, JointLimits, motion_metrics, quintic_spline, time_path
from bob_opt.timing.via_sets import VIA_SETS, via_set


def run(repeat: int = 15, sequences: int = 30, echo=print) -> dict:
    limits = JointLimits.from_model(default_model())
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
    echo("")
    figures["jerk_limited"] = jerk_limited_table(sequences, echo=echo)
    return figures


JERK_METHODS = ("ruckig", "topp3", "toppra-jerk")


def sparse_sequences(n: int, seed: int = 0) -> list[np.ndarray]:
    """``n`` seeded sparse via sequences of 2-12 vias: random configurations (odd ones)
    and random walks of 0.15 rad steps (even ones), inside the joint limits."""
    from bob_opt.model.arm_model import default_model

    model = default_model()
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        m = int(rng.integers(2, 13))
        if k % 2:
            out.append(rng.uniform(0.6 * model.lower, 0.6 * model.upper, (m, 4)))
        else:
            walk = np.cumsum(rng.normal(0.0, 0.15, (m, 4)), axis=0) + rng.uniform(-0.5, 0.5, 4)
            out.append(np.clip(walk, 0.9 * model.lower, 0.9 * model.upper))
    return out


def jerk_limited_table(sequences: int = 30, seed: int = 0, echo=print) -> dict:
    """The jerk-limited methods against TOPP-RA and Ruckig, per move: on ``sequences``
    sparse via sequences, and on the dense via sets (the planner's and the drawing's).
    Durations as ratios to TOPP-RA's (and toppra-jerk's to Ruckig's), compute as a ratio
    to TOPP-RA's, medians (and the worst toppra-jerk / Ruckig)."""
    limits = JointLimits.from_model(default_model())
    dense = [via_set(n) for n in ("transfer_20", "grid_path_40", "drawing_200")]
    out: dict = {}
    echo(f"jerk-limited timing per move ({sequences} sparse sequences of 2-12 vias, seed {seed}; "
         f"the dense via sets transfer_20, grid_path_40, drawing_200): duration / TOPP-RA's "
         f"and compute / TOPP-RA's, medians")
    echo(f"  {'vias':7s} {'method':12s} {'duration':>9s} {'compute':>9s}   toppra-jerk / ruckig "
         f"(median, worst)   toppra-jerk took")
    for label, cases in (("sparse", sparse_sequences(sequences, seed)), ("dense", dense)):
        dur: dict[str, list[float]] = {m: [] for m in ("toppra", *JERK_METHODS)}
        comp: dict[str, list[float]] = {m: [] for m in dur}
        took: dict[str, int] = {}
        for vias in cases:
            for method in dur:
                t0 = time.perf_counter()
                traj = time_path(vias, method, limits)
                comp[method].append(time.perf_counter() - t0)
                dur[method].append(traj.duration)
                if method == "toppra-jerk":
                    took[traj.info["from"]] = took.get(traj.info["from"], 0) + 1
        base_d, base_c = np.array(dur["toppra"]), np.array(comp["toppra"])
        vs = np.array(dur["toppra-jerk"]) / np.array(dur["ruckig"])
        out[label] = {m: {"duration": float(np.median(np.array(dur[m]) / base_d)),
                          "compute": float(np.median(np.array(comp[m]) / base_c))}
                      for m in JERK_METHODS}
        out[label]["jerk_vs_ruckig"] = {"median": float(np.median(vs)), "worst": float(vs.max())}
        for m in JERK_METHODS:
            f = out[label][m]
            extra = (f"   {np.median(vs):.4f}, {vs.max():.4f}{'':19s}"
                     f"{', '.join(f'{k} {v}' for k, v in sorted(took.items()))}"
                     if m == "toppra-jerk" else "")
            echo(f"  {label:7s} {m:12s} {f['duration']:8.3f}x {f['compute']:8.1f}x{extra}")
    echo("  (wall-clock compute, this run)")
    return out
