"""The Dynamixel XM430-W350 control table (protocol 2.0), from the ROBOTIS e-Manual.

One :class:`Item` per register: address, size in bytes, EEPROM or RAM, access and the
factory default. EEPROM items (addresses below 64) can only be written with torque off.
The model number a servo answers with is the arm model's (``model.servo.model_number``).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache


@dataclass(frozen=True)
class Item:
    name: str
    address: int
    size: int
    eeprom: bool
    writable: bool
    default: int = 0
    signed: bool = False


ITEMS = (
    Item("model_number", 0, 2, True, False, 0),
    Item("model_information", 2, 4, True, False, 0),
    Item("firmware_version", 6, 1, True, False, 48),
    Item("id", 7, 1, True, True, 1),
    Item("baud_rate", 8, 1, True, True, 1),
    Item("return_delay_time", 9, 1, True, True, 250),
    Item("drive_mode", 10, 1, True, True, 0),
    Item("operating_mode", 11, 1, True, True, 3),
    Item("secondary_id", 12, 1, True, True, 255),
    Item("protocol_type", 13, 1, True, True, 2),
    Item("homing_offset", 20, 4, True, True, 0, signed=True),
    Item("moving_threshold", 24, 4, True, True, 10),
    Item("temperature_limit", 31, 1, True, True, 80),
    Item("max_voltage_limit", 32, 2, True, True, 160),
    Item("min_voltage_limit", 34, 2, True, True, 95),
    Item("pwm_limit", 36, 2, True, True, 885),
    Item("current_limit", 38, 2, True, True, 1193),
    Item("velocity_limit", 44, 4, True, True, 200),
    Item("max_position_limit", 48, 4, True, True, 4095),
    Item("min_position_limit", 52, 4, True, True, 0),
    Item("startup_configuration", 60, 1, True, True, 0),
    Item("shutdown", 63, 1, True, True, 52),
    Item("torque_enable", 64, 1, False, True, 0),
    Item("led", 65, 1, False, True, 0),
    Item("status_return_level", 68, 1, False, True, 2),
    Item("registered_instruction", 69, 1, False, False, 0),
    Item("hardware_error_status", 70, 1, False, False, 0),
    Item("velocity_i_gain", 76, 2, False, True, 1920),
    Item("velocity_p_gain", 78, 2, False, True, 100),
    Item("position_d_gain", 80, 2, False, True, 0),
    Item("position_i_gain", 82, 2, False, True, 0),
    Item("position_p_gain", 84, 2, False, True, 800),
    Item("feedforward_2nd_gain", 88, 2, False, True, 0),
    Item("feedforward_1st_gain", 90, 2, False, True, 0),
    Item("bus_watchdog", 98, 1, False, True, 0),
    Item("goal_pwm", 100, 2, False, True, 885, signed=True),
    Item("goal_current", 102, 2, False, True, 1193, signed=True),
    Item("goal_velocity", 104, 4, False, True, 0, signed=True),
    Item("profile_acceleration", 108, 4, False, True, 0),
    Item("profile_velocity", 112, 4, False, True, 0),
    Item("goal_position", 116, 4, False, True, 2048, signed=True),
    Item("realtime_tick", 120, 2, False, False, 0),
    Item("moving", 122, 1, False, False, 0),
    Item("moving_status", 123, 1, False, False, 0),
    Item("present_pwm", 124, 2, False, False, 0, signed=True),
    Item("present_current", 126, 2, False, False, 0, signed=True),
    Item("present_velocity", 128, 4, False, False, 0, signed=True),
    Item("present_position", 132, 4, False, False, 2048, signed=True),
    Item("velocity_trajectory", 136, 4, False, False, 0, signed=True),
    Item("position_trajectory", 140, 4, False, False, 0, signed=True),
    Item("present_input_voltage", 144, 2, False, False, 120),
    Item("present_temperature", 146, 1, False, False, 30),
)

BY_NAME = {item.name: item for item in ITEMS}
TABLE_SIZE = 147
EEPROM_END = 64  # addresses below are EEPROM

# Operating modes (address 11)
MODE_CURRENT, MODE_VELOCITY, MODE_POSITION, MODE_EXTENDED_POSITION = 0, 1, 3, 4
MODE_CURRENT_POSITION, MODE_PWM = 5, 16
OPERATING_MODES = (MODE_CURRENT, MODE_VELOCITY, MODE_POSITION, MODE_EXTENDED_POSITION,
                   MODE_CURRENT_POSITION, MODE_PWM)

# Hardware Error Status bits (address 70)
HW_INPUT_VOLTAGE, HW_OVERHEATING, HW_MOTOR_ENCODER, HW_ELECTRICAL_SHOCK, HW_OVERLOAD = 0, 2, 3, 4, 5
HARDWARE_ERROR_BITS = {
    HW_INPUT_VOLTAGE: "input voltage",
    HW_OVERHEATING: "overheating",
    HW_MOTOR_ENCODER: "motor encoder",
    HW_ELECTRICAL_SHOCK: "electrical shock",
    HW_OVERLOAD: "overload",
}

#: Baud Rate register value (address 8) -> bits per second.
BAUD_RATES = {0: 9600, 1: 57600, 2: 115200, 3: 1_000_000, 4: 2_000_000, 5: 3_000_000,
              6: 4_000_000, 7: 4_500_000}

#: [bit/s] The bus rate the OpenMANIPULATOR-X's servos are set to (ROBOTIS ships the arm
#: at 1 Mbps; a servo's factory default is 57 600): every default baud is this one.
DEFAULT_BAUD = 1_000_000

#: Bus Watchdog unit [s] (address 98).
WATCHDOG_UNIT = 0.020
#: Bus Watchdog's value once it has tripped: goals are refused until it is cleared (0).
WATCHDOG_TRIPPED = 255
#: Return Delay Time unit [s] (address 9).
RETURN_DELAY_UNIT = 2e-6


def hardware_error_text(bits: int) -> str:
    """Names of the set Hardware Error Status bits, e.g. ``"overload"``."""
    names = [name for bit, name in HARDWARE_ERROR_BITS.items() if bits & (1 << bit)]
    return ", ".join(names) if names else "no error bits"


@lru_cache(maxsize=1024)
def items_at(address: int, size: int) -> tuple[Item, ...]:
    """The items overlapping [address, address + size), by address."""
    return tuple(it for it in ITEMS if it.address < address + size and address < it.address + it.size)
