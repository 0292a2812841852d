"""One emulated XM430-W350: its control table and its firmware's write rules."""

from __future__ import annotations

import struct

from bob_opt.hardware import control_table as ct
from bob_opt.hardware import protocol as p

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


class Servo:
    """One XM430-W350's control table and firmware state."""

    def __init__(self, dxl_id: int) -> None:
        self.table = bytearray(ct.TABLE_SIZE)
        for item in ct.ITEMS:
            self.set(item.name, item.default)
        self.set("id", dxl_id)
        self.integral = 0.0
        self.profile_pos: float | None = None
        self.profile_vel = 0.0
        self.last_packet = 0.0
        self.silent = False

    def get(self, name: str) -> int:
        address, read, _, _ = _ACCESS[name]
        return read(self.table, address)[0]

    def set(self, name: str, value: int) -> None:
        address, _, write, mask = _ACCESS[name]
        write(self.table, address, int(value) & mask)

    @property
    def id(self) -> int:
        return self.table[7]

    @property
    def torque_on(self) -> bool:
        return self.table[64] == 1

    def error_byte(self, code: int = 0) -> int:
        return code | (p.ALERT if self.get("hardware_error_status") else 0)

    def write(self, address: int, data: bytes) -> int:
        """Apply a write; returns the status error code (0 = success)."""
        if address < 0 or address + len(data) > ct.TABLE_SIZE or not data:
            return p.ERR_DATA_LENGTH
        items = ct.item_at(address, len(data))
        if not items:
            return p.ERR_ACCESS
        for item in items:
            if not item.writable:
                return p.ERR_ACCESS
            if item.eeprom and self.torque_on:
                return p.ERR_ACCESS
        staged = bytearray(self.table)
        staged[address:address + len(data)] = data
        for item in items:
            value = p.from_le(staged[item.address:item.address + item.size], item.signed)
            code = self._check(item, value)
            if code:
                return code
        if 64 in range(address, address + len(data)) and staged[64] == 1 and self.get("hardware_error_status"):
            return p.ERR_RESULT_FAIL  # torque cannot come on with a hardware error latched
        self.table[:] = staged
        if any(item.name == "torque_enable" for item in items) and staged[64] == 0:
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
        self.set("hardware_error_status", self.get("hardware_error_status") | (1 << bit))
        if self.get("shutdown") & (1 << bit):
            self.table[64] = 0

    def reboot(self) -> None:
        keep = bytes(self.table[:ct.EEPROM_END])
        self.__init__(self.id)
        self.table[:ct.EEPROM_END] = keep
