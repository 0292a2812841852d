"""One emulated XM430-W350's firmware: its control table, the write rules, and the loops
that turn a goal into PWM.

* **Control table** (:mod:`bob_opt.hardware.control_table`): EEPROM items refused while
  torque is on, read-only items refused, range and limit checks as the e-Manual lists
  them, torque refused while a hardware error is latched.
* **Loops**, with the control table's gains and units (current mode: the PWM that gives
  Goal Current, within Current Limit, at the present speed):
  velocity mode -- a PI on velocity units (KvP / 128, KvI / 65536 per firmware tick);
  (current-based) position mode -- a PID on ticks (KpP / 128, KpI / 65536, KpD / 16)
  behind the trapezoidal profile of Profile Velocity and Profile Acceleration.
* **Bus Watchdog**: goal velocity 0 (in current mode goal current 0) and the register at
  255 once the bus has been quiet for longer than its setting while torque is on.
"""

from __future__ import annotations

import math
import struct

from bob_opt.hardware import control_table as ct
from bob_opt.hardware import protocol as p
from bob_opt.model.arm_model import ServoUnits

#: Full PWM (the register's unit): 885 = 100 % of the supply.
PWM_MAX = 885
#: Velocity-loop integration rate of the emulated firmware [1/s].
FIRMWARE_TICKS_PER_S = 8000.0

_UNSIGNED = {1: "<B", 2: "<H", 4: "<I"}
_SIGNED = {1: "<b", 2: "<h", 4: "<i"}
#: name -> (address, reader, writer, mask): struct-based access, the emulator's hot path.
_ACCESS = {
    item.name: (item.address,
                struct.Struct((_SIGNED if item.signed else _UNSIGNED)[item.size]).unpack_from,
                struct.Struct(_UNSIGNED[item.size]).pack_into,
                (1 << (8 * item.size)) - 1)
    for item in ct.ITEMS
}
_TORQUE = ct.BY_NAME["torque_enable"].address
_WATCHDOG = ct.BY_NAME["bus_watchdog"].address
_MODE = ct.BY_NAME["operating_mode"].address
#: The firmware loop's registers in two reads: Operating Mode to Current Limit (EEPROM),
#: and Velocity I Gain to Goal Position (RAM); their layout is checked against the table.
_EEPROM_START, _EEPROM_BLOCK = 11, struct.Struct("<B12xI8xHH")
_EEPROM_NAMES = ("operating_mode", "moving_threshold", "pwm_limit", "current_limit")
_RAM_START, _RAM_BLOCK = 76, struct.Struct("<HHHHH12xB3xhiIIi")
_RAM_NAMES = ("velocity_i_gain", "velocity_p_gain", "position_d_gain", "position_i_gain",
              "position_p_gain", "bus_watchdog", "goal_current", "goal_velocity",
              "profile_acceleration", "profile_velocity", "goal_position")
_GOAL_CURRENT = _RAM_NAMES.index("goal_current")
_MOVING = struct.Struct("<B").pack_into
#: (address, size) -> the one item a write covers exactly (torque enable aside, whose
#: write has rules of its own): the usual write, checked without staging.
_WHOLE = {(item.address, item.size): item for item in ct.ITEMS if item.address != _TORQUE}
#: Present PWM, Present Current, Present Velocity, Present Position (unsigned, masked)
_PRESENT_BLOCK = struct.Struct("<HHII").pack_into


class Servo:
    """One XM430-W350's control table and firmware state.

    Attributes:
        last_packet: Emulator time [s] of the last instruction addressed to it (the Bus
            Watchdog counts from there).
        silent: It no longer answers (a fault).
        late: Extra delay [s] for its next reply (a fault), or 0.
    """

    def __init__(self, dxl_id: int, units: ServoUnits) -> None:
        self.table = bytearray(ct.TABLE_SIZE)
        for item in ct.ITEMS:
            self.set(item.name, item.default)
        self.set("id", dxl_id)
        self.set("model_number", units.model_number)
        self.units = units
        # Profile Velocity is in velocity units, Profile Acceleration in its own [rev/min^2]
        self._profile_v = units.velocity_unit_rpm * units.ticks_per_rev / 60.0  # ticks/s
        self._profile_a = units.profile_acceleration_unit_rpm2 * units.ticks_per_rev / 3600.0
        self.integral = 0.0
        self.moving_threshold = self.get("moving_threshold")
        self.profile_pos: float | None = None
        self.profile_vel = 0.0
        self.last_packet = 0.0
        self.silent = False
        self.late = 0.0

    # ------------------------------------------------------------------ registers

    def get(self, name: str) -> int:
        address, read, _, _ = _ACCESS[name]
        return read(self.table, address)[0]

    def set(self, name: str, value: int) -> None:
        address, _, write, mask = _ACCESS[name]
        write(self.table, address, int(value) & mask)

    @property
    def id(self) -> int:
        return self.table[ct.BY_NAME["id"].address]

    @property
    def torque_on(self) -> bool:
        return self.table[_TORQUE] == 1

    def error_byte(self, code: int = 0) -> int:
        """A status packet's error byte: ``code`` plus the alert bit while a hardware
        error is latched."""
        return code | (p.ALERT if self.get("hardware_error_status") else 0)

    def write(self, address: int, data: bytes) -> int:
        """Apply a write; returns the status error code (0 = success)."""
        if address < 0 or address + len(data) > ct.TABLE_SIZE or not data:
            return p.ERR_DATA_LENGTH
        whole = _WHOLE.get((address, len(data)))
        if whole is not None:  # the general path's checks, for one item
            if not whole.writable or (whole.eeprom and self.table[_TORQUE] == 1):
                return p.ERR_ACCESS
            code = self._check(whole, int.from_bytes(data, "little", signed=whole.signed))
            if code:
                return code
            self.table[address:address + len(data)] = data
            return 0
        items = ct.items_at(address, len(data))
        if not items:
            return p.ERR_ACCESS
        torque_on = self.table[_TORQUE] == 1
        for item in items:
            if not item.writable:
                return p.ERR_ACCESS
            if item.eeprom and torque_on:
                return p.ERR_ACCESS
        # the items' bytes as they would be after the write (an item may be half-covered)
        lo, hi = items[0].address, items[-1].address + items[-1].size
        staged = bytearray(self.table[lo:hi])
        staged[address - lo:address - lo + len(data)] = data
        for item in items:
            value = int.from_bytes(staged[item.address - lo:item.address - lo + item.size],
                                   "little", signed=item.signed)
            code = self._check(item, value)
            if code:
                return code
        if lo <= _TORQUE < hi and staged[_TORQUE - lo] == 1 and self.get("hardware_error_status"):
            return p.ERR_RESULT_FAIL  # torque cannot come on with a hardware error latched
        self.table[lo:hi] = staged
        if lo <= _TORQUE < hi and staged[_TORQUE - lo] == 0:
            self.integral = 0.0
        return 0

    def _check(self, item: ct.Item, value: int) -> int:
        name = item.name
        if name == "operating_mode" and value not in ct.OPERATING_MODES:
            return p.ERR_DATA_RANGE
        if name in ("torque_enable", "led") and value not in (0, 1):
            return p.ERR_DATA_RANGE
        if name == "baud_rate" and value not in ct.BAUD_RATES:
            return p.ERR_DATA_RANGE
        if name == "bus_watchdog" and not (0 <= value <= 127 or value == 255):
            return p.ERR_DATA_RANGE
        if name == "goal_velocity":
            if abs(value) > self.get("velocity_limit"):
                return p.ERR_DATA_LIMIT
            if self.get("bus_watchdog") == 255:
                return p.ERR_DATA_RANGE  # watchdog tripped: clear it (write 0) first
        if name == "goal_position" and self.get("operating_mode") in (ct.MODE_POSITION, ct.MODE_CURRENT_POSITION):
            if not self.get("min_position_limit") <= value <= self.get("max_position_limit"):
                return p.ERR_DATA_LIMIT
        return 0

    def raise_fault(self, bit: int) -> None:
        """Latch a Hardware Error Status bit; torque goes off if Shutdown selects it."""
        self.set("hardware_error_status", self.get("hardware_error_status") | (1 << bit))
        if self.get("shutdown") & (1 << bit):
            self.table[_TORQUE] = 0

    def reboot(self) -> None:
        """RAM back to its defaults, EEPROM kept, faults cleared."""
        keep = bytes(self.table[:ct.EEPROM_END])
        Servo.__init__(self, self.id, self.units)
        self.table[:ct.EEPROM_END] = keep

    # ------------------------------------------------------------------ firmware loops

    def watchdog(self, now: float) -> None:
        """The Bus Watchdog at emulator time ``now`` [s]."""
        wd = self.table[_WATCHDOG]
        if 0 < wd < 255 and self.torque_on and now - self.last_packet > wd * ct.WATCHDOG_UNIT:
            self.set("goal_velocity", 0)
            if self.table[_MODE] == ct.MODE_CURRENT:
                self.set("goal_current", 0)  # it stops driving
            self.set("bus_watchdog", 255)

    def step(self, position_ticks: float, velocity_units: float, dt: float, now: float):
        """One firmware step of ``dt`` [s] at emulator time ``now`` [s], from the present
        position [ticks] and velocity [velocity units]: the Bus Watchdog, then the loop.

        Returns:
            (torque on, PWM [-PWM Limit, PWM Limit], current cap [current units] or None):
            the cap is what the current loop allows (current and current-based position
            modes). :attr:`moving_threshold` is Moving Threshold's value, read here too.
        """
        table = self.table
        self.watchdog(now)
        mode, self.moving_threshold, pwm_limit, current_limit = _EEPROM_BLOCK.unpack_from(
            table, _EEPROM_START)
        if table[_TORQUE] != 1:
            return False, 0.0, None
        ram = _RAM_BLOCK.unpack_from(table, _RAM_START)
        out = self._loop(mode, pwm_limit, current_limit, ram, position_ticks, velocity_units, dt)
        if mode == ct.MODE_CURRENT_POSITION:
            return True, out, min(current_limit, abs(ram[_GOAL_CURRENT]))
        if mode == ct.MODE_CURRENT:
            return True, out, current_limit
        return True, out, None

    def _loop(self, mode: int, limit: int, current_limit: int, ram: tuple,
              position_ticks: float, velocity_units: float, dt: float) -> float:
        """The operating mode's loop, from the EEPROM items given and the RAM block."""
        ki_v, kp_v, kd_p, ki_p, kp_p, _, goal_current, goal_velocity, accel, speed, goal_position = ram
        if mode == ct.MODE_VELOCITY:
            err = goal_velocity - velocity_units
            # The integral accumulates once per firmware tick: with the default gains
            # that gives the ~25 ms velocity step response of a real servo.
            self.integral += err * dt * FIRMWARE_TICKS_PER_S
            ki = ki_v / 65536.0
            i_max = limit / max(ki, 1e-9)
            self.integral = max(-i_max, min(i_max, self.integral))
            out = kp_v / 128.0 * err + ki * self.integral
        elif mode in (ct.MODE_POSITION, ct.MODE_CURRENT_POSITION, ct.MODE_EXTENDED_POSITION):
            target = self._profile(float(goal_position), speed, accel, dt)
            err = target - position_ticks
            self.integral += err * dt * 1000.0
            out = (kp_p / 128.0 * err
                   + ki_p / 65536.0 * self.integral
                   - kd_p / 16.0 * velocity_units)
        elif mode == ct.MODE_CURRENT:
            # The current loop: the PWM that makes the motor give Goal Current (within
            # Current Limit) at the present speed, as far as the supply allows.
            amps = goal_current * self.units.current_unit_ma / 1000.0
            cap = current_limit * self.units.current_unit_ma / 1000.0
            amps = max(-cap, min(cap, amps))
            w = velocity_units * self.units.rad_s_per_velocity_unit
            u = amps * self.units.torque_constant / self.units.stall_torque + w / self.units.no_load_speed
            out = u * PWM_MAX
        else:
            out = 0.0
        return max(-limit, min(limit, out))

    def show_present(self, moving: bool, pwm: int, current: int, velocity: int,
                     position: int) -> None:
        """Write the present-value registers (Moving to Present Position) at once."""
        _MOVING(self.table, 122, int(moving))
        _PRESENT_BLOCK(self.table, 124, pwm & 0xFFFF, current & 0xFFFF,
                       velocity & 0xFFFFFFFF, position & 0xFFFFFFFF)

    def _profile(self, goal: float, profile_velocity: int, profile_acceleration: int,
                 dt: float) -> float:
        """The trapezoidal profile's point [ticks] towards ``goal`` (0 = a step), with
        Profile Velocity and Profile Acceleration in their register units."""
        v_max = profile_velocity * self._profile_v  # ticks/s
        a_max = profile_acceleration * self._profile_a  # ticks/s^2
        if self.profile_pos is None:
            self.profile_pos = float(self.get("present_position"))
        if v_max <= 0:
            self.profile_pos, self.profile_vel = goal, 0.0
            return goal
        dist = goal - self.profile_pos
        a = a_max if a_max > 0 else 1e9
        stop = self.profile_vel**2 / (2 * a)
        want = math.copysign(v_max, dist) if abs(dist) > stop else 0.0
        dv = max(-a * dt, min(a * dt, want - self.profile_vel))
        self.profile_vel += dv
        self.profile_pos += self.profile_vel * dt
        if (goal - self.profile_pos) * dist <= 0:
            self.profile_pos, self.profile_vel = goal, 0.0
        return self.profile_pos
