"""The Dynamixel bus over dynamixel-sdk, protocol 2.0: the real-hardware path.

One control cycle is one sync read of Present Velocity + Present Position (addresses
128-135, 8 bytes per servo) and one sync write of Goal Velocity (104) to the joints.
The gripper (position mode) is written only when its goal changes.

Safety rules, enforced here and nowhere else:

* Data from a failed read is never used. dynamixel-sdk's ``GroupSyncRead.getData``
  returns 0 for a servo whose reply failed (0 ticks is -pi rad), so availability is
  checked per servo, every cycle.
* A failed read is retried once; then the last good state is held for at most
  ``hold_window`` (default 100 ms), marked stale. After that: safe stop (all goal
  velocities 0) and :class:`BusError`, naming the servo and the result.
* A reply with the alert bit set: read Hardware Error Status (70), safe stop, and
  :class:`HardwareError` naming the servo and the bits.
* A vanished port (I/O error) is a :class:`BusError` too.
"""

from __future__ import annotations

import logging
import struct
from dataclasses import dataclass

import numpy as np

from bob_opt.errors import BusError, HardwareError
from bob_opt.hardware import control_table as ct
from bob_opt.hardware.clock import WallClock
from bob_opt.model.arm_model import ArmModel, default_model

log = logging.getLogger(__name__)

PRESENT_BLOCK = (128, 8)  # Present Velocity (4) + Present Position (4)
_PRESENT = struct.Struct("<ii")


@dataclass(frozen=True)
class BusConfig:
    """Bus settings.

    Attributes:
        port: Serial device, e.g. ``/dev/ttyUSB0`` (or the emulator's pseudo-terminal).
        baud: [bit/s].
        gripper_mode: Operating mode of the gripper servo: 3 (position) or 5
            (current-based position).
        watchdog: Bus Watchdog [s] (rounded to 20 ms units): the servos stop by
            themselves when the host goes quiet for this long. 0 disables it.
        hold_window: How long [s] the last good state may stand in for failed reads.
        latency: Extra reply timeout [s] per read for the adapter's latency
            (an FTDI adapter's default latency timer is 16 ms; 1 ms on the emulator).
        torque_on_close: ``"hold"`` (keep torque on, goal velocities 0) or ``"release"``.
        joint_mode: Operating mode of the joints: 1 (velocity, the executor's) or 3
            (position, for the position-streaming baseline).
    """

    port: str
    baud: int = 1_000_000
    gripper_mode: int = ct.MODE_CURRENT_POSITION
    watchdog: float = 0.1
    hold_window: float = 0.1
    latency: float = 0.016
    torque_on_close: str = "hold"
    joint_mode: int = ct.MODE_VELOCITY


@dataclass(frozen=True)
class BusState:
    """One cycle's measurement. q [rad], v [rad/s] per joint; ``stale`` when the last
    good state is standing in for a failed read; t [s] the bus clock's time when the
    read began (:attr:`DynamixelBus.clock`)."""

    q: np.ndarray
    v: np.ndarray
    t: float
    stale: bool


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

    class SyncRead(sdk.GroupSyncRead):
        """GroupSyncRead that reads every servo's reply even after one fails, and keeps
        each reply's result and error byte (the SDK's own discards the error byte)."""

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
        self.units = self.model.servo
        self._sdk = _sdk()
        Port, Packets, SyncRead = _make_classes()
        self.port = Port(config.port, self.clock)
        self.port.latency_ms = config.latency * 1000.0
        self.packet = Packets()
        self._read = SyncRead(self.port, self.packet, *PRESENT_BLOCK)
        for i in self.joint_ids:
            self._read.addParam(i)
        self._write = self._sdk.GroupSyncWrite(self.port, self.packet, 104, 4)
        self._write_pos = self._sdk.GroupSyncWrite(self.port, self.packet, 116, 4)
        self._velocity_limit_units = int(self.units.velocity_units_from_rad_s(
            self.model.velocity_limit.min()))
        self._last_good: BusState | None = None
        self._fail_since: float | None = None
        self._gripper_goal: int | None = None
        self.is_open = False
        self.cycles = 0
        self.failed_reads = 0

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

    def _write1(self, dxl_id: int, address: int, value: int, what: str) -> None:
        """A set-up write, retried on a lost reply (the writes are idempotent)."""
        for _ in range(3):
            result, error = self._io(lambda: self.packet.write1ByteTxRx(self.port, dxl_id, address, value))
            if result == self._sdk.COMM_SUCCESS:
                break
        self._check(dxl_id, what, result, error)

    def _io(self, fn):
        try:
            return fn()
        except (BusError, HardwareError):
            raise
        except Exception as exc:  # pyserial's SerialException, OSError from a vanished port
            raise BusError(f"port {self.config.port}: {type(exc).__name__}: {exc}") from None

    def open(self) -> "DynamixelBus":
        """Open the port, check every servo, set modes, delay and watchdog, torque on."""
        try:
            opened = self.port.openPort()
        except Exception as exc:  # pyserial raises SerialException for a missing device
            raise BusError(f"cannot open {self.config.port}: {exc}") from None
        if not opened or not self.port.setBaudRate(self.config.baud):
            raise BusError(f"cannot open {self.config.port} at {self.config.baud} bit/s")
        self.is_open = True
        try:
            for dxl_id in self.joint_ids + [self.gripper_id]:
                for _ in range(3):  # a servo (or the emulator) may still be starting up
                    model_number, result, error = self._io(lambda: self.packet.ping(self.port, dxl_id))
                    if result == self._sdk.COMM_SUCCESS:
                        break
                self._check(dxl_id, "ping", result, error)
                if model_number != ct.MODEL_NUMBER:
                    raise BusError(f"servo {dxl_id} is model {model_number}, expected an "
                                   f"XM430-W350 ({ct.MODEL_NUMBER})", dxl_id)
            for dxl_id in self.joint_ids + [self.gripper_id]:
                self._write1(dxl_id, 64, 0, "torque off")
                mode = self.config.joint_mode if dxl_id != self.gripper_id else self.config.gripper_mode
                self._write1(dxl_id, 11, mode, "set operating mode")
                self._write1(dxl_id, 9, 0, "set return delay time")
            self.arm_watchdog()
            for dxl_id in self.joint_ids + [self.gripper_id]:
                self._write1(dxl_id, 64, 1, "torque on")
        except BaseException:
            self.port.closePort()
            self.is_open = False
            raise
        return self

    def arm_watchdog(self) -> None:
        """(Re)start the Bus Watchdog on every servo: a tripped watchdog (value 255)
        refuses goal velocities until cleared. Call before each motion."""
        wd = min(int(round(self.config.watchdog / ct.WATCHDOG_UNIT)), 127)
        for dxl_id in self.joint_ids + [self.gripper_id]:
            self._write1(dxl_id, 98, 0, "clear bus watchdog")
            if wd:
                self._write1(dxl_id, 98, wd, "set bus watchdog")

    # ------------------------------------------------------------------ cycle

    def read_state(self) -> BusState:
        """One sync read (retried once). Holds the last good state for ``hold_window``."""
        now = self.clock.now()
        attempt = 0
        while True:
            attempt += 1
            result = self._io(self._read.txRxPacket)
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
            self.safe_stop()
            raise BusError(f"servo {bad}: no valid reply for "
                           f"{(now - self._fail_since) * 1000:.0f} ms ({text}); stopped the arm",
                           bad, text)
        self.cycles += 1
        return BusState(self._last_good.q, self._last_good.v, now, True)

    def _alerts(self) -> None:
        errors = getattr(self._read, "errors", {})
        for dxl_id, error in errors.items():
            if error & 0x80:
                self.safe_stop()
                value, result, _ = self._io(lambda: self.packet.read1ByteTxRx(self.port, dxl_id, 70))
                if result != self._sdk.COMM_SUCCESS:
                    value = 0
                names = ct.hardware_error_text(value)
                raise HardwareError(f"servo {dxl_id} reports a hardware error: {names} "
                                    f"(Hardware Error Status {value:#04x}); stopped the arm",
                                    dxl_id, value, names)

    def _sync_write(self, group, values: list[int], what: str) -> None:
        """One sync write of a 4-byte item to the joints (``values`` in servo units)."""
        for dxl_id, u in zip(self.joint_ids, values):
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
        self._sync_write(self._write, units, "goal velocities")

    def write_positions(self, q) -> None:
        """Goal Position [rad] for the four joints in one sync write (position mode)."""
        ticks = self.units.ticks_from_rad(np.asarray(q, float)).tolist()
        self._sync_write(self._write_pos, ticks, "goal positions")

    def write_gripper(self, position: float) -> None:
        """Goal Position [rad] of the gripper servo (written only when it changes)."""
        ticks = int(self.units.ticks_from_rad(position))
        if ticks == self._gripper_goal:
            return
        result, error = self._io(lambda: self.packet.write4ByteTxRx(self.port, self.gripper_id, 116, ticks))
        self._check(self.gripper_id, "gripper goal position", result, error)
        self._gripper_goal = ticks

    def read_gripper(self) -> float:
        value, result, error = self._io(lambda: self.packet.read4ByteTxRx(self.port, self.gripper_id, 132))
        self._check(self.gripper_id, "read gripper position", result, error)
        if value >= 2**31:
            value -= 2**32
        return float(self.units.rad_from_ticks(value))

    def safe_stop(self) -> None:
        """All goal velocities 0 (best effort: never raises). In position mode, hold
        the last good position."""
        try:
            if self.config.joint_mode == ct.MODE_VELOCITY:
                self.write_velocities(np.zeros(len(self.joint_ids)))
            elif self._last_good is not None:
                self.write_positions(self._last_good.q)
        except Exception:  # noqa: BLE001 - stopping must not raise over the real error
            log.warning("safe stop: could not write zero velocities")

    def close(self) -> None:
        """Zero velocities, then hold or release torque, then close the port."""
        if not self.is_open:
            return
        self.safe_stop()
        if self.config.torque_on_close == "release":
            for dxl_id in self.joint_ids + [self.gripper_id]:
                try:
                    self.packet.write1ByteTxRx(self.port, dxl_id, 64, 0)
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
