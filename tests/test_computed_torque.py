"""The current-mode computed-torque controller on the emulated arm (simulated time:
every figure here is exact and the same on every run)."""

import json

import numpy as np
import pytest

from bob_opt.bench.dynamics_bench import hard_cases, track
from bob_opt.cli import main
from bob_opt.emulator.arm import EmulatedArm
from bob_opt.emulator.config import EmulatorConfig
from bob_opt.hardware import control_table as ct
from bob_opt.model.arm_model import default_model

MODEL = default_model()


def test_current_mode_firmware_gives_goal_current_as_torque():
    model = default_model()
    arm = EmulatedArm(EmulatorConfig(q0=(0.0, -1.0, 0.3, 0.7), gravity=False), model)
    servo = arm.servos[11]
    servo.set("operating_mode", ct.MODE_CURRENT)
    servo.set("torque_enable", 1)
    amps = 0.5
    servo.set("goal_current", model.servo.current_units_from_amps(amps))
    arm.step_physics()
    units = model.servo.current_units_from_amps(amps) * model.servo.current_unit_ma / 1000.0
    assert arm.physics.motor_torque[0] == pytest.approx(units * model.servo.torque_constant, rel=1e-3)
    servo.set("current_limit", model.servo.current_units_from_amps(0.2))
    arm.step_physics()  # the Current Limit caps it
    assert abs(arm.physics.motor_torque[0]) <= 0.2 * model.servo.torque_constant * 1.001


@pytest.mark.slow
@pytest.mark.parametrize("case", ["slow move (0.05 rad/s)", "full reach"])
def test_computed_torque_tracks_the_hard_cases_at_least_as_well_as_the_pid(case):
    traj = hard_cases()[case]
    pid, ctq = track(traj, "velocity-pid"), track(traj, "computed-torque")
    assert "failed" not in pid and "failed" not in ctq, (pid, ctq)
    assert ctq["rms_deg"] <= pid["rms_deg"]
    assert ctq["max_deg"] <= 1.5


@pytest.mark.slow
def test_a_task_timed_to_the_torque_runs_with_computed_torque(tmp_path):
    out = tmp_path / "out"
    code = main(["run", "tasks/square.toml", "--timing", "toppra-torque", "--controller",
                 "computed-torque", "--out", str(out), "--no-plots", "--no-replay"])
    report = json.loads((out / "report.json").read_text())
    assert code == 0 and report["status"] == "ok" and report["timing"] == "toppra-torque"
    assert max(report["tracking_max_deg"]) <= 1.5
    capped = main(["run", "tasks/square.toml", "--plan-only", "--out", str(tmp_path / "capped")])
    assert capped == 0
    planned = json.loads((tmp_path / "capped" / "report.json").read_text())
    assert report["duration_s"] <= 0.6 * planned["duration_s"]


def test_current_mode_starts_from_zero_current_and_stops_weightless():
    """Torque goes on with Goal Current 0 (its default would slam the joint); a stop
    first writes the currents that hold the arm weightless where it is, then brakes it to
    rest in velocity mode."""
    from bob_opt.control import execute
    from bob_opt.control.computed_torque import ComputedTorque
    from bob_opt.control.stop import StopRequest
    from bob_opt.emulator.process import EmulatorProcess
    from bob_opt.errors import Interrupted
    from bob_opt.hardware.bus import BusConfig, DynamixelBus
    from bob_opt.physics.dynamics import ArmDynamics

    traj = hard_cases()["full reach"]
    with EmulatorProcess(EmulatorConfig(q0=tuple(traj.position(0.0)))) as emu:
        bus = DynamixelBus(BusConfig(emu.port, latency=0.003, joint_mode=ct.MODE_CURRENT), MODEL,
                           clock=emu.clock).open()
        try:
            writes = emu.command("writes")
            names = {item.address: item.name for item in ct.ITEMS}
            for dxl_id in bus.joint_ids:
                mine = [names[a] for _, i, a, _, _ in writes if i == dxl_id]
                assert mine.index("goal_current") < mine.index("torque_enable"), mine
            ctl = ComputedTorque(ArmDynamics(bus.model))
            stop = StopRequest()
            clock = bus.clock
            t_stop = clock.now() + 0.3
            original = bus.read_state

            def read_and_maybe_stop():
                state = original()
                if state.t >= t_stop:
                    stop.request()
                return state

            bus.read_state = read_and_maybe_stop
            with pytest.raises(Interrupted):
                execute(bus, traj, computed_torque=ctl, stop=stop)
            bus.read_state = original
            assert bus.last_stop.verified  # Goal Velocity 0 read back from every joint
            state = emu.command("state")
            for i in bus.joint_ids:
                table = state["register"][i]
                assert table[ct.BY_NAME["operating_mode"].address] == ct.MODE_VELOCITY
                assert table[ct.BY_NAME["torque_enable"].address] == 1
            currents = [w for w in emu.command("sync_writes") if w[1] == ct.BY_NAME["goal_current"].address]
            last_hold = np.array([currents[-1][3][i] for i in bus.joint_ids], dtype=float)
            q_stop = bus.read_state().q
            expected = ctl.hold(q_stop) * 1000.0 / bus.units.current_unit_ma
            np.testing.assert_allclose(last_hold, expected, atol=30)  # weightless, then braked
            clock.sleep(0.3)
            q_rest = bus.read_state().q
            clock.sleep(0.3)
            assert np.abs(bus.read_state().q - q_rest).max() < 0.002  # at rest
        finally:
            bus.close()
