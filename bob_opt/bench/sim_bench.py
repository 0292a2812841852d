"""``bob bench sim``: the emulated arm's physics, timed on this machine.

Per shipped task, on its own scene: the wall time of one MuJoCo step, of one emulator
step (1 ms of the emulator's clock: the five servos' firmware, the motor model, the
MuJoCo steps in it and the judges' bookkeeping), against the 1 ms that step stands for
in real-time mode and the servos' Return Delay Time; then the task run on the emulated
arm in simulated time, and its real-time factor (simulated seconds per wall second).
Medians over blocks of steps, measured in one run; wall-clock figures, not for tests.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from bob_opt._resources import shipped_task
from bob_opt.bench.task_timing import SHIPPED
from bob_opt.emulator import EmulatorConfig
from bob_opt.emulator.arm import EmulatedArm
from bob_opt.hardware import control_table as ct
from bob_opt.tasks.task import load_task

BLOCK = 100  # steps per timed block


def _per_step(step, n: int) -> tuple[float, float]:
    """Median and 95th percentile [s] per step over blocks of BLOCK steps."""
    blocks = []
    for _ in range(max(1, n // BLOCK)):
        t0 = time.perf_counter()
        for _ in range(BLOCK):
            step()
        blocks.append((time.perf_counter() - t0) / BLOCK)
    return float(np.median(blocks)), float(np.percentile(blocks, 95))


def run(steps: int = 5000) -> list[dict]:
    import mujoco

    rows: list[dict[str, Any]] = []
    delay = ct.BY_NAME["return_delay_time"].default * ct.RETURN_DELAY_UNIT
    print(f"{'task':16} {'bodies':>6} {'geoms':>5} {'mj_step':>9} {'emulator step':>14} "
          f"{'of 1 ms':>7} {'p95':>8} {'run':>14} {'real-time factor':>17}")
    for name in SHIPPED:
        task = load_task(shipped_task(name))
        plan = task.plan()
        q0 = tuple(plan.phases[0].vias[0])
        arm = EmulatedArm(EmulatorConfig(q0=q0, scene=plan.scene.spec()), plan.model)
        for s in arm.servos.values():  # torque on, holding where it stands
            s.set("torque_enable", 1)
        physics = arm.physics
        mj_med, _ = _per_step(lambda: mujoco.mj_step(physics.mj, physics.data), steps)
        emu_med, emu_p95 = _per_step(arm.step_physics, steps)
        verified = plan.time(task.timing).verify()
        result = verified.execute(emulator_config=EmulatorConfig(q0=q0, scene=plan.scene.spec()),
                                  progress=False)
        rtf = result.realtime_factor or 0.0
        row = {"task": name, "bodies": int(physics.mj.nbody), "geoms": int(physics.mj.ngeom),
               "mj_step_s": mj_med, "emulator_step_s": emu_med, "emulator_step_p95_s": emu_p95,
               "motion_s": result.motion_time, "wall_s": result.wall_time, "realtime_factor": rtf,
               "status": result.status}
        rows.append(row)
        print(f"{name:16} {row['bodies']:6d} {row['geoms']:5d} {mj_med * 1e6:7.1f} us "
              f"{emu_med * 1e6:11.1f} us {emu_med / 1e-3:6.1%} {emu_p95 * 1e6:6.1f} us "
              f"{result.motion_time:5.1f} s/{result.wall_time:5.1f} s {rtf:16.2f}x")
    worst = max(r["emulator_step_p95_s"] for r in rows)
    print(f"\nreal-time mode: the slowest emulator step (p95 {worst * 1e6:.0f} us) takes "
          f"{worst / 1e-3:.0%} of the 1 ms it stands for; the servos' Return Delay Time is "
          f"{delay * 1e6:.0f} us, and a reply waits for the step it falls in")
    substeps = int(round(1e-3 / physics.mj.opt.timestep))
    print(f"emulator step: five servos' firmware and motor model, {substeps} MuJoCo steps, "
          f"contact bookkeeping (wall clock, medians of blocks of {BLOCK} steps, this machine)")
    return rows
