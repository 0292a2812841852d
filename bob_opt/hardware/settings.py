"""Servo settings at start-up, read before anything is written, and the USB adapter's
latency timer.

The bus's own settings (operating modes, Return Delay Time 0, the gripper's Current
Limit) are written where they differ; Velocity Limit, Drive Mode's direction and Homing
Offset define the arm model's joint convention and are only checked (a mismatch is a
:class:`ServoSettingError` naming the servo, the register and both values), unless the
bus is configured to write them. A servo's torque goes off only when one of its EEPROM
items must change.
"""

from __future__ import annotations

import os
from pathlib import Path

from bob_opt.errors import BusError, HardwareError, ServoSettingError
from bob_opt.hardware import control_table as ct
from bob_opt.hardware.protocol import from_le

A = {item.name: item.address for item in ct.ITEMS}  # register addresses by name
#: The settings read at start-up: every register from 0 up to the Bus Watchdog.
SETTINGS_BLOCK = (0, A["bus_watchdog"] + 1)
#: Drive Mode bit 0: reverse direction.
DRIVE_MODE_REVERSE = 0x01
#: The SDK's default USB latency timer [s], when the adapter's cannot be read (and
#: until a port's own is measured, :meth:`~bob_opt.hardware.bus.DynamixelBus.measure_latency`).
DEFAULT_LATENCY = 0.016
#: The least latency [s] a measured port is given: its replies' timeouts keep 4 ms over
#: their wire time.
MIN_LATENCY = 0.001
#: Where Linux lists USB serial adapters, each with its ``latency_timer`` [ms].
SYSFS_USB_SERIAL = "/sys/bus/usb-serial/devices"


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


def read_settings(bus, dxl_id: int) -> dict[str, int]:
    """Every register in :data:`SETTINGS_BLOCK`, by name."""
    start, length = SETTINGS_BLOCK
    block = bus.read_registers(dxl_id, start, length, "read settings")
    return {item.name: from_le(block[item.address - start:item.address - start + item.size], item.signed)
            for item in ct.ITEMS if start <= item.address and item.address + item.size <= start + length}


def wanted_settings(bus, dxl_id: int, found: dict[str, int]
                    ) -> tuple[dict[str, int], list[tuple[str, int, object, int]]]:
    """(the bus's own settings that differ: {register: value}; the model's joint
    convention broken: [(register, found, needed, value to write)])."""
    gripper = dxl_id == bus.gripper_id
    own = {"operating_mode": bus.config.gripper_mode if gripper else bus.config.joint_mode,
           "return_delay_time": 0}
    if bus.config.velocity_gains is not None and not gripper:
        own["velocity_p_gain"], own["velocity_i_gain"] = bus.config.velocity_gains
    if gripper:
        own["current_limit"] = bus.units.current_units_from_amps(bus.model.gripper.current_limit)
    differs = {k: v for k, v in own.items() if found[k] != v}
    broken: list[tuple[str, int, object, int]] = []
    if not gripper and found["velocity_limit"] < bus.velocity_limit_units:
        broken.append(("velocity_limit", found["velocity_limit"], f">= {bus.velocity_limit_units}",
                       bus.velocity_limit_units))
    if found["drive_mode"] & DRIVE_MODE_REVERSE:
        broken.append(("drive_mode", found["drive_mode"], "bit 0 (reverse) clear",
                       found["drive_mode"] & ~DRIVE_MODE_REVERSE))
    if found["homing_offset"] != 0:
        broken.append(("homing_offset", found["homing_offset"], 0, 0))
    return differs, broken


def start_servos(bus) -> None:
    """Ping every servo and check its model; read its settings; write only what differs
    (torque off only where an EEPROM item must change); arm the watchdog; torque on."""
    needed_model = bus.units.model_number
    for dxl_id in bus.ids:
        model_number = bus.ping(dxl_id)
        if model_number != needed_model:
            raise BusError(f"servo {dxl_id} is model {model_number}, expected an "
                           f"XM430-W350 ({needed_model})", dxl_id)
    found = {i: read_settings(bus, i) for i in bus.ids}
    plans = {}
    for dxl_id in bus.ids:
        bits = found[dxl_id]["hardware_error_status"]
        if bits:
            names = ct.hardware_error_text(bits)
            raise HardwareError(f"servo {dxl_id} has a hardware error latched: {names} "
                                f"(Hardware Error Status {bits:#04x}); power it off and on "
                                f"(or reboot it) before moving", dxl_id, bits, names)
        differs, broken = wanted_settings(bus, dxl_id, found[dxl_id])
        if broken and not bus.config.configure:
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
            bus.write_register(dxl_id, "torque_enable", 0, "torque off")
            found[dxl_id]["torque_enable"] = 0
        for name, value in differs.items():
            bus.write_register(dxl_id, name, value, f"set {name.replace('_', ' ')}")
            bus.settings_written.append((dxl_id, name, value))
    bus.arm_watchdog({i: found[i]["bus_watchdog"] for i in bus.ids}, stream=False)
    current_mode = bus.config.joint_mode == ct.MODE_CURRENT
    for dxl_id in bus.ids:
        if not found[dxl_id]["torque_enable"]:
            if current_mode and dxl_id != bus.gripper_id:
                # Goal Current stands at its default (up to the Current Limit): torque on
                # with it would slam the joint. The controller takes over from zero.
                bus.write_register(dxl_id, "goal_current", 0, "goal current 0 before torque on")
            bus.write_register(dxl_id, "torque_enable", 1, "torque on")
