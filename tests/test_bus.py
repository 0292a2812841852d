"""The bus and the executor against the emulated arm, through dynamixel-sdk.

In simulated time (the default), so every figure asserted here is exact and the same on
a busy machine as on an idle one. The few real-time tests assert fault handling with
wide margins only."""

import numpy as np
import pytest

from bob_opt.control import ExecutorConfig, execute
from bob_opt.emulator import EmulatorConfig
from bob_opt.emulator.process import EmulatorProcess
from bob_opt.errors import BusError, HardwareError, TrackingError
from bob_opt.hardware import control_table as ct
from bob_opt.hardware.bus import BusConfig, DynamixelBus
from bob_opt.model.arm_model import default_model
from bob_opt.timing import time_path

MODEL = default_model()

IDS = (11, 12, 13, 14, 15)


def _bus(emu, **kw):
    return DynamixelBus(BusConfig(emu.port, latency=0.003, **kw), MODEL, clock=emu.clock).open()


def reference_move(q0, scale=1.0):
    vias = np.array([q0, q0 + scale * np.array([0.6, 0.4, 0.2, 0.3]),
                     q0 + scale * np.array([-0.3, 0.8, -0.1, 0.5]), q0])
    return time_path(vias, "ruckig")


def _max_commanded(emu, since=0):
    vals = [abs(v) for _, addr, _, d in emu.command("sync_writes")[since:] if addr == 104
            for v in d.values()]
    return max(vals, default=0) * 0.229 * 2 * np.pi / 60


def test_startup_configures_the_servos():
    with EmulatorProcess() as emu:
        bus = _bus(emu)
        regs = emu.command("state")["register"]
        for i in IDS:
            # the joints' Bus Watchdog armed (100 ms); the gripper's off: it is fed only
            # when its goal changes, and holds its goal in position mode
            assert regs[i][64] == 1 and regs[i][9] == 0 and regs[i][98] == (5 if i != 15 else 0)
            assert regs[i][11] == (1 if i != 15 else ct.MODE_CURRENT_POSITION)
        bus.close()
        regs = emu.command("state")["register"]
        assert all(regs[i][64] == 1 for i in IDS)  # torque held by default


def test_wire_limits_count_the_bytes_the_sdk_really_moves():
    """The bench's wire-limited rates, the denominators of its loop-rate figures, from
    the bytes the bus actually writes and reads in a cycle."""
    from bob_opt.bench.bus_bench import report_cycle, report_wire_limited_rate, wire_limited_rate

    with EmulatorProcess() as emu:
        bus = _bus(emu)
        moved = [0]
        write, read = bus.port.writePort, bus.port.readPort
        bus.port.writePort = lambda packet: moved.__setitem__(0, moved[0] + len(packet)) or write(packet)

        def counting_read(length):
            data = read(length)
            moved[0] += len(data)
            return data

        bus.port.readPort = counting_read
        bus.read_state()
        bus.write_velocities([0.0] * 4)
        assert moved[0] * 10 == pytest.approx(1_000_000 / wire_limited_rate(4, 1_000_000))
        moved[0] = 0
        report_cycle(bus)
        assert moved[0] * 10 == pytest.approx(1_000_000 / report_wire_limited_rate(4, 1_000_000))
        bus.close()


def test_simulated_cycle_is_the_modelled_one():
    """In simulated time one cycle (sync write, sync read of four) takes exactly its
    modelled time: host overhead, then the bytes on the wire."""
    config = EmulatorConfig()
    with EmulatorProcess(config) as emu:
        bus = _bus(emu)
        bus.read_state()
        t = []
        for _ in range(10):
            t.append(bus.read_state().t)
            bus.write_velocities([0.0] * 4)
        bus.close()
    wire = ((14 + 5 * 4) + (14 + 4) + 4 * (11 + 8)) * 10 / config.baud
    # t is when each read began (the last reply before it was in); the first interval
    # holds no sync write
    np.testing.assert_allclose(np.diff(t)[1:], config.host_overhead + wire, rtol=0, atol=1e-12)


def test_release_on_close():
    with EmulatorProcess() as emu:
        _bus(emu, torque_on_close="release").close()
        assert emu.command("state")["torque"] == [False] * 5


def test_trajectory_tracks_within_target():
    with EmulatorProcess() as emu:
        bus = _bus(emu)
        traj = reference_move(bus.read_state().q, 0.6)
        rec = execute(bus, traj)
        rms, worst = rec.tracking()
        assert np.degrees(rms).max() <= 0.5 and np.degrees(worst).max() <= 1.5
        assert not rec.stale.any() and rec.overruns == 0
        assert rec.t[-1] >= traj.duration
        bus.close()


def test_start_tolerance_refuses_without_motion():
    with EmulatorProcess() as emu:
        bus = _bus(emu)
        q = bus.read_state().q
        traj = time_path(np.array([q + [0.2, 0, 0, 0], q + [0.4, 0, 0, 0]]), "toppra")
        n_writes = len(emu.command("sync_writes"))
        with pytest.raises(TrackingError) as exc:
            execute(bus, traj)
        assert exc.value.kind == "start" and exc.value.joint == 1
        writes = emu.command("sync_writes")[n_writes:]
        assert all(v == 0 for _, addr, _, vals in writes if addr == 104 for v in vals.values())
        bus.close()


@pytest.mark.parametrize("realtime", [False, True], ids=["simulated", "realtime"])
def test_overload_raises_hardware_error_and_stops(realtime):
    # in real time, wide margins: this machine's scheduler may stall either process
    loose = ExecutorConfig(path_tolerance=3.0, goal_tolerance=3.0) if realtime else None
    with EmulatorProcess(EmulatorConfig(realtime=realtime)) as emu:
        bus = _bus(emu, hold_window=2.0, watchdog=0.0) if realtime else _bus(emu)
        traj = reference_move(bus.read_state().q, 0.5)
        emu.command("overload", 13, 0.3)
        with pytest.raises(HardwareError) as exc:
            execute(bus, traj, loose)
        assert exc.value.servo == 13 and "overload" in str(exc.value)
        assert exc.value.bits == 1 << ct.HW_OVERLOAD
        state = emu.command("state")
        assert state["torque"][2] is False  # the servo shut itself down
        last = emu.command("sync_writes")[-1]
        assert last[1] == 104 and all(v == 0 for v in last[3].values())  # safe stop
        bus.close()


def test_silent_servo_is_held_then_bus_error():
    with EmulatorProcess() as emu:
        bus = _bus(emu)
        traj = reference_move(bus.read_state().q, 0.3)
        v_max = float(np.abs(traj.sample().velocity).max())
        emu.command("silent", 12, 0.4)
        with pytest.raises(BusError) as exc:
            execute(bus, traj)
        assert exc.value.servo == 12 and "servo 12" in str(exc.value)
        # never commanded from a zero-filled read (which would read as -pi rad)
        assert _max_commanded(emu) < v_max + 1.0
        last = emu.command("sync_writes")[-1]
        assert all(v == 0 for v in last[3].values())
        bus.close()


@pytest.mark.parametrize("fault", ["drop_rate", "crc_rate"])
def test_lossy_bus_never_commands_from_failed_reads(fault):
    with EmulatorProcess(EmulatorConfig(**{fault: 0.05, "seed": 3})) as emu:
        bus = _bus(emu)
        traj = reference_move(bus.read_state().q, 0.3)
        v_max = float(np.abs(traj.sample().velocity).max())
        rec = execute(bus, traj, ExecutorConfig(path_tolerance=0.3))
        assert rec.stale.any()  # some reads failed and the last good state stood in
        assert bus.failed_reads > 0
        assert _max_commanded(emu) < v_max + 1.0
        bus.close()


def test_port_vanishing_is_a_bus_error():
    with EmulatorProcess() as emu:
        bus = _bus(emu)
        traj = reference_move(bus.read_state().q, 0.3)
        emu.command("vanish", 0.3)
        with pytest.raises(BusError):
            execute(bus, traj)


@pytest.mark.parametrize("realtime", [False, True], ids=["simulated", "realtime"])
def test_watchdog_stops_a_silent_host_and_is_rearmed(realtime):
    with EmulatorProcess(EmulatorConfig(realtime=realtime)) as emu:
        bus = _bus(emu)
        bus.read_state()
        bus.write_velocities([0.5, 0, 0, 0])
        bus.clock.sleep(0.3)  # host silent for longer than the 100 ms watchdog
        state = emu.command("state")
        assert state["watchdog"][11] == 255 and abs(state["v"][0]) < 0.05
        bus.arm_watchdog()
        assert emu.command("state")["watchdog"][11] == 5
        bus.close()


@pytest.mark.parametrize("realtime", [False, True], ids=["simulated", "realtime"])
def test_a_late_reply_is_never_taken_for_the_next_question(realtime):
    """Servo 12 answers a read of Present Position 12 ms late, after its ~8 ms timeout,
    holding the line meanwhile. The next questions to it (its Hardware Error Status, one
    byte) must get their own answer or a failure -- never the first byte of the late
    position (0xC4 here)."""
    import dynamixel_sdk as sdk

    with EmulatorProcess(EmulatorConfig(realtime=realtime)) as emu:
        bus = _bus(emu)
        emu.command("set_q", [0.0, 0.3, 0.0, 0.0])  # Present Position 2244 = 0x08C4
        bus.clock.sleep(0.01)
        ph, port = bus.packet, bus.port
        assert ph.read4ByteTxRx(port, 12, 132)[1] == sdk.COMM_SUCCESS
        emu.command("late", 12, 0.012)
        value, result, _ = ph.read4ByteTxRx(port, 12, 132)
        if realtime:  # a host the scheduler holds back may see the late reply in time
            assert result == sdk.COMM_RX_TIMEOUT or (result == sdk.COMM_SUCCESS and value == 2244)
        else:
            assert result == sdk.COMM_RX_TIMEOUT
        answers = [ph.read1ByteTxRx(port, 12, 70) for _ in range(5)]
        for value, result, _ in answers:
            assert result != sdk.COMM_SUCCESS or value == 0, answers
        assert answers[-1][:2] == (0, sdk.COMM_SUCCESS), answers
        if not realtime:  # the quiet line takes the late reply in before the next question
            assert [a[:2] for a in answers] == [(0, sdk.COMM_SUCCESS)] * 5
        state = bus.read_state()
        assert not state.stale and state.q[1] == pytest.approx(0.3, abs=0.02)
        bus.close()


def test_without_the_quiet_line_the_late_reply_would_be_taken(monkeypatch):
    """The same late reply, with the bus's defences (the quiet line and the length check)
    switched off: the SDK takes the late position's first byte as the answer. This is
    the failure the defences exist for."""
    import dynamixel_sdk as sdk
    from dynamixel_sdk.protocol2_packet_handler import Protocol2PacketHandler

    from bob_opt.hardware.clock import SimulatedClock

    monkeypatch.setattr(SimulatedClock, "expect_stale", lambda self: None)
    with EmulatorProcess() as emu:
        bus = _bus(emu)
        emu.command("set_q", [0.0, 0.3, 0.0, 0.0])
        bus.clock.sleep(0.01)
        port, plain = bus.port, Protocol2PacketHandler()
        emu.command("late", 12, 0.012)
        assert plain.read4ByteTxRx(port, 12, 132)[1] == sdk.COMM_RX_TIMEOUT
        bus.clock._stale = False  # forget the timeout: no quiet line
        value, result, _ = plain.read1ByteTxRx(port, 12, 70)
        assert result == sdk.COMM_SUCCESS and value in (0xC3, 0xC4, 0xC5)  # not its answer, 0
        bus.close()


def test_wrong_model_and_missing_port():
    with pytest.raises(BusError, match="cannot open"):
        DynamixelBus(BusConfig("/dev/does-not-exist"), MODEL).open()


# ----------------------------------------------------------------- start-up


def _single_writes(emu, since=0):
    return [(i, addr) for _, i, addr, _, _ in emu.command("writes")[since:]]


def test_a_second_open_writes_nothing_and_never_drops_torque():
    with EmulatorProcess() as emu:
        _bus(emu).close()
        first = emu.command("writes")
        assert (15, ct.BY_NAME["current_limit"].address) in [(i, a) for _, i, a, _, _ in first]
        n_sync = len(emu.command("sync_writes"))
        bus = _bus(emu)
        assert _single_writes(emu, len(first)) == []  # settings, watchdog, torque all as needed
        assert [w for w in emu.command("sync_writes")[n_sync:] if w[1] == 98] == []
        assert bus.settings_written == []
        bus.close()


def test_an_eeprom_change_turns_torque_off_on_that_servo_only():
    with EmulatorProcess() as emu:
        _bus(emu).close()
        emu.command("set_register", 13, "return_delay_time", 250)
        n = len(emu.command("writes"))
        bus = _bus(emu)
        torque, delay = ct.BY_NAME["torque_enable"].address, ct.BY_NAME["return_delay_time"].address
        assert _single_writes(emu, n) == [(13, torque), (13, delay), (13, torque)]
        assert bus.settings_written == [(13, "return_delay_time", 0)]
        bus.close()


@pytest.mark.parametrize("register, value, needed", [
    ("velocity_limit", 100, ">= 200"), ("drive_mode", 1, "bit 0"), ("homing_offset", 40, "0")])
def test_a_servo_setting_that_breaks_the_model_refuses_before_anything_moves(register, value, needed):
    from bob_opt.errors import ServoSettingError

    with EmulatorProcess() as emu:
        emu.command("set_register", 12, register, value)
        with pytest.raises(ServoSettingError) as exc:
            _bus(emu)
        assert (exc.value.servo, exc.value.register, exc.value.found) == (12, register, value)
        message = str(exc.value)
        assert "servo 12" in message and needed in message and "--configure" in message
        assert emu.command("writes") == []  # nothing written, torque never on
        bus = _bus(emu, configure=True)
        assert (12, register) in [(i, r) for i, r, _ in bus.settings_written]
        regs = emu.command("state")["register"]
        item = ct.BY_NAME[register]
        raw = int.from_bytes(regs[12][item.address:item.address + item.size], "little", signed=item.signed)
        assert raw == {"velocity_limit": 200, "drive_mode": 0, "homing_offset": 0}[register]
        bus.close()


def test_a_latched_hardware_error_is_found_at_start_up():
    with EmulatorProcess() as emu:
        emu.command("overload", 14, 0.0)
        emu.clock.sleep(0.01)
        with pytest.raises(HardwareError) as exc:
            _bus(emu)
        assert exc.value.servo == 14 and "overload" in str(exc.value)
        assert emu.command("state")["torque"][3] is False


def test_the_adapter_latency_timer_is_read_warned_about_and_used(tmp_path, monkeypatch, caplog):
    from bob_opt.hardware import settings as bus_module

    sysfs = tmp_path / "devices"
    (sysfs / "ttyUSB0").mkdir(parents=True)
    (sysfs / "ttyUSB0" / "latency_timer").write_text("16\n")
    port = tmp_path / "robot-arm"
    port.symlink_to(tmp_path / "ttyUSB0")  # a udev-style name for the adapter
    monkeypatch.setattr(bus_module, "SYSFS_USB_SERIAL", str(sysfs))
    assert bus_module.adapter_latency(str(port)) == 0.016
    with caplog.at_level("WARNING"):
        bus = DynamixelBus(BusConfig(str(port)), MODEL)
    assert bus.latency == 0.016 and bus.port.latency_ms == 16.0
    assert "echo 1 | sudo tee" in caplog.text and "ttyUSB0/latency_timer" in caplog.text
    (sysfs / "ttyUSB0" / "latency_timer").write_text("1\n")
    caplog.clear()
    with caplog.at_level("WARNING"):
        assert DynamixelBus(BusConfig(str(port)), MODEL).latency == 0.001
    assert caplog.text == ""
    assert DynamixelBus(BusConfig("/dev/pts/999"), MODEL).latency == bus_module.DEFAULT_LATENCY


# ----------------------------------------------------------------- Fast Sync Read and the gripper


def test_fast_sync_read_gives_the_same_state_and_fewer_bytes():
    from bob_opt.bench.bus_bench import fast_wire_limited_rate

    with EmulatorProcess() as emu:
        emu.command("set_q", [0.3, -0.4, 0.5, -0.6])
        slow, fast = _bus(emu), None
        a = slow.read_state()
        slow.close()
        fast = _bus(emu, fast_sync_read=True)
        moved = [0]
        write, read = fast.port.writePort, fast.port.readPort
        fast.port.writePort = lambda packet: moved.__setitem__(0, moved[0] + len(packet)) or write(packet)
        fast.port.readPort = lambda n: (lambda d: moved.__setitem__(0, moved[0] + len(d)) or d)(read(n))
        b = fast.read_state()
        fast.write_velocities([0.0] * 4)
        np.testing.assert_allclose(b.q, a.q, atol=2e-3)
        assert moved[0] * 10 == pytest.approx(1_000_000 / fast_wire_limited_rate(4, 1_000_000))
        fast.close()


@pytest.mark.parametrize("fault, rate", [("drop_rate", 0.03), ("crc_rate", 0.15)])
def test_fast_sync_read_never_commands_from_failed_reads(fault, rate):
    # (one packet for all: a drop draw per servo, one CRC draw per packet)
    with EmulatorProcess(EmulatorConfig(**{fault: rate, "seed": 2})) as emu:
        bus = _bus(emu, fast_sync_read=True)
        traj = reference_move(bus.read_state().q, 0.3)
        v_max = float(np.abs(traj.sample().velocity).max())
        rec = execute(bus, traj, ExecutorConfig(path_tolerance=0.3))
        assert rec.stale.any() and bus.failed_reads > 0
        assert _max_commanded(emu) < v_max + 1.0
        bus.close()


def test_fast_sync_read_sees_the_alert_bit():
    with EmulatorProcess() as emu:
        bus = _bus(emu, fast_sync_read=True)
        traj = reference_move(bus.read_state().q, 0.5)
        emu.command("overload", 12, 0.3)
        with pytest.raises(HardwareError) as exc:
            execute(bus, traj)
        assert exc.value.servo == 12 and exc.value.record is not None
        bus.close()


def _cube_between_the_fingers(edge=0.025):
    """A scene with a cube standing where the fingers close at the rest pose (tool axis
    level): on a holder just tall enough."""
    from bob_opt.kinematics.forward import forward_kinematics
    from bob_opt.model.arm_model import default_model
    from bob_opt.scene.scene import Scene

    model = default_model()
    tip = forward_kinematics(np.array(model.rest_pose), "standard")[:3, 3]
    scene = Scene("standard", model)
    scene.add_holder("stand", tip[0], tip[1], height=tip[2] - edge / 2, cube="cube", cube_edge=edge)
    return scene.spec()


def test_the_gripper_goal_goes_out_without_a_reply_and_grips_within_its_current_limit():
    with EmulatorProcess(EmulatorConfig(scene=_cube_between_the_fingers())) as emu:
        bus = _bus(emu)
        g = bus.model.gripper
        n_writes = len(emu.command("writes"))
        bus.write_gripper(g.closed_position)
        bus.write_gripper(g.closed_position)  # unchanged: not sent again
        bus.clock.sleep(0.8)
        position, current = bus.read_gripper()
        opening = g.opening_for_position(position)
        goal = ct.BY_NAME["goal_position"].address
        sent = [vals for _, addr, _, vals in emu.command("sync_writes") if addr == goal]
        assert len(sent) == 1 and list(sent[0]) == [15]
        assert _single_writes(emu, n_writes) == []  # no write that waits for a reply
        assert opening == pytest.approx(0.025, abs=1e-3)  # on the cube's faces, by contact
        assert abs(current) == pytest.approx(g.current_limit, rel=0.1)  # pressing, at its limit
        bus.close()


def test_a_grasp_that_closes_on_nothing_is_a_fault():
    from bob_opt.errors import GraspError
    from bob_opt.control.run import check_grasp
    from bob_opt.planning.sequence import Held

    class World:
        body_names = ("link4", "tool", "finger_left", "finger_right")

    class Phase:
        name = "close the gripper"
        event = ("grasp", 0.025, 0.01)
        held = Held("cube_A", 0.01, np.eye(4))
        world = World()

    with EmulatorProcess() as emu:
        bus = _bus(emu)
        bus.write_gripper(bus.model.gripper.closed_position)
        bus.clock.sleep(0.6)
        with pytest.raises(GraspError) as exc:
            check_grasp(bus, Phase())
        assert "closed on nothing" in str(exc.value) and exc.value.opening < 0.002
        # as a planned grasp closes: to 2 mm under the cube's width, on nothing
        g = bus.model.gripper
        bus.write_gripper(g.position_for_opening(0.023))
        bus.clock.sleep(0.6)
        with pytest.raises(GraspError) as exc:
            check_grasp(bus, Phase())
        message = str(exc.value)
        assert "cube_A" in message and "25.0 mm" in message and "before the lift" in message
        assert exc.value.opening == pytest.approx(0.023, abs=5e-4)
        bus.close()

def test_the_pen_grippers_jaws_closing_on_nothing_are_a_fault():
    """The pen gripper's jaws travel 4 mm to their end stops: with no pen between them
    they stop there, drawing the full current, which the check knows from a grip."""
    from bob_opt.control.run import check_grasp
    from bob_opt.errors import GraspError
    from bob_opt.planning.sequence import Held
    from bob_opt.scene.scene import Scene

    class Phase:
        name = "take the pen: close the gripper"
        event = ("grasp", 0.012, 0.01)
        held = Held("pen", 0.01, np.eye(4))
        world = type("World", (), {"body_names": ("link4", "tool")})()

    with EmulatorProcess(EmulatorConfig(scene=Scene(tool="pen").spec())) as emu:
        bus = _bus(emu)
        bus.write_gripper(bus.model.gripper.closed_position)
        bus.clock.sleep(0.6)
        with pytest.raises(GraspError, match="closed its jaws on nothing: the jaws closed 4"):
            check_grasp(bus, Phase())
        bus.close()
