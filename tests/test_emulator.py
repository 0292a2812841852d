"""The emulated arm's schedulers: simulated time gives the same run whatever the
machine is doing; real time keeps to the wall clock and invents no faults of its own."""

import time

import numpy as np
import pytest

from bob_opt.control import execute
from bob_opt.emulator import EmulatorConfig
from bob_opt.emulator.process import EmulatorProcess
from bob_opt.hardware.bus import BusConfig, DynamixelBus

from test_bus import reference_move
from utils import cpu_load
from bob_opt.model.arm_model import default_model

MODEL = default_model()


def _run_reference_move(config=None):
    with EmulatorProcess(config) as emu:
        bus = DynamixelBus(BusConfig(emu.port, latency=0.003), MODEL, clock=emu.clock).open()
        rec = execute(bus, reference_move(bus.read_state().q, 0.6))
        writes = emu.command("sync_writes")
        bus.close()
    return rec, writes


@pytest.mark.slow
def test_simulated_runs_are_identical_idle_and_under_load():
    idle, idle_writes = _run_reference_move()
    with cpu_load(2):
        loaded, loaded_writes = _run_reference_move()
    for name in ("t", "q_des", "q", "v_ff", "v_cmd", "e", "stale"):
        np.testing.assert_array_equal(getattr(idle, name), getattr(loaded, name), err_msg=name)
    assert idle_writes == loaded_writes  # every goal the servos were sent, and when


def test_simulated_faults_are_reproducible():
    config = EmulatorConfig(drop_rate=0.05, crc_rate=0.02, seed=5)
    a, _ = _run_reference_move(config)
    b, _ = _run_reference_move(config)
    assert a.stale.any()
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.stale, b.stale)


def test_simulated_time_is_not_wall_time():
    """A host that sleeps on the wall clock moves no simulated time; one that sleeps on
    the bus clock moves it exactly, and the physics runs through it."""
    with EmulatorProcess() as emu:
        bus = DynamixelBus(BusConfig(emu.port, latency=0.003), MODEL, clock=emu.clock).open()
        t0 = emu.command("state")["t"]
        time.sleep(0.2)
        assert emu.command("state")["t"] == t0
        bus.write_velocities([0.5, 0.0, 0.0, 0.0])
        bus.clock.sleep(0.05)
        state = emu.command("state")
        assert state["t"] >= t0 + 0.05 - 1e-9 and state["v"][0] == pytest.approx(0.5, rel=0.1)
        bus.close()


def test_realtime_physics_keeps_to_the_wall_clock():
    with EmulatorProcess(EmulatorConfig(realtime=True)) as emu:
        t_sim0, t0 = emu.command("state")["t"], time.perf_counter()
        time.sleep(0.3)
        t_sim1, t1 = emu.command("state")["t"], time.perf_counter()
    # the physics steps at most a few ms behind; a generous bound for a busy machine
    assert (t1 - t0) - 0.1 <= t_sim1 - t_sim0 <= (t1 - t0) + 0.01


def test_realtime_emulator_stall_invents_no_faults():
    """The emulator is away for 500 ms (as if descheduled) while the host keeps sending
    goal velocities: when it resumes it takes them in before catching up its physics,
    so the 200 ms Bus Watchdog does not trip and the joint keeps moving."""
    with EmulatorProcess(EmulatorConfig(realtime=True)) as emu:
        bus = DynamixelBus(BusConfig(emu.port, latency=0.003, watchdog=0.2), MODEL).open()
        for _ in range(10):
            bus.read_state()
            bus.write_velocities([0.5, 0.0, 0.0, 0.0])
            time.sleep(0.005)
        emu.command("stall", 0.5)
        end = time.perf_counter() + 0.6
        while time.perf_counter() < end:
            bus.write_velocities([0.5, 0.0, 0.0, 0.0])  # write only: no reply to wait for
            time.sleep(0.005)
        state = emu.command("state")
        assert state["watchdog"][11] == 10  # armed, not tripped (255)
        assert state["v"][0] == pytest.approx(0.5, rel=0.2)
        bus.close()


def test_realtime_emulator_too_slow_for_its_physics_still_answers():
    """Each physics step made to cost 1.5 ms of wall time per 1 ms simulated, as on a
    machine too busy for the emulator: its physics falls further and further behind,
    but every read is still answered (from that older state), never left unanswered
    until the physics catches up -- which it never would."""
    with EmulatorProcess(EmulatorConfig(realtime=True)) as emu:
        # a USB adapter's default 16 ms in each reply's timeout: a busy machine's
        # scheduling delays fit in it; a reply held back until the physics catches up
        # (the fault this guards against) never comes at all
        bus = DynamixelBus(BusConfig(emu.port, latency=0.016), MODEL).open()
        bus.read_state()
        emu.command("burden", 0.0015)
        t0, t_sim0 = time.perf_counter(), emu.command("state")["t"]
        fresh = 0
        for _ in range(60):
            state = bus.read_state()  # raises BusError once replies stop for the hold window
            fresh += not state.stale
            time.sleep(0.01)
        behind = (time.perf_counter() - t0) - (emu.command("state")["t"] - t_sim0)
        emu.command("burden", 0.0)
        bus.close()
    assert behind > 0.1  # it did fall behind: the case is the one meant
    # Answered, not held back: with replies withheld until the physics caught up, nearly
    # every read would be stale (and the bus would give up). A read can still miss its
    # timeout when a loaded machine leaves the emulator unscheduled for longer than it,
    # so the check is a large majority, not every one.
    assert fresh >= 45, f"only {fresh} of 60 reads were answered in time"


def test_a_write_without_reply_reaches_the_arm_before_the_next_command_or_read():
    """In simulated time a transmit that needs no answer (a sync write) is queued and goes
    out with the next one, sharing its wake-up of the emulator; anything that looks at
    the arm -- a command, a read, a sleep -- sends it first, at its own time."""
    from bob_opt.hardware import control_table as ct

    goal = ct.BY_NAME["goal_velocity"].address
    with EmulatorProcess() as emu:
        bus = DynamixelBus(BusConfig(emu.port, latency=0.003), MODEL, clock=emu.clock).open()
        bus.read_state()
        bus.write_velocities([0.5, 0.0, 0.0, 0.0])
        t_write = bus.clock.now()
        regs = emu.command("state")["register"]
        assert int.from_bytes(regs[11][goal:goal + 4], "little", signed=True) > 0
        writes = emu.command("sync_writes")
        # in at its own time: the host's time of the write plus the wire, not later
        assert t_write < writes[-1][0] < t_write + 0.001
        bus.write_velocities([0.0, 0.0, 0.0, 0.0])
        bus.clock.sleep(0.01)
        assert emu.command("sync_writes")[-1][3][11] == 0
        bus.close()


def test_the_true_angles_are_kept_per_physics_step_when_asked_and_the_reads_follow_them():
    model = default_model()
    traj = reference_move(np.asarray(model.rest_pose, dtype=float), scale=0.3)
    with EmulatorProcess(EmulatorConfig(q0=tuple(traj.position(0.0)), record_truth=True)) as emu:
        bus = DynamixelBus(BusConfig(emu.port, latency=0.003), model, clock=emu.clock).open()
        try:
            rec = execute(bus, traj)
        finally:
            bus.close()
        truth, state = emu.command("truth"), emu.command("state")
    # one row per 1 ms physics step, the last the arm's state now
    t, q = truth["t"], truth["q"]
    assert q.shape == (len(t), 4)
    np.testing.assert_allclose(t, 1e-3 * np.arange(1, len(t) + 1), atol=1e-12)
    np.testing.assert_array_equal(q[-1], state["q"][:4])
    # each cycle's read is the true angle at that time on the emulator's clock, to the
    # encoder's tick and the 1 ms its registers lag (a clock offset would show here)
    at = np.column_stack([np.interp(rec.start + rec.t, t, q[:, j]) for j in range(4)])
    assert np.abs(at - rec.q).max() <= 3 * model.servo.rad_per_tick
    # not asked for: nothing kept, and the command says why
    with EmulatorProcess(EmulatorConfig()) as emu:
        with pytest.raises(ValueError, match="record_truth"):
            emu.command("truth")


def test_track_reports_the_true_angles_error_beside_the_read_one():
    from bob_opt.bench.dynamics_bench import track

    move = reference_move(np.asarray(default_model().rest_pose, dtype=float), scale=0.3)
    f = track(move, "computed-torque", truth=True)
    assert 0 < f["true_rms_deg"] <= f["true_max_deg"] and 0 < f["rms_deg"] <= f["max_deg"]
    assert "true_rms_deg" not in track(move, "computed-torque")


def test_a_write_of_one_whole_item_follows_the_general_rules(monkeypatch):
    """The firmware's quick path for a write that covers one item exactly gives the
    code and the control table the general path gives, for every item, in and out of
    range, with torque on and off."""
    import random

    from bob_opt.emulator import servo as firmware
    from bob_opt.hardware import control_table as ct

    rng = random.Random(6)
    units = default_model().servo
    cases = []
    for item in ct.ITEMS:
        for torque in (0, 1):
            for _ in range(6):
                value = rng.choice([item.default, 0, 1, -1, rng.randrange(-(1 << 31), 1 << 31)])
                data = (value & ((1 << (8 * item.size)) - 1)).to_bytes(item.size, "little")
                cases.append((item.address, data, torque))
    outcomes = []
    for whole in (firmware._WHOLE, {}):
        monkeypatch.setattr(firmware, "_WHOLE", whole)
        seen = []
        for address, data, torque in cases:
            s = firmware.Servo(11, units)
            s.table[ct.BY_NAME["torque_enable"].address] = torque
            seen.append((s.write(address, data), bytes(s.table)))
        outcomes.append(seen)
    assert outcomes[0] == outcomes[1]
    codes = {code for code, _ in outcomes[0]}
    assert 0 in codes and len(codes) >= 3  # accepted, refused for access, out of range
