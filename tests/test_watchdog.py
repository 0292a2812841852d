"""No servo refuses commands silently: the Bus Watchdog is armed in one sync write and
read back, every cycle (a phase's first too) checks for a host stall, and a servo that
no longer obeys is a fault named for what happened, within one cycle. Host stalls are
injected as simulated time passing on the host (exact, in simulated time)."""

import numpy as np
import pytest

from bob_opt.control import execute
from bob_opt.emulator import EmulatorConfig
from bob_opt.emulator.process import EmulatorProcess
from bob_opt.errors import BusError, WatchdogTripped
from bob_opt.hardware import control_table as ct

from test_bus import _bus, reference_move
from bob_opt.model.arm_model import default_model

MODEL = default_model()

GOAL_VELOCITY = ct.BY_NAME["goal_velocity"].address
JOINTS = (11, 12, 13, 14)


def _refused(emu, since: int) -> dict[int, int]:
    """Per joint, the sync writes of Goal Velocity it refused since the ``since``-th."""
    refused = {i: 0 for i in JOINTS}
    for _, addr, _, values in emu.command("sync_writes")[since:]:
        if addr == GOAL_VELOCITY:
            for i in JOINTS:
                refused[i] += i not in values
    return refused


def _trip(bus) -> None:
    """The host quiet for 300 ms: every joint's watchdog trips."""
    bus.clock.sleep(0.3)


def test_arming_is_one_sync_write_and_read_back(monkeypatch):
    with EmulatorProcess() as emu:
        bus = _bus(emu)
        _trip(bus)
        assert all(emu.command("state")["watchdog"][i] == ct.WATCHDOG_TRIPPED for i in JOINTS)
        n = len(emu.command("sync_writes"))
        bus.arm_watchdog()
        wd_writes = [w for w in emu.command("sync_writes")[n:] if w[1] == ct.BY_NAME["bus_watchdog"].address]
        assert [sorted(w[3]) for w in wd_writes] == [list(JOINTS), list(JOINTS)]  # clear, set
        assert [w[3][11] for w in wd_writes] == [0, 5]
        assert emu.command("state")["watchdog"] == {11: 5, 12: 5, 13: 5, 14: 5, 15: 0}
        bus.close()


def test_a_stall_while_arming_leaves_no_servo_refusing(monkeypatch):
    """150 ms of host stall right after the set (the worst place): the read-back finds
    them tripped and arms again; the motion that follows is obeyed by every joint."""
    with EmulatorProcess() as emu:
        bus = _bus(emu)
        _trip(bus)
        write = bus._sync_write
        stalls = []

        def stalling(group, ids, values, what, size=4):
            write(group, ids, values, what, size)
            if what == "set bus watchdog" and not stalls:
                stalls.append(what)
                bus.clock.sleep(0.15)

        monkeypatch.setattr(bus, "_sync_write", stalling)
        n = len(emu.command("sync_writes"))
        rec = execute(bus, reference_move(bus.read_state().q, 0.2))
        assert stalls and len(rec.t) > 100
        assert _refused(emu, n) == {i: 0 for i in JOINTS}
        bus.close()


def test_a_stall_before_the_first_cycle_is_named_within_one_cycle(monkeypatch):
    with EmulatorProcess() as emu:
        bus = _bus(emu)
        arm = bus.arm_watchdog

        def arm_then_stall(*a, **k):
            arm(*a, **k)
            bus.clock.sleep(0.15)

        monkeypatch.setattr(bus, "arm_watchdog", arm_then_stall)
        with pytest.raises(WatchdogTripped) as exc:
            execute(bus, reference_move(bus.read_state().q, 0.2))
        message = str(exc.value)
        assert "servos 11, 12, 13, 14 refused commands" in message
        assert "Bus Watchdog tripped after a 150 ms host stall" in message
        assert exc.value.servos == JOINTS and exc.value.stall == pytest.approx(0.15, abs=0.002)
        # found on the phase's first cycle, before it commanded anything (the trip had
        # zeroed every goal: the stop's own zeros are all that went unheeded)
        assert len(exc.value.record.t) == 0
        assert emu.command("state")["watchdog"] == {11: 255, 12: 255, 13: 255, 14: 255, 15: 0}
        assert bus.last_stop.verified
        bus.close()


def test_a_stall_in_mid_motion_is_named_on_the_next_cycle():
    with EmulatorProcess() as emu:
        bus = _bus(emu)

        def stall_once(t, q, done=[]):
            if t >= 0.3 and not done:
                done.append(t)
                bus.clock.sleep(0.15)

        with pytest.raises(WatchdogTripped, match="150 ms host stall") as exc:
            execute(bus, reference_move(bus.read_state().q, 0.3), monitor=stall_once)
        t = exc.value.record.t
        assert t[-1] == pytest.approx(0.3, abs=0.002)  # nothing recorded after the stall
        assert exc.value.stall == pytest.approx(0.15, abs=0.002)
        bus.close()


def test_a_short_stall_trips_nothing_and_the_motion_goes_on():
    """60 ms: past the point where the registers are checked (50 ms), short of the
    100 ms watchdog: checked, found armed, and the run carries on."""
    with EmulatorProcess() as emu:
        bus = _bus(emu)
        n = len(emu.command("sync_writes"))

        def stall_once(t, q, done=[]):
            if t >= 0.3 and not done:
                done.append(t)
                bus.clock.sleep(0.06)

        rec = execute(bus, reference_move(bus.read_state().q, 0.2), monitor=stall_once)
        assert rec.t[-1] >= rec.duration
        assert _refused(emu, n) == {i: 0 for i in JOINTS}
        bus.close()


def test_lost_replies_are_named_by_their_count():
    """Every joint-12 reply lost from 0.5 s on: once the last good state has stood in for
    the hold window, the fault says how many replies were lost, not where a joint was."""
    with EmulatorProcess(EmulatorConfig(silent_at={12: 0.5})) as emu:
        bus = _bus(emu)
        with pytest.raises(BusError) as exc:
            execute(bus, reference_move(bus.read_state().q, 0.5))
        message = str(exc.value)
        assert message.startswith("servo 12: no valid reply for 1")  # 100-odd ms
        assert "replies lost in the last 100 ms" in message
        lost, total = (int(w) for w in message.split(": ")[2].split(" replies")[0].split(" of "))
        assert lost >= 1 and total >= lost
        assert exc.value.record.stale[-1] and exc.value.record.stale.sum() >= 2
        bus.close()


def test_a_port_without_a_latency_timer_has_its_latency_measured():
    """A pseudo-terminal has no latency timer: the bus measures the port (here, in
    simulated time, the wire alone: the 1 ms floor) instead of assuming 16 ms."""
    from bob_opt.hardware.bus import BusConfig, DynamixelBus

    with EmulatorProcess() as emu:
        bus = DynamixelBus(BusConfig(emu.port), MODEL, clock=emu.clock).open()
        assert bus.latency_measured and bus.latency == pytest.approx(0.001)
        assert bus.port.latency_ms == pytest.approx(1.0)
        bus.close()
