"""Reading the arm model's TOML file: every key checked, every error naming the file and
the key (:class:`ModelError`)."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any, Mapping

from bob_opt.errors import ModelError
from bob_opt.model.arm_model import (ArmModel, DHRow, Gripper, Joint, LinkMass, ServoUnits,
                                     Tool)


def load(path: Path) -> ArmModel:
    """Load and validate the arm model TOML file at ``path``."""
    src = str(path)
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except FileNotFoundError:
        raise ModelError("path", "arm model file not found", src) from None
    except tomllib.TOMLDecodeError as exc:
        raise ModelError("file", f"not valid TOML ({exc})", src) from None
    return _parse_model(data, src)


def _parse_model(data: Mapping[str, Any], src: str) -> ArmModel:
    def num(table: Mapping[str, Any], key: str, where: str, positive: bool = False) -> float:
        if key not in table:
            raise ModelError(f"{where}.{key}", "missing", src)
        value = table[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ModelError(f"{where}.{key}", f"expected a number, got {value!r}", src)
        if not math.isfinite(value):
            raise ModelError(f"{where}.{key}", "must be finite", src)
        if positive and value <= 0:
            raise ModelError(f"{where}.{key}", f"must be > 0, got {value}", src)
        return float(value)

    def integer(table: Mapping[str, Any], key: str, where: str) -> int:
        value = table.get(key)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ModelError(f"{where}.{key}", f"expected an integer, got {value!r}", src)
        return value

    def table(key: str) -> Any:
        if key not in data:
            raise ModelError(key, "missing", src)
        return data[key]

    servo_t = table("servo")
    servo = ServoUnits(
        model_number=integer(servo_t, "model_number", "servo"),
        ticks_per_rev=integer(servo_t, "ticks_per_rev", "servo"),
        zero_tick=integer(servo_t, "zero_tick", "servo"),
        velocity_unit_rpm=num(servo_t, "velocity_unit_rpm", "servo", positive=True),
        current_unit_ma=num(servo_t, "current_unit_ma", "servo", positive=True),
        stall_torque=num(servo_t, "stall_torque", "servo", positive=True),
        stall_current=num(servo_t, "stall_current", "servo", positive=True),
        no_load_speed_rpm=num(servo_t, "no_load_speed_rpm", "servo", positive=True),
        gear_ratio=num(servo_t, "gear_ratio", "servo", positive=True),
        profile_acceleration_unit_rpm2=num(servo_t, "profile_acceleration_unit_rpm2", "servo", positive=True),
        rotor_inertia=num(servo_t, "rotor_inertia", "servo", positive=True),
        coulomb_friction=num(servo_t, "coulomb_friction", "servo"),
        viscous_friction=num(servo_t, "viscous_friction", "servo"),
        backdrive_stiction=num(servo_t, "backdrive_stiction", "servo"),
    )

    joints_t = table("joints")
    joints = []
    for i, jt in enumerate(joints_t):
        where = f"joints[{i}]"
        joint = Joint(
            name=str(jt.get("name", f"joint{i + 1}")),
            servo_id=integer(jt, "servo_id", where),
            lower=num(jt, "lower", where),
            upper=num(jt, "upper", where),
            velocity_limit=num(jt, "velocity_limit", where, positive=True),
            acceleration_limit=num(jt, "acceleration_limit", where, positive=True),
            jerk_limit=num(jt, "jerk_limit", where, positive=True),
            trajectory_velocity=(num(jt, "trajectory_velocity", where, positive=True)
                                 if "trajectory_velocity" in jt else 0.0),
        )
        if joint.trajectory_velocity > joint.velocity_limit:
            raise ModelError(f"{where}.trajectory_velocity", "must not exceed velocity_limit", src)
        if joint.lower >= joint.upper:
            raise ModelError(f"{where}", f"lower {joint.lower} >= upper {joint.upper}", src)
        joints.append(joint)
    if not joints:
        raise ModelError("joints", "no joints defined", src)

    chain = []
    used = set()
    for i, row in enumerate(table("chain")):
        where = f"chain[{i}]"
        joint_no = row.get("joint")
        if joint_no is not None:
            if isinstance(joint_no, bool) or not isinstance(joint_no, int):
                raise ModelError(f"{where}.joint", f"expected an integer, got {joint_no!r}", src)
            if not 1 <= joint_no <= len(joints):
                raise ModelError(f"{where}.joint", f"must be 1..{len(joints)}", src)
            if joint_no in used:
                raise ModelError(f"{where}.joint", f"joint {joint_no} used twice", src)
            used.add(joint_no)
        chain.append(
            DHRow(
                frame=str(row.get("frame", f"frame{i + 1}")),
                alpha=num(row, "alpha", where),
                a=num(row, "a", where),
                theta=num(row, "theta", where),
                d=num(row, "d", where),
                joint=None if joint_no is None else joint_no - 1,
            )
        )
    if used != set(range(1, len(joints) + 1)):
        missing = sorted(set(range(1, len(joints) + 1)) - used)
        raise ModelError("chain", f"joints {missing} appear in no chain row", src)

    g = table("gripper")
    gripper = Gripper(
        name=str(g.get("name", "gripper")),
        servo_id=integer(g, "servo_id", "gripper"),
        closed_position=num(g, "closed_position", "gripper"),
        open_position=num(g, "open_position", "gripper"),
        closed_opening=num(g, "closed_opening", "gripper"),
        open_opening=num(g, "open_opening", "gripper", positive=True),
        current_limit=num(g, "current_limit", "gripper", positive=True),
        inertia=num(g, "inertia", "gripper", positive=True),
        finger_mass=num(g, "finger_mass", "gripper", positive=True),
        rack=num(g, "rack", "gripper", positive=True),
    )
    if gripper.open_position == gripper.closed_position:
        raise ModelError("gripper.open_position", "equals closed_position", src)

    tools = {}
    for name, tt in table("tools").items():
        where = f"tools.{name}"
        tools[name] = Tool(
            name=name,
            L4=num(tt, "L4", where),
            L5=num(tt, "L5", where),
            description=str(tt.get("description", "")),
        )
    if not tools:
        raise ModelError("tools", "no tools defined", src)

    ids = [j.servo_id for j in joints] + [gripper.servo_id]
    if len(set(ids)) != len(ids):
        raise ModelError("servo_id", f"servo IDs are not unique: {ids}", src)

    rest = data.get("rest_pose")
    if (not isinstance(rest, list) or len(rest) != len(joints)
            or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in rest)):
        raise ModelError("rest_pose", f"expected {len(joints)} joint angles [rad], got {rest!r}", src)
    masses = []
    frame_names = {row.frame for row in chain}
    for i, mt in enumerate(data.get("masses", [])):
        where = f"masses[{i}]"
        frame = str(mt.get("frame", ""))
        if frame not in frame_names:
            raise ModelError(f"{where}.frame", f"unknown frame {frame!r}", src)
        com = mt.get("com")
        if not isinstance(com, list) or len(com) != 3:
            raise ModelError(f"{where}.com", "expected [x, y, z] in metres", src)
        inertia = mt.get("inertia", [])
        if inertia and (not isinstance(inertia, list) or len(inertia) != 6):
            raise ModelError(f"{where}.inertia", "expected [ixx, iyy, izz, ixy, ixz, iyz]", src)
        masses.append(LinkMass(frame, num(mt, "mass", where, positive=True), tuple(float(v) for v in com),
                               tuple(float(v) for v in inertia)))
    return ArmModel(
        name=str(data.get("name", "arm")),
        chain=tuple(chain),
        joints=tuple(joints),
        gripper=gripper,
        tools=tools,
        servo=servo,
        rest_pose=tuple(float(v) for v in rest),
        masses=tuple(masses),
        source=src,
    )
