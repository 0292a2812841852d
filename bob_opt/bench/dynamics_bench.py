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

from typing import Any

import numpy as np

from bob_opt.bench.task_timing import SHIPPED, TASKS_DIR, plan_scene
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


def track(traj, controller: str, dynamics=None, config: ExecutorConfig | None = None) -> dict:
    """Run ``traj`` on a fresh emulated arm in simulated time; its tracking figures."""
    mode = joint_mode(controller)
    q0 = tuple(traj.position(0.0))
    with EmulatorProcess(EmulatorConfig(q0=q0)) as emu:
        bus = DynamixelBus(BusConfig(emu.port, latency=0.003, joint_mode=mode), clock=emu.clock).open()
        try:
            ctl = ComputedTorque(dynamics or ArmDynamics(bus.model)) if mode == ct.MODE_CURRENT else None
            rec = execute(bus, traj, config, computed_torque=ctl)
        except BobError as exc:
            return {"failed": str(exc)}
        finally:
            bus.close()
    rms, worst = rec.tracking()
    return {"rms_deg": float(np.degrees(rms).max()), "max_deg": float(np.degrees(worst).max()),
            "rate_hz": rec.loop_rate}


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


def run(tasks: bool = True, n_random: int = 100, seed: int = 0) -> dict:
    model = default_model()
    figures: dict = {"timing": {}, "random": {}, "hard": {}, "tasks": {}}
    print("motion time of the moving phases [s] and peak torque / stall:")
    totals = {m: 0.0 for m in TIMINGS}
    plans = {}
    for name in SHIPPED:
        plan = load_task(TASKS_DIR / f"{name}.toml", model).plan()
        plans[name] = plan
        row = timing_row(plan.phases, model, plan.tool)
        for method in TIMINGS:
            totals[method] += row[method]["duration_s"]
        figures["timing"][name] = row
        print(f"  {name:15s} " + "  ".join(f"{m} {r['duration_s']:6.2f} s ({r['peak_stall']:.0%})"
                                          for m, r in row.items()))
    print(f"  all shipped: {_ratios(totals)} (target: toppra-torque <= 0.6x; a jerk-limited "
          f"method within 1.2x of the time-optimal)")
    figures["totals"] = totals
    if n_random:
        rtot = {m: 0.0 for m in TIMINGS}
        per_scene: list[dict[str, float]] = []
        stalls: list[float] = []
        skipped, index = 0, 0
        while len(per_scene) < n_random and index < int(n_random * 1.3) + 4:
            name, phases, _ = plan_scene(("random", index, seed))
            index += 1
            if phases is None:
                skipped += 1
                continue
            row = timing_row(phases, model, "standard")
            figures["random"][name] = row
            per_scene.append({m: row[m]["duration_s"] / row["toppra"]["duration_s"] for m in TIMINGS})
            stalls.append(row["toppra-torque"]["peak_stall"])
            for m in TIMINGS:
                rtot[m] += row[m]["duration_s"]
        med = {m: float(np.median([r[m] for r in per_scene])) for m in TIMINGS}
        figures["random_totals"] = rtot
        print(f"  {len(per_scene)} random layouts (seed {seed}; {skipped} drawn layouts did not "
              f"plan): total {_ratios(rtot)}; median per layout: "
              + ", ".join(f"{m} {med[m]:.2f}x" for m in TIMINGS[1:])
              + f"; toppra-torque peak torque {min(stalls):.0%}-{max(stalls):.0%} of stall")
    print("tracking on the emulated arm (simulated time), velocity PID vs computed torque:")
    for case, traj in hard_cases(model).items():
        figures["hard"][case] = {c: track(traj, c) for c in CONTROLLERS}
        print(f"  {case:24s} " + "; ".join(f"{c}: {_fmt(f)}" for c, f in figures["hard"][case].items()))
    if tasks:
        for name, plan in plans.items():
            timed = plan.time("toppra-torque")
            out = {}
            for c in CONTROLLERS:
                worst: dict[str, Any] = {"rms_deg": 0.0, "max_deg": 0.0}
                for ph, tr in zip(plan.phases, timed.trajectories):
                    if not moves(ph):
                        continue
                    f = track(tr, c)  # the emulated arm alone: no cube in its fingers
                    if "failed" in f:
                        worst = {"failed": f"{ph.name}: {f['failed']}"}
                        break
                    worst = {k: max(worst[k], f[k]) for k in worst}
                out[c] = worst
            figures["tasks"][name] = out
            print(f"  {name + ' (toppra-torque)':24s} " + "; ".join(f"{c}: {_fmt(f)}" for c, f in out.items()))
    return figures

