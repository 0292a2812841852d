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
import os
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bob_opt.errors import BusError, HardwareError, ServoSettingError
from bob_opt.hardware import control_table as ct
from bob_opt.hardware.clock import WallClock
from bob_opt.hardware.protocol import from_le
from bob_opt.model.arm_model import ArmModel, default_model

log = logging.getLogger(__name__)

A = {item.name: item.address for item in ct.ITEMS}  # register addresses by name
#: Present Velocity (4) + Present Position (4): what a cycle reads from each joint.
PRESENT_BLOCK = (A["present_velocity"], 8)
_PRESENT = struct.Struct("<ii")
#: The settings read at start-up: every register from 0 up to the Bus Watchdog.
SETTINGS_BLOCK = (0, A["bus_watchdog"] + 1)
#: Drive Mode bit 0: reverse direction.
DRIVE_MODE_REVERSE = 0x01
#: The SDK's default USB latency timer [s], when the adapter's cannot be read.
DEFAULT_LATENCY = 0.016
#: Where Linux lists USB serial adapters, each with its ``latency_timer`` [ms].
SYSFS_USB_SERIAL = "/sys/bus/usb-serial/devices"


@dataclass(frozen=True)
class BusConfig:
    """Bus settings.

    Attributes:
        port: Serial device, e.g. ``/dev/ttyUSB0`` (or the emulator's pseudo-terminal).
        baud: [bit/s].
        gripper_mode: Operating mode of the gripper servo: 5 (current-based position,
            with the model's current limit) or 3 (position).
        watchdog: Bus Watchdog [s] (rounded to 20 ms units): the servos stop by
            themselves when the host goes quiet for this long. 0 disables it.
        hold_window: How long [s] the last good state may stand in for failed reads.
        latency: The adapter's latency [s], part of every reply timeout. None: read it
            from a USB serial adapter's latency timer (Linux), else 16 ms, the
            SDK's default.
        torque_on_close: ``"hold"`` (keep torque on, goal velocities 0) or ``"release"``.
        joint_mode: Operating mode of the joints: 1 (velocity, the executor's) or 3
            (position, for the position-streaming baseline).
        fast_sync_read: Read the joints with Fast Sync Read (one status packet for
            all; firmware that has it) instead of sync read.
        configure: Write Velocity Limit, Drive Mode and Homing Offset where they do not
            match the model, instead of refusing to start.
    """

    port: str
    baud: int = 1_000_000
    gripper_mode: int = ct.MODE_CURRENT_POSITION
    watchdog: float = 0.1
    hold_window: float = 0.1
    latency: float | None = None
    torque_on_close: str = "hold"
    joint_mode: int = ct.MODE_VELOCITY
    fast_sync_read: bool = False
    configure: bool = False


@dataclass(frozen=True)
class BusState:
    """One cycle's measurement. q [rad], v [rad/s] per joint; ``stale`` when the last
    good state is standing in for a failed read; t [s] the bus clock's time when the
    read began (:attr:`DynamixelBus.clock`)."""

    q: np.ndarray
    v: np.ndarray
    t: float
    stale: bool


@dataclass(frozen=True)
class StopReport:
    """What :meth:`DynamixelBus.stop` did: zero-velocity writes that went out (of 2), and
    each joint's Goal Velocity read back [velocity units] (None: the read failed)."""

    writes: int
    goal_velocity: dict = field(default_factory=dict)

    @property
    def verified(self) -> bool:
        """Every joint read back a Goal Velocity of 0."""
        return bool(self.goal_velocity) and all(v == 0 for v in self.goal_velocity.values())


def adapter_latency(port: str, sysfs: str | Path | None = None) -> float | None:
    """A USB serial adapter's latency timer [s] (Linux: ``<sysfs>/<tty>/latency_timer``,
    in ms), or None when the port is not one."""
    tty = os.path.basename(os.path.realpath(port))
    path = Path(sysfs or SYSFS_USB_SERIAL) / tty / "latency_timer"
    try:
        return int(path.read_text().strip()) / 1000.0
    except (OSError, ValueError):
        return None


def latency_advice(port: str, latency: float, sysfs: str | Path | None = None) -> str:
    """The warning for a latency timer above 1 ms, with the command that fixes it."""
    tty = os.path.basename(os.path.realpath(port))
    return (f"{port}: the USB serial adapter's latency timer is {latency * 1000:.0f} ms, which "
            f"caps a read-write loop near {1 / (2 * latency):.0f} Hz; set it to 1 ms with: "
            f"echo 1 | sudo tee {Path(sysfs or SYSFS_USB_SERIAL) / tty / 'latency_timer'}")


def _sdk():
    import dynamixel_sdk as sdk

    return sdk


def _make_classes():
    sdk = _sdk()
    from dynamixel_sdk.protocol2_packet_handler import Protocol2PacketHandler

    class Port(sdk.PortHandler):
        """PortHandler whose reply waits, reads, writes and input clearing are the
        clock's (:mod:`bob_opt.hardware.clock`): wall-clock on a real port, simulated on
        the emulated arm. The reply timeout is the wire time plus twice the adapter's
        latency plus 2 ms, as the SDK's, with the configured latency."""

        def __init__(self, port_name, clock):
            super().__init__(port_name)
            self.clock = clock
            self.latency_ms = 16.0

        def setPacketTimeout(self, packet_length):  # noqa: N802 (SDK name)
            wire = self.tx_time_per_byte * packet_length  # [ms]
            self.clock.begin_timeout(self, wire + 2 * self.latency_ms + 2.0, wire)

        def setPacketTimeoutMillis(self, msec):  # noqa: N802 (SDK name)
            self.clock.begin_timeout(self, msec)

        def isPacketTimeout(self):  # noqa: N802 (SDK name)
            return self.clock.timed_out(self)

        def readPort(self, length):  # noqa: N802 (SDK name)
            return self.clock.read(self, length)

        def writePort(self, packet):  # noqa: N802 (SDK name)
            return self.clock.write(self, bytes(packet))

        def clearPort(self):  # noqa: N802 (SDK name)
            self.clock.clear(self)

        def closePort(self):  # noqa: N802 (SDK name)
            if self.ser is not None and self.is_open:
                self.clock.close(self)
            super().closePort()

    class Packets(Protocol2PacketHandler):
        """The SDK's protocol 2.0 handler, taking a status packet as the answer only when
        its length fits the question; one that does not is a corrupt reply, and the
        line must be quiet before the next transaction (it may be a late answer to an
        earlier one)."""

        def _fits(self, port, rxpacket, expected: int) -> bool:
            # the length field: the SDK's removeStuffing corrects it but leaves the
            # list as long as it was on the wire
            if (rxpacket[5] | (rxpacket[6] << 8)) + 7 == expected:
                return True
            port.clock.expect_stale()
            return False

        def txRxPacket(self, port, txpacket):  # noqa: N802 (SDK name)
            rxpacket, result, error = super().txRxPacket(port, txpacket)
            if result == sdk.COMM_SUCCESS and rxpacket is not None:
                instruction = txpacket[7]
                if instruction == sdk.INST_READ:
                    expected = 11 + (txpacket[10] | (txpacket[11] << 8))
                elif instruction == sdk.INST_PING:
                    expected = 14
                else:
                    expected = 11
                if not self._fits(port, rxpacket, expected):
                    return rxpacket, sdk.COMM_RX_CORRUPT, 0
            return rxpacket, result, error

        def readRx(self, port, dxl_id, length):  # noqa: N802 (SDK name)
            result = sdk.COMM_TX_FAIL
            while True:
                rxpacket, result = self.rxPacket(port, False)
                if result != sdk.COMM_SUCCESS or rxpacket[4] == dxl_id:
                    break
            if result != sdk.COMM_SUCCESS:
                return [], result, 0
            if not self._fits(port, rxpacket, 11 + length):
                return [], sdk.COMM_RX_CORRUPT, 0
            return rxpacket[9:9 + length], result, rxpacket[8]

        def fastSyncReadRx(self, port, dxl_id, length):  # noqa: N802 (SDK name)
            rxpacket, result = self.rxPacket(port, True)
            if result != sdk.COMM_SUCCESS:
                return [], result, 0
            if rxpacket[4] != dxl_id or not self._fits(port, rxpacket, 8 + length):
                return [], sdk.COMM_RX_CORRUPT, 0
            return rxpacket[8:8 + length], result, rxpacket[8]

    class SyncRead(sdk.GroupSyncRead):
        """GroupSyncRead that reads every servo's reply even after one fails, and keeps
        each reply's result and error byte (the SDK's own discards the error byte);
        the same for Fast Sync Read (:meth:`fast_read`)."""

        def rxPacket(self):  # noqa: N802 (SDK name)
            self.results, self.errors = {}, {}
            overall = sdk.COMM_SUCCESS
            for dxl_id in self.data_dict:
                data, result, error = self.ph.readRx(self.port, dxl_id, self.data_length)
                self.results[dxl_id], self.errors[dxl_id] = result, error
                if result == sdk.COMM_SUCCESS and len(data) == self.data_length:
                    self.data_dict[dxl_id] = data
                else:
                    self.results[dxl_id] = result if result != sdk.COMM_SUCCESS else sdk.COMM_RX_CORRUPT
                    overall = self.results[dxl_id]
            self.last_result = overall == sdk.COMM_SUCCESS
            return overall

        def fast_read(self):
            """One Fast Sync Read: each servo's part of the one status packet."""
            result = self.fastSyncReadTxPacket()
            self.results, self.errors = {}, {}
            if result == sdk.COMM_SUCCESS:
                part = self.data_length + 4  # error, id, data, crc
                raw, result, _ = self.ph.fastSyncReadRx(self.port, sdk.BROADCAST_ID,
                                                        part * len(self.data_dict))
                for k in range(0, len(raw) - part + 1, part):
                    dxl_id = raw[k + 1]
                    if dxl_id in self.data_dict:
                        self.data_dict[dxl_id] = raw[k + 2:k + 2 + self.data_length]
                        self.results[dxl_id], self.errors[dxl_id] = sdk.COMM_SUCCESS, raw[k]
            for dxl_id in self.data_dict:
                if dxl_id not in self.results:
                    self.results[dxl_id] = result if result != sdk.COMM_SUCCESS else sdk.COMM_RX_CORRUPT
            self.last_result = all(r == sdk.COMM_SUCCESS for r in self.results.values())
            return sdk.COMM_SUCCESS if self.last_result else result

        def isAvailable(self, dxl_id, address, data_length):  # noqa: N802 (SDK name)
            if getattr(self, "results", {}).get(dxl_id) != sdk.COMM_SUCCESS:
                return False
            if address < self.start_address or self.start_address + self.data_length - data_length < address:
                return False
            return True

    return Port, Packets, SyncRead


class DynamixelBus:
    """The arm's servos on one bus. Use :meth:`open` (or as a context manager)."""

    def __init__(self, config: BusConfig, model: ArmModel | None = None, clock=None) -> None:
        self.config = config
        self.model = model or default_model()
        #: Where time comes from: the wall clock, or the emulated arm's simulated clock.
        self.clock = clock if clock is not None else WallClock()
        self.joint_ids = [j.servo_id for j in self.model.joints]
        self.gripper_id = self.model.gripper.servo_id
        self.ids = self.joint_ids + [self.gripper_id]
        self.units = self.model.servo
        self._sdk = _sdk()
        Port, Packets, SyncRead = _make_classes()
        self.port = Port(config.port, self.clock)
        self.latency = self._latency()
        self.port.latency_ms = self.latency * 1000.0
        self.packet = Packets()
        self._read = SyncRead(self.port, self.packet, *PRESENT_BLOCK)
        for i in self.joint_ids:
            self._read.addParam(i)
        self._read_watchdog = SyncRead(self.port, self.packet, A["bus_watchdog"], 1)
        for i in self.ids:
            self._read_watchdog.addParam(i)
        self._write = self._sdk.GroupSyncWrite(self.port, self.packet, A["goal_velocity"], 4)
        self._write_pos = self._sdk.GroupSyncWrite(self.port, self.packet, A["goal_position"], 4)
        self._write_gripper = self._sdk.GroupSyncWrite(self.port, self.packet, A["goal_position"], 4)
        self._velocity_limit_units = int(self.units.velocity_units_from_rad_s(
            self.model.velocity_limit.min()))
        g = self.model.gripper
        self._gripper_range = (min(g.closed_position, g.open_position),
                               max(g.closed_position, g.open_position))
        self._last_good: BusState | None = None
        self._fail_since: float | None = None
        self._gripper_goal: int | None = None
        self.is_open = False
        self.cycles = 0
        self.failed_reads = 0
        self.settings_written: list[tuple[int, str, int]] = []  # (servo, register, value)
        #: Read with Fast Sync Read (from the config; may be switched between cycles).
        self.fast_sync_read = config.fast_sync_read
        self.last_stop: StopReport | None = None

    def _latency(self) -> float:
        if self.config.latency is not None:
            return self.config.latency
        found = adapter_latency(self.config.port)
        if found is None:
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

    def _write_item(self, dxl_id: int, name: str, value: int, what: str | None = None) -> None:
        """A set-up write of one register, retried on a lost reply (it is idempotent)."""
        item = ct.BY_NAME[name]
        data = list((int(value) & ((1 << (8 * item.size)) - 1)).to_bytes(item.size, "little"))
        for _ in range(3):
            result, error = self._io(lambda: self.packet.writeTxRx(self.port, dxl_id, item.address,
                                                                   item.size, data))
            if result == self._sdk.COMM_SUCCESS:
                break
        self._check(dxl_id, what or f"write {name}", result, error)

    def _read_block(self, dxl_id: int, address: int, length: int, what: str) -> bytes:
        for _ in range(3):
            data, result, error = self._io(lambda: self.packet.readTxRx(self.port, dxl_id, address, length))
            if result == self._sdk.COMM_SUCCESS:
                break
        self._check(dxl_id, what, result, error)
        return bytes(data)

    def _settings(self, dxl_id: int) -> dict[str, int]:
        """Every register in :data:`SETTINGS_BLOCK`, by name."""
        start, length = SETTINGS_BLOCK
        block = self._read_block(dxl_id, start, length, "read settings")
        return {item.name: from_le(block[item.address - start:item.address - start + item.size], item.signed)
                for item in ct.ITEMS if start <= item.address and item.address + item.size <= start + length}

    def _wanted(self, dxl_id: int, found: dict[str, int]) -> tuple[dict[str, int], list[tuple]]:
        """(the bus's own settings that differ: {register: value}; the model's joint
        convention broken: [(register, found, needed, value to write)])."""
        gripper = dxl_id == self.gripper_id
        own = {"operating_mode": self.config.gripper_mode if gripper else self.config.joint_mode,
               "return_delay_time": 0}
        if gripper:
            own["current_limit"] = self.units.current_units_from_amps(self.model.gripper.current_limit)
        differs = {k: v for k, v in own.items() if found[k] != v}
        broken = []
        if not gripper and found["velocity_limit"] < self._velocity_limit_units:
            broken.append(("velocity_limit", found["velocity_limit"], f">= {self._velocity_limit_units}",
                           self._velocity_limit_units))
        if found["drive_mode"] & DRIVE_MODE_REVERSE:
            broken.append(("drive_mode", found["drive_mode"], "bit 0 (reverse) clear",
                           found["drive_mode"] & ~DRIVE_MODE_REVERSE))
        if found["homing_offset"] != 0:
            broken.append(("homing_offset", found["homing_offset"], 0, 0))
        return differs, broken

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
            self._start()
        except BaseException:
            self.port.closePort()
            self.is_open = False
            raise
        return self

    def _start(self) -> None:
        needed_model = self.units.model_number
        for dxl_id in self.ids:
            for _ in range(3):  # a servo may still be starting up
                model_number, result, error = self._io(lambda: self.packet.ping(self.port, dxl_id))
                if result == self._sdk.COMM_SUCCESS:
                    break
            self._check(dxl_id, "ping", result, error)
            if model_number != needed_model:
                raise BusError(f"servo {dxl_id} is model {model_number}, expected an "
                               f"XM430-W350 ({needed_model})", dxl_id)
        found = {i: self._settings(i) for i in self.ids}
        plans = {}
        for dxl_id in self.ids:
            bits = found[dxl_id]["hardware_error_status"]
            if bits:
                names = ct.hardware_error_text(bits)
                raise HardwareError(f"servo {dxl_id} has a hardware error latched: {names} "
                                    f"(Hardware Error Status {bits:#04x}); power it off and on "
                                    f"(or reboot it) before moving", dxl_id, bits, names)
            differs, broken = self._wanted(dxl_id, found[dxl_id])
            if broken and not self.config.configure:
                name, value, needed, _ = broken[0]
                item = ct.BY_NAME[name]
                more = f" (and {len(broken) - 1} more on this servo)" if len(broken) > 1 else ""
                raise ServoSettingError(
                    f"servo {dxl_id}: {name.replace('_', ' ').title()} ({item.address}) is {value}, "
                    f"the arm model needs {needed}{more}; fix it or run with --configure to "
                    f"write it", dxl_id, name, value, needed)
            differs.update({name: value for name, _, _, value in broken})
            plans[dxl_id] = differs
        for dxl_id, differs in plans.items():
            eeprom = {k: v for k, v in differs.items() if ct.BY_NAME[k].eeprom}
            if eeprom and found[dxl_id]["torque_enable"]:
                self._write_item(dxl_id, "torque_enable", 0, "torque off")
                found[dxl_id]["torque_enable"] = 0
            for name, value in differs.items():
                self._write_item(dxl_id, name, value, f"set {name.replace('_', ' ')}")
                self.settings_written.append((dxl_id, name, value))
        self.arm_watchdog({i: found[i]["bus_watchdog"] for i in self.ids})
        for dxl_id in self.ids:
            if not found[dxl_id]["torque_enable"]:
                self._write_item(dxl_id, "torque_enable", 1, "torque on")

    def arm_watchdog(self, present: dict[int, int] | None = None) -> None:
        """Make every servo's Bus Watchdog its configured value, writing only where it
        differs. A tripped watchdog (255) refuses goal velocities until cleared (0).
        ``present``: the values if known, else they are read (one sync read)."""
        wd = min(int(round(self.config.watchdog / ct.WATCHDOG_UNIT)), 127)
        if present is None:
            self._io(self._read_watchdog.txRxPacket)
            present = {i: (self._read_watchdog.data_dict[i][0]
                           if self._read_watchdog.isAvailable(i, A["bus_watchdog"], 1) else None)
                       for i in self.ids}
        for dxl_id in self.ids:
            value = present.get(dxl_id)
            if value == wd:
                continue
            if value != 0:
                self._write_item(dxl_id, "bus_watchdog", 0, "clear bus watchdog")
            if wd:
                self._write_item(dxl_id, "bus_watchdog", wd, "set bus watchdog")

    # ------------------------------------------------------------------ cycle

    def read_state(self) -> BusState:
        """One sync read (retried once). Holds the last good state for ``hold_window``."""
        now = self.clock.now()
        attempt = 0
        read = self._read.fast_read if self.fast_sync_read else self._read.txRxPacket
        while True:
            attempt += 1
            result = self._io(read)
            self._alerts()
            ok = [self._read.isAvailable(i, *PRESENT_BLOCK) for i in self.joint_ids]
            if all(ok):
                raw = [_PRESENT.unpack(bytes(self._read.data_dict[i])) for i in self.joint_ids]
                vel = [r[0] for r in raw]
                ticks = [r[1] for r in raw]
                state = BusState(self.units.rad_from_ticks(ticks),
                                 self.units.rad_s_from_velocity_units(vel), now, False)
                self._last_good, self._fail_since = state, None
                self.cycles += 1
                return state
            # Retry once; with no good state yet to stand in, keep trying for the window.
            if attempt >= 2 and (self._last_good is not None
                                 or self.clock.now() - now > self.config.hold_window):
                break
        self.failed_reads += 1
        bad = next(i for i, good in zip(self.joint_ids, ok) if not good)
        text = self._text(self._read.results.get(bad, result))
        if self._fail_since is None:
            self._fail_since = now
        if self._last_good is None or now - self._fail_since > self.config.hold_window:
            self.stop()
            raise BusError(f"servo {bad}: no valid reply for "
                           f"{(now - self._fail_since) * 1000:.0f} ms ({text}); stopped the arm",
                           bad, text)
        self.cycles += 1
        return BusState(self._last_good.q, self._last_good.v, now, True)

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

    def _sync_write(self, group, ids, values: list[int], what: str) -> None:
        """One sync write of a 4-byte item to ``ids`` (``values`` in servo units)."""
        for dxl_id, u in zip(ids, values):
            data = list((u & 0xFFFFFFFF).to_bytes(4, "little"))
            if not group.changeParam(dxl_id, data):
                group.addParam(dxl_id, data)
        result = self._io(group.txPacket)
        if result != self._sdk.COMM_SUCCESS:
            raise BusError(f"sync write of {what} failed: {self._text(result)}", None,
                           self._text(result))

    def write_velocities(self, v) -> None:
        """Goal Velocity [rad/s] for the four joints, in one sync write."""
        per_unit = self.units.rad_s_per_velocity_unit
        limit = self._velocity_limit_units
        units = [max(-limit, min(limit, round(value / per_unit)))
                 for value in np.asarray(v, dtype=float).tolist()]
        self._sync_write(self._write, self.joint_ids, units, "goal velocities")

    def write_positions(self, q) -> None:
        """Goal Position [rad] for the four joints in one sync write (position mode)."""
        ticks = self.units.ticks_from_rad(np.asarray(q, float)).tolist()
        self._sync_write(self._write_pos, self.joint_ids, ticks, "goal positions")

    def write_gripper(self, position: float) -> None:
        """Goal Position [rad] of the gripper servo, kept within its open/closed range:
        a sync write with no reply to wait for, sent only when the goal changes."""
        lo, hi = self._gripper_range
        ticks = int(self.units.ticks_from_rad(min(hi, max(lo, position))))
        if ticks == self._gripper_goal:
            return
        self._sync_write(self._write_gripper, [self.gripper_id], [ticks], "gripper goal position")
        self._gripper_goal = ticks

    def read_gripper(self) -> tuple[float, float]:
        """The gripper servo's Present Position [rad] and Present Current [A]."""
        start = A["present_current"]
        data = self._read_block(self.gripper_id, start, A["present_position"] + 4 - start,
                                "read the gripper")
        current = from_le(data[:2], signed=True)
        ticks = from_le(data[A["present_position"] - start:], signed=True)
        return float(self.units.rad_from_ticks(ticks)), float(self.units.amps_from_current_units(current))

    def stop(self) -> StopReport:
        """Command the arm to rest, whatever state the port was left in.

        Clears the SDK's busy flag (set by a transaction that was cut short, e.g. by an
        exception inside a reply wait), writes zero goal velocity twice (in position
        mode: the last good position), reads each joint's Goal Velocity back and
        leaves torque on. Never raises for a failed step; a KeyboardInterrupt that
        arrives meanwhile (a second Ctrl-C) is held until every step has been tried,
        then raised."""
        interrupted = False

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

        velocity_mode = self.config.joint_mode == ct.MODE_VELOCITY
        if velocity_mode:
            rest = lambda: self.write_velocities(np.zeros(len(self.joint_ids)))  # noqa: E731
        else:
            rest = lambda: self._last_good is not None and self.write_positions(self._last_good.q)  # noqa: E731
        writes = sum(attempt(rest) for _ in range(2))
        goal = {}
        if velocity_mode:
            for dxl_id in self.joint_ids:
                out = []
                attempt(lambda i=dxl_id: out.append(self.packet.read4ByteTxRx(self.port, i, A["goal_velocity"])))
                value, result = (out[0][0], out[0][1]) if out else (None, -1)
                goal[dxl_id] = (value - (1 << 32) if value >= 1 << 31 else value) \
                    if result == self._sdk.COMM_SUCCESS else None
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
