"""``bob bench timing``: timing methods compared across whole tasks.

Scenes: every shipped task and seeded random pick-and-place layouts. Each scene is
planned once (the joint paths do not depend on the timing); every phase is then timed by
each method and measured. Per scene and method:

* duration; peak and integrated squared jerk; peak acceleration; the largest
  velocity/acceleration limit ratio; min clearance of the timed trajectory (swept
  check); compute time;
* for the raw quintic heuristics also the integrated squared jerk at TOPP-RA's duration
  (ISJ scales as k^-5 when a trajectory is slowed by k), so heuristics compare at equal
  duration, and their duration once scaled to the limits;
* with ``--execute`` (shipped tasks), tracking RMS/max on the emulated arm (simulated time).

Writes ``results.csv``, ``summary.md`` (medians and p95 per method) and plots into the
output folder.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bob_opt._resources import shipped_task
from bob_opt.errors import BobError
from bob_opt.model.arm_model import default_model
from bob_opt.planning.sequence import Phase
from bob_opt.timing import JointLimits, motion_metrics
from bob_opt.timing.heuristics import quintic_timing
from bob_opt.timing.metrics import acceleration_steps, sent_jerk
from bob_opt.timing.trajectory import hold

SHIPPED = ("pick_and_place", "drawing", "buzz_wire", "square")
METHODS = ("quintic-linear", "quintic-velocity", "quintic-acceleration", "quintic-scaled",
           "toppra", "toppra-torque", "toppra-jerk", "topp3", "ruckig")
RAW = ("quintic-linear", "quintic-velocity", "quintic-acceleration")


def _reachable(h, pitch: float, edge: float = 0.025, approach: float = 0.05) -> bool:
    """Grasp and approach of holder ``h``'s cube reachable at ``pitch`` (closed form)."""
    from bob_opt.ik.closed_form import solve_closed_form

    centre = np.array([h.x, h.y, h.height + edge / 2])
    pts = np.array([centre, centre + [0, 0, edge / 2 + approach]])
    return bool(np.all(solve_closed_form(pts, pitch).ok))


def random_task(rng: np.random.Generator, index: int):
    """A random pick-and-place layout: three holders in reach at random angles and
    heights, cubes on two; step 1 moves cube A to C, maybe turning it, step 2 (60 %)
    moves cube B to A. Pitches are drawn among those that reach."""
    from bob_opt.tasks.pick_and_place import HolderSpec, PickAndPlaceTask, StepSpec

    pitches = (math.radians(90), math.radians(70), 0.0)
    while True:
        holders: list[HolderSpec] = []
        while len(holders) < 3:
            r, th = rng.uniform(0.11, 0.21), rng.uniform(-1.2, 1.2)
            x, y = r * math.cos(th), r * math.sin(th)
            if all(math.hypot(x - h.x, y - h.y) > 0.065 for h in holders):
                name = "ABC"[len(holders)]
                holders.append(HolderSpec(name, x, y, th + rng.uniform(-0.15, 0.15),
                                          float(rng.uniform(0.02, 0.04)), 0.035,
                                          f"cube_{name}" if len(holders) < 2 else None))
        a, b, c = holders
        order = rng.permutation(3)
        steps = []
        for k in order:
            pick = pitches[k]
            if not (_reachable(a, pick) and _reachable(c, pick)):
                continue
            place = pick
            if pick == 0.0 and rng.random() < 0.5 and _reachable(c, math.radians(90)):
                place = math.radians(90)  # a quarter turn on the way
            steps.append(StepSpec("cube_A", "C", pick, place))
            break
        if not steps:
            continue
        if rng.random() < 0.6:
            for k in rng.permutation(2):
                p = pitches[k]
                if _reachable(b, p) and _reachable(a, p):
                    steps.append(StepSpec("cube_B", "A", p, p))
                    break
        return PickAndPlaceTask(f"random layout {index}", "standard", tuple(holders),
                                tuple(steps), 0.025, 0.01, 0.05)


def plan_scene(scene: tuple) -> tuple[str, list[Phase] | None, str]:
    """(name, phases or None, why not) for a scene ("shipped", name) or ("random", i, seed)."""
    from bob_opt.api import plan
    from bob_opt.tasks import pick_and_place
    from bob_opt.tasks.task import load_task

    model = default_model()
    try:
        if scene[0] == "shipped":
            name = scene[1]
            planned = load_task(shipped_task(name), model).plan()
        else:
            index, seed = scene[1], scene[2]
            name = f"random_{index:03d}"
            task = random_task(np.random.default_rng([seed, index]), index)
            layout, steps, _, _ = pick_and_place.describe(task, model)
            planned = plan(layout, steps)
    except BobError as exc:
        return name, None, str(exc)
    return name, list(planned.phases), ""


def _time(phase: Phase, method: str, limits: JointLimits):
    """The phase timed by ``method`` (raw quintic heuristics), or None if it does not move."""
    from bob_opt.timing.plan import moves, time_phase

    return time_phase(phase, method, limits, raw=method in RAW) if moves(phase) else None


def evaluate(phases: list[Phase], method: str, with_clearance: bool = True) -> dict:
    """Whole-scene figures for one timing method (holds excluded)."""
    from bob_opt.timing.plan import via_schedule
    from bob_opt.verify import verify_trajectory

    limits = JointLimits.from_model(default_model())
    t0 = time.perf_counter()
    timed = [(ph, _time(ph, method, limits)) for ph in phases]
    compute = time.perf_counter() - t0
    timed = [(ph, tr) for ph, tr in timed if tr is not None]
    metrics = [motion_metrics(tr, limits) for _, tr in timed]
    out = {
        "duration": sum(m.duration for m in metrics),
        "isj": sum(m.integrated_squared_jerk for m in metrics),
        "peak_jerk": max(float(m.peak_jerk.max()) for m in metrics),
        "peak_acc": max(float(m.peak_acceleration.max()) for m in metrics),
        "v_ratio": max(float(m.velocity_ratio.max()) for m in metrics),
        "a_ratio": max(float(m.acceleration_ratio.max()) for m in metrics),
        "j_ratio": max(float(m.jerk_ratio.max()) for m in metrics),
        "acc_step": max(m.max_acceleration_step for m in metrics),
        "acc_steps": sum(acceleration_steps(tr.pp.derivative(2)) for _, tr in timed),
        "isj_sent": sum(sent_jerk(tr)[0] for _, tr in timed),
        "peak_jerk_sent": max(sent_jerk(tr)[1] for _, tr in timed),
        "compute_ms": compute * 1e3,
        "phase_durations": [m.duration for m in metrics],
        "phase_isj": [m.integrated_squared_jerk for m in metrics],
    }
    if method in RAW:
        scaled = [quintic_timing(ph.vias, method[len("quintic-"):], limits, scale_to_limits=True)
                  for ph, _ in timed]
        out["scaled_duration"] = sum(tr.duration for tr in scaled)
    if with_clearance:
        clear, collisions = math.inf, 0
        model = default_model()
        for ph, tr in timed:
            loop = via_schedule(tr, ph.loop) if ph.loop is not None else None
            res = verify_trajectory(tr, model, limits, ph.world, loop_angle=loop, dt=2e-3).swept
            assert res is not None  # a world was given
            clear = min(clear, res.min_clearance)
            collisions += not res.ok
        out["min_clearance"] = clear
        out["collisions"] = collisions
    return out


def _scene_job(scene: tuple) -> dict:
    name, phases, why = plan_scene(scene)
    if phases is None:
        return {"scene": name, "error": why}
    return {"scene": name, "results": {m: evaluate(phases, m) for m in METHODS}}


@dataclass(frozen=True)
class SceneCase:
    """One scene of the sweep: ``("shipped", name)`` or ``("random", index, seed)``."""

    scene: tuple

    @property
    def key(self) -> str:
        return "/".join(str(part) for part in self.scene)


def _scene_case(case: SceneCase) -> dict:
    row = _scene_job(case.scene)
    return {"key": case.key, "status": "unplannable" if "error" in row else "ok", **row}


def _stderr(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def run(n_random: int = 100, jobs: int = 1, seed: int = 0, out: str | Path = "out/bench_timing",
        execute: bool = False, echo=print, ray: str | None = None) -> dict:
    """Every timing method over the shipped tasks and ``n_random`` random layouts; each
    scene is a case of :func:`bob_opt.bench.sweep.run_cases` (stored in
    ``out/cases.jsonl`` as it finishes; serially, on ``jobs`` processes or on Ray)."""
    from bob_opt.bench.sweep import run_cases, write_results

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    # Some random layouts cannot be planned (a holder behind another, a path blocked):
    # candidates are drawn until n_random of them plan, the first ones in index order.
    scenes = [("shipped", n) for n in SHIPPED] + [("random", i, seed)
                                                 for i in range(int(n_random * 1.3) + 4)]
    t_start = time.perf_counter()
    rows = run_cases([SceneCase(s) for s in scenes], _scene_case, out / "cases.jsonl", jobs,
                     ray, _stderr)
    write_results(rows, out / "results.jsonl")
    shipped = [r for r in rows[: len(SHIPPED)] if "results" in r]
    randoms = [r for r in rows[len(SHIPPED):] if "results" in r][:n_random]
    failed = [r for r in rows if "error" in r]
    planned = shipped + randoms
    if len(randoms) < n_random:
        echo(f"only {len(randoms)} of the requested {n_random} random layouts could be planned")
    if execute:
        _execute(planned, echo)
    _write_csv(out / "results.csv", planned)
    table = _summary_table(planned)
    (out / "summary.md").write_text(table)
    _plots(out, planned)
    echo(f"{len(planned)} scenes timed: {len(shipped)} shipped tasks and {len(randoms)} random "
         f"pick-and-place layouts (seed {seed}; {len(failed)} drawn layouts could not be planned "
         f"and were skipped), {len(METHODS)} methods, in {time.perf_counter() - t_start:.0f} s "
         f"on {'Ray' if ray else f'{jobs} process(es)'}")
    echo(table)
    echo(f"wrote {out / 'results.csv'}, {out / 'summary.md'}, {out / 'jerk_vs_duration.png'}, "
         f"{out / 'profiles_pick_and_place.png'}")
    return {"rows": planned, "failed": failed, "table": table}


def _execute(planned: list[dict], echo) -> None:
    """Tracking on the emulated arm for the shipped tasks, each method (simulated time)."""
    from bob_opt.tasks.task import load_task

    for row in planned:
        if row["scene"] not in SHIPPED:
            continue
        plan = load_task(shipped_task(row["scene"])).plan()
        for method in METHODS:
            if method in RAW:
                continue  # raw heuristics break the limits: they fail verification by design
            timing = "quintic-acceleration" if method == "quintic-scaled" else method
            report = plan.time(timing).verify().execute(progress=False).report()
            res = row["results"][method]
            res["tracking_rms_deg"] = max(report.get("tracking_rms_deg") or [math.nan])
            res["tracking_max_deg"] = max(report.get("tracking_max_deg") or [math.nan])
            echo(f"  executed {row['scene']} / {method}: tracking RMS "
                 f"{res['tracking_rms_deg']:.2f} deg, max {res['tracking_max_deg']:.2f} deg")


COLUMNS = ("duration", "scaled_duration", "isj", "isj_at_toppra_duration", "peak_jerk", "peak_acc",
           "v_ratio", "a_ratio", "j_ratio", "min_clearance", "collisions", "compute_ms",
           "tracking_rms_deg", "tracking_max_deg", "acc_steps", "isj_sent", "peak_jerk_sent")


def _with_derived(row: dict) -> dict:
    t_opt = row["results"]["toppra"]["duration"]
    for method, res in row["results"].items():
        res["isj_at_toppra_duration"] = res["isj"] * (res["duration"] / t_opt) ** 5
        res.setdefault("scaled_duration", res["duration"])
    return row


def _write_csv(path: Path, planned: list[dict]) -> None:
    with open(path, "w") as f:
        f.write("scene,method," + ",".join(COLUMNS) + "\n")
        for row in planned:
            _with_derived(row)
            for method in METHODS:
                res = row["results"][method]
                f.write(f"{row['scene']},{method}," + ",".join(
                    f"{res.get(c, float('nan')):.6g}" for c in COLUMNS) + "\n")


def _summary_table(planned: list[dict]) -> str:
    for row in planned:
        _with_derived(row)
    lines = ["| method | duration s (median / p95) | vs TOPP-RA (median) | duration scaled to limits s | "
             "ISJ rad²/s⁵ (median) | ISJ at TOPP-RA's duration (median) | peak jerk (median) | "
             "ISJ of the 1 ms trajectory sent (median) | acceleration steps (total) | "
             "max a/limit (median) | min clearance mm (min) | collisions | compute ms (median) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for method in METHODS:
        vals = {c: np.array([r["results"][method].get(c, np.nan) for r in planned], dtype=float)
                for c in COLUMNS}
        opt = np.array([r["results"]["toppra"]["duration"] for r in planned])
        ratio = vals["duration"] / opt
        scaled_ratio = vals["scaled_duration"] / opt
        lines.append(
            f"| {method} | {np.median(vals['duration']):.2f} / {np.percentile(vals['duration'], 95):.2f} "
            f"| {np.median(ratio):.2f}x | {np.median(vals['scaled_duration']):.2f} "
            f"({np.median(scaled_ratio):.2f}x) | {np.median(vals['isj']):.3g} | "
            f"{np.median(vals['isj_at_toppra_duration']):.3g} | {np.median(vals['peak_jerk']):.3g} | "
            f"{np.median(vals['isj_sent']):.3g} | {int(np.nansum(vals['acc_steps']))} | "
            f"{np.median(vals['a_ratio']):.2f} | {np.nanmin(vals['min_clearance']) * 1000:.1f} | "
            f"{int(np.nansum(vals['collisions']))} | {np.median(vals['compute_ms']):.1f} |")
    return "\n".join(lines) + "\n"


def _plots(out: Path, planned: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 6))
    for k, method in enumerate(METHODS):
        d = [r["results"][method]["duration"] for r in planned]
        j = [max(r["results"][method].get("isj_sent", r["results"][method]["isj"]), 1e-3) for r in planned]
        steps = sum(r["results"][method].get("acc_steps", 0) for r in planned)
        label = method + (" (acceleration steps: jerk unbounded)" if steps else "")
        ax.scatter(d, j, s=14 if steps else 10, label=label, alpha=0.7,
                   facecolors="none" if steps else f"C{k}", edgecolors=f"C{k}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("duration [s]")
    ax.set_ylabel("∫|jerk|² dt of the 1 ms trajectory sent [rad²/s⁵]")
    ax.set_title("jerk against duration, one point per scene (hollow: steps, shown at 1 ms)")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "jerk_vs_duration.png", dpi=100)
    plt.close(fig)
    # joint profiles of one task per method
    name, phases, _ = plan_scene(("shipped", "pick_and_place"))
    if phases is None:
        return
    limits = JointLimits.from_model(default_model())
    fig, axes = plt.subplots(len(METHODS), 2, figsize=(12, 2.2 * len(METHODS)), sharex="col")
    for row_axes, method in zip(axes, METHODS):
        t_off, ts, qs, js = 0.0, [], [], []
        for ph in phases:
            tr = _time(ph, method, limits) or hold(ph.vias[0], 0.0)
            if tr.duration <= 0:
                continue
            s = tr.sample(dt=2e-3)
            ts.append(s.t + t_off)
            qs.append(s.velocity)
            js.append(s.jerk)
            t_off += tr.duration
        t = np.concatenate(ts)
        row_axes[0].plot(t, np.vstack(qs))
        row_axes[1].plot(t, np.vstack(js))
        row_axes[0].set_ylabel(f"{method}\nvelocity [rad/s]", fontsize=8)
        row_axes[1].set_ylabel("jerk [rad/s³]", fontsize=8)
        for a in row_axes:
            a.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("t [s]")
    axes[-1, 1].set_xlabel("t [s]")
    fig.suptitle("pick_and_place: joint velocity and jerk per timing method")
    fig.tight_layout()
    fig.savefig(out / "profiles_pick_and_place.png", dpi=90)
    plt.close(fig)
