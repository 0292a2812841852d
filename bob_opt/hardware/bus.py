"""The Dynamixel bus over dynamixel-sdk, protocol 2.0: the real-hardware path.

One control cycle is one sync read (or Fast Sync Read) of Present Velocity + Present
Position (8 bytes per joint) and one sync write of Goal Velocity to the joints. The
gripper's Goal Position goes out in a sync write of its own, without a reply to wait
for, only when it changes.

Safety rules, enforced here and nowhere else:

* Data from a failed read is never used. dynamixel-sdk's ``GroupSyncRead.getData``
  returns 0 for a servo whose reply failed (0 ticks is -pi rad), so availability is
  checked per servo, every cycle.
* A failed read is retried once; then the last good state is held for at most
  ``hold_window`` (default 100 ms), marked stale. After that: stop and
  :class:`BusError`, naming the servo and the result.
* A reply with the alert bit set: read Hardware Error Status, stop, and
  :class:`HardwareError` naming the servo and the bits.
* A vanished port (I/O error) is a :class:`BusError` too.
* :meth:`DynamixelBus.stop` -- the one stop: it clears the SDK's busy flag (a transaction
  cut short leaves it set, and every later write is refused), writes zero goal velocity
  twice, reads Goal Velocity back from every joint and leaves torque on.
* Start-up reads every servo's settings before writing anything, writes only what
  differs, and turns a servo's torque off only when one of its EEPROM items must change.
  Velocity Limit, Drive Mode's direction and Homing Offset define the arm model's joint
  convention: a mismatch is a :class:`ServoSettingError` before anything moves, unless
  ``configure`` asks for them to be written.
"""

from __future__ import annotations

import logging
import struct
from collections import deque
from typing import Callable

import numpy as np

from bob_opt.errors import BusError, HardwareError, WatchdogTripped
from bob_opt.hardware import control_table as ct
from bob_opt.hardware.clock import WallClock
from bob_opt.hardware.config import BusConfig, BusState, StopReport
from bob_opt.hardware.protocol import from_le
from bob_opt.hardware.sdk_port import _sdk, make_classes
from bob_opt.hardware.settings import A, start_servos
from bob_opt.model.arm_model import ArmModel

log = logging.getLogger(__name__)

__all__ = ["BusConfig", "BusState", "DynamixelBus", "StopReport"]

#: A host quiet for this share of the Bus Watchdog has its servos' registers checked.
STALL_CHECK = 0.5
#: Present Velocity (4) + Present Position (4): what a cycle reads from each joint.
PRESENT_BLOCK = (A["present_velocity"], 8)
_PRESENT = struct.Struct("<ii")
#: With :attr:`BusConfig.read_current`: Present Current (2) before them.
CURRENT_BLOCK = (A["present_current"], 10)
_CURRENT = struct.Struct("<hii")


class DynamixelBus:
    """The arm's servos on one bus. Use :meth:`open` (or as a context manager)."""

    def __init__(self, config: BusConfig, model: ArmModel, clock=None) -> None:
        self.config = config
        self.model = model
        #: Where time comes from: the wall clock, or the emulated arm's simulated clock.
        self.clock = clock if clock is not None else WallClock()
        self.joint_ids = [j.servo_id for j in self.model.joints]
        self.gripper_id = self.model.gripper.servo_id
        self.ids = self.joint_ids + [self.gripper_id]
        self.units = self.model.servo
        self._sdk = _sdk()
        self._measure = False
        Port, Packets, SyncRead = make_classes()
        self.port = Port(config.port, self.clock)
        self.latency = self._latency()
        self.port.latency_ms = self.latency * 1000.0
        self.packet = Packets()
        self._block = CURRENT_BLOCK if config.read_current else PRESENT_BLOCK
        self._read = SyncRead(self.port, self.packet, *self._block)
        for i in self.joint_ids:
            self._read.addParam(i)
        self._read_watchdog = SyncRead(self.port, self.packet, A["bus_watchdog"], 1)
        for i in self.ids:
            self._read_watchdog.addParam(i)
        self._write = self._sdk.GroupSyncWrite(self.port, self.packet, A["goal_velocity"], 4)
        self._write_pos = self._sdk.GroupSyncWrite(self.port, self.packet, A["goal_position"], 4)
        self._write_gripper = self._sdk.GroupSyncWrite(self.port, self.packet, A["goal_position"], 4)
        self._write_cur = self._sdk.GroupSyncWrite(self.port, self.packet, A["goal_current"], 2)
        self._write_torque = self._sdk.GroupSyncWrite(self.port, self.packet, A["torque_enable"], 1)
        self._write_wd = self._sdk.GroupSyncWrite(self.port, self.packet, A["bus_watchdog"], 1)
        self._write_mode = self._sdk.GroupSyncWrite(self.port, self.packet, A["operating_mode"], 1)
        #: The joints' operating mode now (a stop in current mode leaves them in velocity).
        self.joint_mode = config.joint_mode
        self.current_limit_units = self.units.current_units_from_amps(self.units.stall_current)
        #: Current mode: the joint currents [A] (4,) that hold the arm weightless at q
        #: (gravity only), written by stop(); None: zero.
        self.hold_currents: Callable[[np.ndarray], np.ndarray] | None = None
        self.velocity_limit_units = int(self.units.velocity_units_from_rad_s(
            self.model.velocity_limit.min()))
        g = self.model.gripper
        self._gripper_range = (min(g.closed_position, g.open_position),
                               max(g.closed_position, g.open_position))
        #: Goals are streamed: the joints' watchdogs were armed for a motion (by
        #: :meth:`arm_watchdog`) and not stopped since, so a host stall matters.
        self.streaming = False
        self._last_good: BusState | None = None
        #: (bus time, good replies, replies asked) of recent cycle reads, for messages.
        self._replies: deque[tuple[float, int, int]] = deque(maxlen=256)
        self._fail_since: float | None = None
        self._gripper_goal: int | None = None  # the last goal written [ticks], and from what [rad]
        self._gripper_position: float | None = None
        self.is_open = False
        self.cycles = 0
        self.failed_reads = 0
        self.settings_written: list[tuple[int, str, int]] = []  # (servo, register, value)
        #: Read with Fast Sync Read (from the config; may be switched between cycles).
        self.fast_sync_read = config.fast_sync_read
        self.last_stop: StopReport | None = None

    def _latency(self) -> float:
        from bob_opt.hardware.settings import DEFAULT_LATENCY, adapter_latency, latency_advice

        self.latency_measured = False
        if self.config.latency is not None:
            return self.config.latency
        found = adapter_latency(self.config.port)
        if found is None:
            self._measure = True  # at open: a pseudo-terminal, or an adapter of another kind
            return DEFAULT_LATENCY
        if found > 0.001:
            log.warning(latency_advice(self.config.port, found))
        return found

    # ------------------------------------------------------------------ set-up

    def _text(self, result: int) -> str:
        return self.packet.getTxRxResult(result)

    def _check(self, dxl_id: int, what: str, result: int, error: int) -> None:
        if result != self._sdk.COMM_SUCCESS:
            raise BusError(f"servo {dxl_id}: {what} failed: {self._text(result)}", dxl_id,
                           self._text(result))
        if error & 0x7F:
            raise BusError(f"servo {dxl_id}: {what} refused: {self.packet.getRxPacketError(error)}",
                           dxl_id, self.packet.getRxPacketError(error))

    def _io(self, fn):
        try:
            return fn()
        except (BusError, HardwareError):
            raise
        except Exception as exc:  # pyserial's SerialException, OSError from a vanished port
            raise BusError(f"port {self.config.port}: {type(exc).__name__}: {exc}") from None

    def ping(self, dxl_id: int) -> int:
        """The servo's model number (retried: a servo may still be starting up)."""
        for _ in range(3):
            model_number, result, error = self._io(lambda: self.packet.ping(self.port, dxl_id))
            if result == self._sdk.COMM_SUCCESS:
                break
        self._check(dxl_id, "ping", result, error)
        return model_number

    def write_register(self, dxl_id: int, name: str, value: int, what: str | None = None) -> None:
        """A set-up write of one register by name, retried on a lost reply (it is
        idempotent); raises :class:`BusError` on a failure or a refusal."""
        item = ct.BY_NAME[name]
        data = list((int(value) & ((1 << (8 * item.size)) - 1)).to_bytes(item.size, "little"))
        for _ in range(3):
            result, error = self._io(lambda: self.packet.writeTxRx(self.port, dxl_id, item.address,
                                                                   item.size, data))
            if result == self._sdk.COMM_SUCCESS:
                break
        self._check(dxl_id, what or f"write {name}", result, error)

    def read_registers(self, dxl_id: int, address: int, length: int, what: str) -> bytes:
        """``length`` bytes of the control table from ``address``, retried on a lost reply."""
        for _ in range(3):
            data, result, error = self._io(lambda: self.packet.readTxRx(self.port, dxl_id, address, length))
            if result == self._sdk.COMM_SUCCESS:
                break
        self._check(dxl_id, what, result, error)
        return bytes(data)

    def open(self) -> "DynamixelBus":
        """Open the port; check every servo and its settings; write only what differs
        (torque off only where an EEPROM item must change); arm the watchdog; torque on."""
        try:
            opened = self.port.openPort()
        except Exception as exc:  # pyserial raises SerialException for a missing device
            raise BusError(f"cannot open {self.config.port}: {exc}") from None
        if not opened or not self.port.setBaudRate(self.config.baud):
            raise BusError(f"cannot open {self.config.port} at {self.config.baud} bit/s")
        self.is_open = True
        try:
            start_servos(self)
            if self._measure:
                self.measure_latency()
        except BaseException:
            self.port.closePort()
            self.is_open = False
            raise
        return self

    def measure_latency(self, pings: int = 20) -> float | None:
        """The port's latency [s] from ``pings`` round trips, for a port whose adapter
        says nothing of it (a pseudo-terminal, a non-FTDI adapter): the 90th percentile
        of each ping's time beyond its bytes' wire time, at least
        :data:`~bob_opt.hardware.settings.MIN_LATENCY` and at most the SDK's 16 ms. Every
        reply timeout follows from it (wire time + 2 x latency + 2 ms), so a lost reply
        costs milliseconds, not the 16 ms default's ~50. None (the default kept) when
        fewer than half the pings were answered."""
        from bob_opt.hardware.settings import DEFAULT_LATENCY, MIN_LATENCY

        wire = (10 + 14) * 10.0 / self.config.baud  # ping and its status packet [s]
        beyond = []
        for k in range(pings):
            dxl_id = self.joint_ids[k % len(self.joint_ids)]
            t0 = self.clock.now()
            _, result, _ = self._io(lambda: self.packet.ping(self.port, dxl_id))
            if result == self._sdk.COMM_SUCCESS:
                beyond.append(self.clock.now() - t0 - wire)
        if len(beyond) < pings // 2:
            return None
        beyond.sort()
        self.latency = min(DEFAULT_LATENCY, max(MIN_LATENCY, beyond[int(0.9 * (len(beyond) - 1))]))
        self.port.latency_ms = self.latency * 1000.0
        self.latency_measured = True
        return self.latency

    def arm_watchdog(self, present: dict[int, int | None] | None = None, stream: bool = True) -> None:
        """Make every servo's Bus Watchdog its configured value and read it back before
        anything streams. ``present``: the values if known, else they are read (one sync
        read; where all match, that read is the read-back and nothing is written).

        Where some differ, all of those are cleared (0, where not already) in one sync
        write and set in another, so no servo is left armed while another waits its turn (a host stall
        between two single writes would let the first trip again); then read back. A
        tripped watchdog (255) refuses goals until cleared. A read-back that still does
        not match -- the host stalled past the watchdog right after the set -- is tried
        again (the arm is at rest meanwhile: a tripped servo's goal is 0), three times
        in all; then :class:`BusError` names the servo. From then on (``stream``) the
        bus is :attr:`streaming` until the next :meth:`stop`: each read checks for host
        stalls."""
        wanted = self.watchdog_units()
        if present is None:
            present = self._read_watchdogs()
        for _ in range(3):
            wrong = [i for i in self.ids if present.get(i) != wanted[i]]
            if not wrong:
                self.port.take_quiet()  # the read-back: quiet counts from here
                self.streaming = stream
                return
            tripped = [i for i in wrong if present.get(i) != 0]  # (or unread)
            if tripped:
                self._sync_write(self._write_wd, tripped, [0] * len(tripped), "clear bus watchdog",
                                 size=1)
            armed = [i for i in wrong if wanted[i]]
            if armed:
                self._sync_write(self._write_wd, armed, [wanted[i] for i in armed],
                                 "set bus watchdog", size=1)
            present = self._read_watchdogs()
        bad = next(i for i in self.ids if present.get(i) != wanted[i])
        raise BusError(f"servo {bad}: its Bus Watchdog reads {present.get(bad)} after arming it "
                       f"to {wanted[bad]} three times", bad)

    def watchdog_units(self) -> dict[int, int]:
        """Each servo's Bus Watchdog setting [20 ms units]: the configured one for the
        joints, which are fed every cycle; 0 (off) for the gripper, which is sent a goal
        only when it changes and holds it in position mode: armed, it would trip within
        every phase and refuse its next goal, and stopping it protects nothing."""
        wd = min(int(round(self.config.watchdog / ct.WATCHDOG_UNIT)), 127)
        return {i: (wd if i in self.joint_ids else 0) for i in self.ids}

    def _read_watchdogs(self) -> dict[int, int | None]:
        """Every servo's Bus Watchdog register (None where its reply failed)."""
        for _ in range(3):
            self._io(self._read_watchdog.txRxPacket)
            present = {i: (self._read_watchdog.data_dict[i][0]
                           if self._read_watchdog.isAvailable(i, A["bus_watchdog"], 1) else None)
                       for i in self.ids}
            if None not in present.values():
                break
        return present

    def _check_watchdogs(self, stall: float) -> None:
        """After a host stall of ``stall`` [s], long enough for a Bus Watchdog to trip:
        read the registers; a servo at 255 no longer obeys (:class:`WatchdogTripped`)."""
        present = self._read_watchdogs()
        tripped = tuple(i for i in self.ids if present.get(i) == ct.WATCHDOG_TRIPPED)
        if not tripped:
            return
        self.stop()
        names = ", ".join(str(i) for i in tripped)
        which = "its" if len(tripped) == 1 else "their"
        raise WatchdogTripped(f"servo{'s' if len(tripped) > 1 else ''} {names} refused commands: "
                              f"{which} Bus Watchdog tripped after a {stall * 1000:.0f} ms host "
                              f"stall (watchdog {self.config.watchdog * 1000:.0f} ms); stopped "
                              f"the arm", tripped, stall)

    # ------------------------------------------------------------------ cycle

    def read_state(self) -> BusState:
        """One sync read, retried while a retry still fits a quarter of the hold window
        (three tries at most). Holds the last good state for ``hold_window``, then
        :class:`BusError` saying how many replies were lost. While the servos are
        :attr:`streaming`, a host stall since the last cycle -- anywhere: between two
        transmits, or since the last byte -- long enough for a Bus Watchdog to trip is
        checked against the servos' registers (:class:`WatchdogTripped`)."""
        now = self.clock.now()
        stall = self.port.take_quiet() if self.streaming else 0.0
        attempt = 0
        read = self._read.fast_read if self.fast_sync_read else self._read.txRxPacket
        while True:
            attempt += 1
            result = self._io(read)
            self._alerts()
            ok = [self._read.isAvailable(i, *self._block) for i in self.joint_ids]
            self._replies.append((self.clock.now(), sum(ok), len(ok)))
            if all(ok):
                break
            if self._last_good is None:  # nothing to stand in yet: keep trying for the window
                if self.clock.now() - now > self.config.hold_window:
                    break
            elif attempt >= 3 or self.clock.now() - now > 0.25 * self.config.hold_window:
                break
        if self.config.watchdog and stall > STALL_CHECK * self.config.watchdog:
            self._check_watchdogs(stall)
        if all(ok):
            current = None
            if self.config.read_current:
                raw = [_CURRENT.unpack(bytes(self._read.data_dict[i])) for i in self.joint_ids]
                current = self.units.amps_from_current_units([r[0] for r in raw])
                raw = [r[1:] for r in raw]
            else:
                raw = [_PRESENT.unpack(bytes(self._read.data_dict[i])) for i in self.joint_ids]
            vel = [r[0] for r in raw]
            ticks = [r[1] for r in raw]
            state = BusState(self.units.rad_from_ticks(ticks),
                             self.units.rad_s_from_velocity_units(vel), now, False, current)
            self._last_good, self._fail_since = state, None
            self.cycles += 1
            return state
        self.failed_reads += 1
        bad = next(i for i, good in zip(self.joint_ids, ok) if not good)
        text = self._text(self._read.results.get(bad, result))
        if self._fail_since is None:
            self._fail_since = now
        end = self.clock.now()
        if self._last_good is None or end - self._fail_since > self.config.hold_window:
            self.stop()
            raise BusError(f"servo {bad}: no valid reply for {(end - self._fail_since) * 1000:.0f} "
                           f"ms: {self.lost_replies(end)} ({text}); stopped the arm", bad, text)
        self.cycles += 1
        return BusState(self._last_good.q, self._last_good.v, now, True, self._last_good.current)

    def lost_replies(self, now: float, window: float = 0.1) -> str:
        """``"N of M replies lost in the last 100 ms"`` (of the joints' cycle reads)."""
        recent = [(good, total) for t, good, total in self._replies if now - t <= window]
        total = sum(n for _, n in recent)
        lost = total - sum(g for g, _ in recent)
        return f"{lost} of {total} replies lost in the last {window * 1000:.0f} ms"

    def _alerts(self) -> None:
        errors = getattr(self._read, "errors", {})
        for dxl_id, error in errors.items():
            if error & 0x80:
                self.stop()
                value, result, _ = self._io(lambda: self.packet.read1ByteTxRx(
                    self.port, dxl_id, A["hardware_error_status"]))
                if result != self._sdk.COMM_SUCCESS:
                    value = 0
                names = ct.hardware_error_text(value)
                raise HardwareError(f"servo {dxl_id} reports a hardware error: {names} "
                                    f"(Hardware Error Status {value:#04x}); stopped the arm",
                                    dxl_id, value, names)

    def _sync_write(self, group, ids, values: list[int], what: str, size: int = 4) -> None:
        """One sync write of a ``size``-byte item to ``ids`` (``values`` in servo units)."""
        mask = (1 << (8 * size)) - 1
        for dxl_id, u in zip(ids, values):
            data = list((u & mask).to_bytes(size, "little"))
            if not group.changeParam(dxl_id, data):
                group.addParam(dxl_id, data)
        result = self._io(group.txPacket)
        if result != self._sdk.COMM_SUCCESS:
            raise BusError(f"sync write of {what} failed: {self._text(result)}", None,
                           self._text(result))

    def write_velocities(self, v) -> None:
        """Goal Velocity [rad/s] for the four joints, in one sync write."""
        per_unit = self.units.rad_s_per_velocity_unit
        limit = self.velocity_limit_units
        units = [max(-limit, min(limit, round(value / per_unit)))
                 for value in np.asarray(v, dtype=float).tolist()]
        self._sync_write(self._write, self.joint_ids, units, "goal velocities")

    def write_positions(self, q) -> None:
        """Goal Position [rad] for the four joints in one sync write (position mode)."""
        ticks = self.units.ticks_from_rad(np.asarray(q, float)).tolist()
        self._sync_write(self._write_pos, self.joint_ids, ticks, "goal positions")

    def write_currents(self, amps) -> None:
        """Goal Current [A] for the four joints, in one sync write (current mode),
        within the stall current."""
        per_unit = self.units.current_unit_ma / 1000.0
        limit = self.current_limit_units
        units = [max(-limit, min(limit, round(value / per_unit)))
                 for value in np.asarray(amps, dtype=float).tolist()]
        self._sync_write(self._write_cur, self.joint_ids, units, "goal currents", size=2)

    def write_gripper(self, position: float) -> None:
        """Goal Position [rad] of the gripper servo, kept within its open/closed range:
        a sync write with no reply to wait for, sent only when the goal changes."""
        if position == self._gripper_position:  # the usual cycle: the goal it has
            return
        lo, hi = self._gripper_range
        ticks = int(self.units.ticks_from_rad(min(hi, max(lo, position))))
        if ticks == self._gripper_goal:
            return
        self._sync_write(self._write_gripper, [self.gripper_id], [ticks], "gripper goal position")
        self._gripper_goal, self._gripper_position = ticks, position

    def read_gripper(self) -> tuple[float, float]:
        """The gripper servo's Present Position [rad] and Present Current [A]."""
        start = A["present_current"]
        data = self.read_registers(self.gripper_id, start, A["present_position"] + 4 - start,
                                "read the gripper")
        current = from_le(data[:2], signed=True)
        ticks = from_le(data[A["present_position"] - start:], signed=True)
        return float(self.units.rad_from_ticks(ticks)), float(self.units.amps_from_current_units(current))

    def stop(self) -> StopReport:
        """Command the arm to rest, whatever state the port was left in.

        Clears the SDK's busy flag (set by a transaction that was cut short, e.g. by an
        exception inside a reply wait), writes zero goal velocity twice (in position
        mode: the last good position), reads each joint's Goal Velocity back and leaves
        torque on. In current mode it first writes ``hold_currents`` of the last good
        position (the arm weightless, pushed no further), then puts the joints in velocity
        mode -- torque off, Operating Mode, Goal Velocity 0, torque on, each one sync write
        for all four, well under a millisecond at 1 Mbps -- and goes on as there: the
        servos' own velocity loops brake the arm to rest. Never raises for a failed step; a KeyboardInterrupt that
        arrives meanwhile (a second Ctrl-C) is held until every step has been tried,
        then raised."""
        interrupted = False
        self.streaming = False

        def attempt(step):
            nonlocal interrupted
            if self.port.is_using:
                self.port.is_using = False
                self.clock.expect_stale()  # what was cut short may still be on the line
            try:
                step()
                return True
            except KeyboardInterrupt:
                interrupted = True
            except Exception:  # noqa: BLE001 - stopping must not raise over the real error
                pass
            return False

        n = len(self.joint_ids)
        if self.joint_mode == ct.MODE_CURRENT:
            def float_arm():
                hold, last = self.hold_currents, self._last_good
                self.write_currents(hold(last.q) if hold is not None and last is not None else np.zeros(n))

            def to_velocity_mode():
                ids = self.joint_ids
                self._sync_write(self._write_torque, ids, [0] * n, "torque off", size=1)
                self._sync_write(self._write_mode, ids, [ct.MODE_VELOCITY] * n, "velocity mode", size=1)
                self._sync_write(self._write, ids, [0] * n, "goal velocities")
                self._sync_write(self._write_torque, ids, [1] * n, "torque on", size=1)
                self.joint_mode = ct.MODE_VELOCITY

            attempt(float_arm)
            if not attempt(to_velocity_mode):
                attempt(to_velocity_mode)
        velocity_mode = self.joint_mode == ct.MODE_VELOCITY

        def rest() -> None:
            if velocity_mode:
                self.write_velocities(np.zeros(n))
            elif self._last_good is not None:
                self.write_positions(self._last_good.q)

        writes = sum(attempt(rest) for _ in range(2))
        goal: dict[int, int | None] = {}
        if velocity_mode:
            for dxl_id in self.joint_ids:
                out = []
                attempt(lambda i=dxl_id: out.append(self.packet.read4ByteTxRx(self.port, i, A["goal_velocity"])))
                if out and out[0][1] == self._sdk.COMM_SUCCESS:
                    value = out[0][0]
                    goal[dxl_id] = value - (1 << 32) if value >= 1 << 31 else value
                else:
                    goal[dxl_id] = None
        report = StopReport(writes, goal)
        if velocity_mode and not report.verified:
            log.warning("stop: goal velocities read back as %s (%d of 2 zero writes went out)",
                        goal, writes)
        self.last_stop = report
        if interrupted:
            raise KeyboardInterrupt
        return report

    def close(self) -> None:
        """Stop, then hold or release torque, then close the port."""
        if not self.is_open:
            return
        self.stop()
        if self.config.torque_on_close == "release":
            for dxl_id in self.ids:
                try:
                    self.packet.write1ByteTxRx(self.port, dxl_id, A["torque_enable"], 0)
                except Exception:  # noqa: BLE001
                    pass
        try:
            self.port.closePort()
        except Exception:  # noqa: BLE001
            pass
        self.is_open = False

    def __enter__(self) -> "DynamixelBus":
        return self.open() if not self.is_open else self

    def __exit__(self, *exc) -> None:
        self.close()
