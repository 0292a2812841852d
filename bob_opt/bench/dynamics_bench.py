"""``bob bench dynamics``: torque-limited timing and the computed-torque controller.

* Motion time of the moving phases (gripper holds left out) of the shipped tasks and of
  seeded random pick-and-place layouts (``bob bench timing``'s), timed by ``toppra``
  (the hand-set caps), ``toppra-torque``, ``toppra-jerk``, ``topp3`` and ``ruckig``, and each one's
  peak torque as a fraction of stall (the inverse dynamics of the phase, held object
  included).
* Tracking on the emulated arm (**simulated time**: exact, the same on every run),
  velocity PID against computed torque, on the BOB report's two hard cases -- a slow
  move (0.05 rad/s, where dry friction dominates) and a move at full reach (where gravity
  does) -- and on the shipped tasks' phases timed by ``toppra-torque``.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from bob_opt._resources import shipped_task
from bob_opt.bench.task_timing import SHIPPED, plan_scene
from bob_opt.control import ExecutorConfig, execute
from bob_opt.control.computed_torque import ComputedTorque
from bob_opt.control.modes import CONTROLLERS, joint_mode
from bob_opt.emulator import EmulatorConfig
from bob_opt.emulator.process import EmulatorProcess
from bob_opt.errors import BobError
from bob_opt.hardware import control_table as ct
from bob_opt.hardware.bus import BusConfig, DynamixelBus
from bob_opt.model.arm_model import default_model
from bob_opt.physics.dynamics import ArmDynamics, for_phase
from bob_opt.tasks.task import load_task
from bob_opt.timing import time_path
from bob_opt.timing.limits import JointLimits
from bob_opt.timing.plan import moves, time_phase

TIMINGS = ("toppra", "toppra-torque", "toppra-jerk", "topp3", "ruckig")



def hard_cases(model=None) -> dict:
    """The two cases as trajectories: a slow move at 0.05 rad/s, a move at full reach."""
    from bob_opt.timing.limits import JointLimits

    model = model or default_model()
    slow_limits = JointLimits(np.full(4, 0.05), np.full(4, 0.5), np.full(4, 5.0))
    slow = time_path(np.array([[0.0, -0.6, 0.3, 0.3], [0.1, -0.5, 0.2, 0.4]]), "toppra", slow_limits)
    # stretched out forward (q2, q3 ~ 0: the longest lever for gravity), swinging about
    # joint 1 and dipping the shoulder
    reach = time_path(np.array([[-0.6, 0.0, 0.0, 0.0], [0.0, 0.15, -0.1, 0.0], [0.6, 0.0, 0.0, 0.0]]),
                      "toppra", JointLimits.from_model(model))
    return {"slow move (0.05 rad/s)": slow, "full reach": reach}


def track(traj, controller: str, dynamics=None, config: ExecutorConfig | None = None,
          plant: dict | None = None, truth: bool = False) -> dict:
    """Run ``traj`` on a fresh emulated arm (``plant``: a perturbed one, as
    :meth:`Plant.to_dict`) in simulated time; its tracking figures: RMS and max over the
    joints of the read angle's error [deg]. ``dynamics``: what computed torque uses
    (default: the arm model's). ``truth``: also ``true_rms_deg`` / ``true_max_deg``, the
    error of the joints' true angles (the emulator's, after every 1 ms physics step,
    which no encoder quantisation or noise blurs) against the trajectory while it runs."""
    mode = joint_mode(controller)
    q0 = tuple(traj.position(0.0))
    with EmulatorProcess(EmulatorConfig(q0=q0, plant=plant, record_truth=truth)) as emu:
        bus = DynamixelBus(BusConfig(emu.port, latency=0.003, joint_mode=mode), default_model(),
                           clock=emu.clock).open()
        try:
            ctl = ComputedTorque(dynamics or ArmDynamics(bus.model)) if mode == ct.MODE_CURRENT else None
            rec = execute(bus, traj, config, computed_torque=ctl)
        except BobError as exc:
            return {"failed": str(exc)}
        finally:
            bus.close()
        true = emu.command("truth") if truth else None
    rms, worst = rec.tracking()
    out = {"rms_deg": float(np.degrees(rms).max()), "max_deg": float(np.degrees(worst).max()),
           "rate_hz": rec.loop_rate}
    if true is not None:
        t = true["t"] - rec.start  # the trajectory's time of each step
        on = (t >= 0.0) & (t <= rec.duration)
        e = true["q"][on] - traj.position(t[on])
        out["true_rms_deg"] = float(np.degrees(np.sqrt((e**2).mean(axis=0))).max())
        out["true_max_deg"] = float(np.degrees(np.abs(e).max(axis=0)).max())
    return out


def _fmt(f: dict) -> str:
    if "failed" in f:
        return f"failed ({f['failed'][:70]})"
    return f"RMS {f['rms_deg']:.3f} deg, max {f['max_deg']:.3f} deg"


def timing_row(phases, model, tool: str) -> dict:
    """{method: {duration_s, peak_stall}} over the moving phases of one scene."""
    row = {}
    for method in TIMINGS:
        limits = JointLimits.servo(model) if method == "toppra-torque" else JointLimits.from_model(model)
        duration = stall = 0.0
        for ph in phases:
            if not moves(ph):
                continue
            tr = time_phase(ph, method, limits, model=model, tool=tool)
            duration += tr.duration
            dyn = for_phase(model, tool, ph)
            t = np.append(np.arange(0.0, tr.duration, 1e-3), tr.duration)
            smp = tr.sample(t)
            stall = max(stall, float(dyn.stall_ratio(smp.position, smp.velocity, smp.acceleration).max()))
        row[method] = {"duration_s": duration, "peak_stall": stall}
    return row


def _ratios(totals: dict) -> str:
    return (", ".join(f"{m} {totals[m] / totals['toppra']:.3f}x" for m in TIMINGS[1:])
            + f" toppra ({totals['toppra']:.2f} s)")


#: The hard cases' keys in the store, and their labels in the table.
HARD = {"slow": "slow move (0.05 rad/s)", "reach": "full reach"}


@dataclass(frozen=True)
class DynamicsCase:
    """One case of the bench, a unit of :func:`bob_opt.bench.sweep.run_cases`:

    * ``("timing", task)`` or ``("timing", "random", index, seed)``: :func:`timing_row`
      of a shipped task or of a random layout;
    * ``("hard", "slow" | "reach", controller)``: :func:`track` of a hard case;
    * ``("task", task, controller)``: the worst :func:`track` over a shipped task's
      moving phases timed by toppra-torque.
    """

    part: tuple

    @property
    def key(self) -> str:
        return "/".join(str(p) for p in self.part)


@lru_cache(maxsize=4)
def _shipped(name: str):
    """A shipped task's plan (kept per process: the timing and tracking cases share it)."""
    return load_task(shipped_task(name), default_model()).plan()


def run_case(case: DynamicsCase) -> dict:
    """One case's record (JSON-ready; the same on every run and every machine)."""
    kind, *rest = case.part
    model = default_model()
    if kind == "timing" and rest[0] == "random":
        name, phases, why = plan_scene(("random", rest[1], rest[2]))
        if phases is None:
            return {"key": case.key, "status": "unplannable", "scene": name, "why": why}
        return {"key": case.key, "status": "ok", "scene": name,
                "row": timing_row(phases, model, "standard")}
    if kind == "timing":
        plan = _shipped(rest[0])
        return {"key": case.key, "status": "ok", "scene": rest[0],
                "row": timing_row(plan.phases, model, plan.tool)}
    if kind == "hard":
        return {"key": case.key, "status": "ok", "figures": track(hard_cases(model)[HARD[rest[0]]], rest[1])}
    if kind == "task":
        plan = _shipped(rest[0])
        worst: dict[str, Any] = {"rms_deg": 0.0, "max_deg": 0.0}
        for ph, tr in zip(plan.phases, plan.time("toppra-torque").trajectories):
            if not moves(ph):
                continue
            f = track(tr, rest[1])  # the emulated arm alone: no cube in its fingers
            if "failed" in f:
                worst = {"failed": f"{ph.name}: {f['failed']}"}
                break
            worst = {k: max(worst[k], f[k]) for k in worst}
        return {"key": case.key, "status": "ok", "figures": worst}
    raise ValueError(f"unknown case {case.key!r}")


def cases(tasks: bool = True, n_random: int = 100, seed: int = 0,
          shipped: tuple[str, ...] = SHIPPED) -> list[DynamicsCase]:
    """The bench's cases. Some random layouts cannot be planned, so candidates are drawn
    until ``n_random`` of them plan, the first ones in index order (as ``bob bench
    timing`` does)."""
    todo = [DynamicsCase(("timing", name)) for name in shipped]
    if n_random:
        todo += [DynamicsCase(("timing", "random", i, seed)) for i in range(int(n_random * 1.3) + 4)]
    todo += [DynamicsCase(("hard", h, c)) for h in HARD for c in CONTROLLERS]
    if tasks:
        todo += [DynamicsCase(("task", name, c)) for name in shipped for c in CONTROLLERS]
    return todo


def _stderr(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def run(tasks: bool = True, n_random: int = 100, seed: int = 0,
        out: str | Path = "out/bench_dynamics", jobs: int = 1, ray: str | None = None,
        echo=print, shipped: tuple[str, ...] = SHIPPED) -> dict:
    """The bench: every case of :func:`cases` stored in ``out/cases.jsonl`` as it
    finishes (serially, on ``jobs`` processes or on Ray; a rerun computes only the
    missing ones), the sorted records in ``out/results.jsonl``, and the tables."""
    from bob_opt.bench.sweep import run_cases, write_results

    out = Path(out)
    records = run_cases(cases(tasks, n_random, seed, shipped), run_case, out / "cases.jsonl", jobs, ray,
                        _stderr)
    write_results(records, out / "results.jsonl")
    by_key = {r["key"]: r for r in records}
    failed = [r for r in records if r.get("status") == "error"]
    figures: dict = {"timing": {}, "random": {}, "hard": {}, "tasks": {}}
    echo("motion time of the moving phases [s] and peak torque / stall:")
    totals = {m: 0.0 for m in TIMINGS}
    for name in shipped:
        rec = by_key[f"timing/{name}"]
        if "row" not in rec:
            echo(f"  {name:15s} failed: {rec.get('error')}")
            continue
        row = figures["timing"][name] = rec["row"]
        for method in TIMINGS:
            totals[method] += row[method]["duration_s"]
        echo(f"  {name:15s} " + "  ".join(f"{m} {row[m]['duration_s']:6.2f} s "
                                         f"({row[m]['peak_stall']:.0%})" for m in TIMINGS))
    if totals["toppra"] > 0:
        echo(f"  all shipped: {_ratios(totals)} (target: toppra-torque <= 0.6x; a jerk-limited "
             f"method within 1.2x of the time-optimal)")
    figures["totals"] = totals
    randoms = [r for r in records if r["key"].startswith("timing/random/")]
    planned = [r for r in randoms if "row" in r][:n_random]
    if n_random and planned:
        rtot = {m: sum(r["row"][m]["duration_s"] for r in planned) for m in TIMINGS}
        med = {m: float(np.median([r["row"][m]["duration_s"] / r["row"]["toppra"]["duration_s"]
                                   for r in planned])) for m in TIMINGS}
        stalls = [r["row"]["toppra-torque"]["peak_stall"] for r in planned]
        figures["random"] = {r["scene"]: r["row"] for r in planned}
        figures["random_totals"] = rtot
        skipped = sum(r.get("status") == "unplannable" for r in randoms[: randoms.index(planned[-1]) + 1])
        echo(f"  {len(planned)} random layouts (seed {seed}; {skipped} drawn layouts did not "
             f"plan): total {_ratios(rtot)}; median per layout: "
             + ", ".join(f"{m} {med[m]:.2f}x" for m in TIMINGS[1:])
             + f"; toppra-torque peak torque {min(stalls):.0%}-{max(stalls):.0%} of stall")
    if n_random and len(planned) < n_random:
        echo(f"  only {len(planned)} of the requested {n_random} random layouts could be planned")
    echo("tracking on the emulated arm (simulated time), velocity PID vs computed torque:")
    groups = [("hard", h, HARD[h]) for h in HARD]
    if tasks:
        groups += [("task", name, f"{name} (toppra-torque)") for name in shipped]
    for kind, name, label in groups:
        got = {c: by_key[f"{kind}/{name}/{c}"].get("figures")
               or {"failed": by_key[f"{kind}/{name}/{c}"].get("error", "no record")}
               for c in CONTROLLERS}
        figures["hard" if kind == "hard" else "tasks"][label if kind == "hard" else name] = got
        echo(f"  {label:24s} " + "; ".join(f"{c}: {_fmt(f)}" for c, f in got.items()))
    if failed:
        echo(f"  {len(failed)} case(s) raised an error (in {out / 'cases.jsonl'}; a rerun tries "
             f"them again): " + ", ".join(r["key"] for r in failed))
    echo(f"wrote {out / 'results.jsonl'}")
    figures["failed"] = [r["key"] for r in failed]
    return figures
