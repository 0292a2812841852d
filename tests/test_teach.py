"""Gravity compensation and teaching by hand, on the emulated arm in simulated time."""

import numpy as np

from bob_opt.control.teach import hold_weightless, task_fragment, waypoint
from bob_opt.emulator import EmulatorConfig
from bob_opt.emulator.process import EmulatorProcess
from bob_opt.hardware import control_table as ct
from bob_opt.hardware.bus import BusConfig, DynamixelBus
from bob_opt.kinematics.forward import forward_kinematics
from bob_opt.model.arm_model import default_model
from bob_opt.physics.dynamics import ArmDynamics

MODEL = default_model()

Q0 = (0.0, -0.6, 0.3, 0.5)


def test_a_push_moves_the_weightless_arm_which_then_stays_where_it_was_let_go():
    """1 N on the tip for 0.5 s: the arm follows; 0.8 s after the hand lets go the tip
    is within 2 mm of where it was let go."""
    with EmulatorProcess(EmulatorConfig(q0=Q0)) as emu:
        bus = DynamixelBus(BusConfig(emu.port, latency=0.003, joint_mode=ct.MODE_CURRENT), MODEL,
                           clock=emu.clock).open()
        dyn = ArmDynamics(bus.model)
        tips = {}

        def on_cycle(t, q):
            if "push" not in tips and t > 0.2:
                emu.command("push", [0.0, 1.0, 0.0], 0.0, 0.5)
                tips["push"] = (t, forward_kinematics(q)[:3, 3])
            elif "push" in tips and "release" not in tips and t >= tips["push"][0] + 0.5:
                tips["release"] = (t, forward_kinematics(q)[:3, 3])

        try:
            q_end = hold_weightless(bus, dyn, lambda t, q: t > 2.0, on_cycle=on_cycle)
        finally:
            bus.close()
    start, release = tips["push"][1], tips["release"][1]
    end = forward_kinematics(q_end)[:3, 3]
    assert np.linalg.norm(release - start) > 0.003  # the arm followed the hand (5.8 mm)
    assert np.linalg.norm(end - release) < 0.002  # and stayed where it was let go
    assert release[1] > start[1]  # pushed along +y


def test_held_weightless_without_a_hand_the_arm_stays_put():
    with EmulatorProcess(EmulatorConfig(q0=Q0)) as emu:
        bus = DynamixelBus(BusConfig(emu.port, latency=0.003, joint_mode=ct.MODE_CURRENT), MODEL,
                           clock=emu.clock).open()
        try:
            q_end = hold_weightless(bus, ArmDynamics(bus.model), lambda t, q: t > 1.0)
        finally:
            bus.close()
    assert np.linalg.norm(forward_kinematics(q_end)[:3, 3] - forward_kinematics(np.array(Q0))[:3, 3]) < 0.002


def test_waypoints_become_a_task_fragment():
    import tomllib

    from bob_opt.model.arm_model import default_model

    w = waypoint(np.array(Q0), "standard", default_model())
    text = task_fragment([w, w], "standard")
    parsed = tomllib.loads(text)
    assert len(parsed["waypoints"]) == 2
    assert abs(parsed["waypoints"][0]["x"] - w["x"]) < 1e-4
    assert abs(parsed["waypoints"][0]["pitch_deg"] - np.degrees(sum(Q0[1:]))) < 0.1


def test_bob_teach_records_a_waypoint_per_enter(tmp_path):
    import subprocess
    import sys
    import tomllib

    out = tmp_path / "taught.toml"
    done = subprocess.run([sys.executable, "-m", "bob_opt.cli", "teach", "--out", str(out)],
                          input="\n\nq\n", capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr
    waypoints = tomllib.loads(out.read_text())["waypoints"]
    assert len(waypoints) == 2 and all(set(w) == {"x", "y", "z", "pitch_deg"} for w in waypoints)
