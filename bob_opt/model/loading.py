"""Reading the arm model's TOML file with the task files' checker (:mod:`bob_opt._toml`):
every key checked for type and range, every table's unknown keys refused (a misspelt
key is an error, not a silently ignored setting), every error a :class:`ModelError`
naming the file and the key."""

from __future__ import annotations

from pathlib import Path

from bob_opt._toml import Table, load_toml
from bob_opt.errors import ModelError
from bob_opt.model.arm_model import (ArmModel, DHRow, Gripper, Joint, LinkMass, ServoUnits,
                                     Tool)

#: The servo table's numbers that must be > 0 (the others may be 0: friction).
_POSITIVE = ("velocity_unit_rpm", "current_unit_ma", "stall_torque", "stall_current",
             "no_load_speed_rpm", "gear_ratio", "profile_acceleration_unit_rpm2",
             "rotor_inertia")


def load(path: Path) -> ArmModel:
    """Load and validate the arm model TOML file at ``path``."""
    root = load_toml(path, ModelError, "an arm model file")
    model = _parse_model(root)
    root.done()
    return model


def _parse_model(root: Table) -> ArmModel:
    src = root.source
    name = root.string("name", "arm")

    st = root.table("servo")
    servo = ServoUnits(
        model_number=st.integer("model_number"),
        ticks_per_rev=st.integer("ticks_per_rev", min=1),
        zero_tick=st.integer("zero_tick"),
        **{key: st.number(key, positive=True) for key in _POSITIVE},
        coulomb_friction=st.number("coulomb_friction", min=0.0),
        viscous_friction=st.number("viscous_friction", min=0.0),
        backdrive_stiction=st.number("backdrive_stiction", min=0.0),
    )
    st.done()

    joints = []
    for i, jt in enumerate(root.tables("joints", min_count=1)):
        joint = Joint(
            name=jt.string("name", f"joint{i + 1}"),
            servo_id=jt.integer("servo_id", min=0, max=252),
            lower=jt.number("lower"),
            upper=jt.number("upper"),
            velocity_limit=jt.number("velocity_limit", positive=True),
            acceleration_limit=jt.number("acceleration_limit", positive=True),
            jerk_limit=jt.number("jerk_limit", positive=True),
            trajectory_velocity=(jt.number("trajectory_velocity", positive=True)
                                 if jt.has("trajectory_velocity") else 0.0),
            **{key: jt.number(key, min=0.0) if jt.has(key) else None
               for key in ("armature", "viscous_friction", "coulomb_friction")},
            torque_scale=(jt.number("torque_scale", positive=True, max=10.0)
                          if jt.has("torque_scale") else None),
        )
        jt.done()
        if joint.trajectory_velocity > joint.velocity_limit:
            raise jt.error("trajectory_velocity", "must not exceed velocity_limit")
        if joint.lower >= joint.upper:
            raise ModelError(jt.path, f"lower {joint.lower} >= upper {joint.upper}", src)
        joints.append(joint)

    chain = []
    used: set[int] = set()
    for i, row in enumerate(root.tables("chain", min_count=1)):
        joint_no = row.integer("joint", min=1, max=len(joints)) if row.has("joint") else None
        if joint_no is not None:
            if joint_no in used:
                raise row.error("joint", f"joint {joint_no} used twice")
            used.add(joint_no)
        chain.append(DHRow(frame=row.string("frame", f"frame{i + 1}"), alpha=row.number("alpha"),
                           a=row.number("a"), theta=row.number("theta"), d=row.number("d"),
                           joint=None if joint_no is None else joint_no - 1))
        row.done()
    if used != set(range(1, len(joints) + 1)):
        missing = sorted(set(range(1, len(joints) + 1)) - used)
        raise ModelError("chain", f"joints {missing} appear in no chain row", src)

    g = root.table("gripper")
    gripper = Gripper(
        name=g.string("name", "gripper"),
        servo_id=g.integer("servo_id", min=0, max=252),
        closed_position=g.number("closed_position"),
        open_position=g.number("open_position"),
        closed_opening=g.number("closed_opening"),
        open_opening=g.number("open_opening", positive=True),
        current_limit=g.number("current_limit", positive=True),
        inertia=g.number("inertia", positive=True),
        finger_mass=g.number("finger_mass", positive=True),
        rack=g.number("rack", positive=True),
    )
    g.done()
    if gripper.open_position == gripper.closed_position:
        raise ModelError("gripper.open_position", "equals closed_position", src)

    tools_t = root.table("tools")
    tools = {}
    for tool_name in [key for key, _ in tools_t.items()]:
        tt = tools_t.table(tool_name)
        tools[tool_name] = Tool(name=tool_name, L4=tt.number("L4"), L5=tt.number("L5"),
                                description=tt.string("description", ""))
        tt.done()
    if not tools:
        raise ModelError("tools", "no tools defined", src)
    tools_t.done()

    ids = [j.servo_id for j in joints] + [gripper.servo_id]
    if len(set(ids)) != len(ids):
        raise ModelError("servo_id", f"servo IDs are not unique: {ids}", src)

    rest = root.vector("rest_pose", len(joints))
    rated = root.number("rated_payload", positive=True) if root.has("rated_payload") else None
    masses = []
    frame_names = {row.frame for row in chain}
    for mt in root.tables("masses"):
        frame = mt.string("frame")
        if frame not in frame_names:
            raise mt.error("frame", f"unknown frame {frame!r}; frames: {', '.join(sorted(frame_names))}")
        com = mt.vector3("com")
        inertia = mt.vector("inertia", 6) if mt.raw("inertia", []) != [] else ()
        masses.append(LinkMass(frame, mt.number("mass", positive=True), com, inertia))
        mt.done()
    return ArmModel(
        name=name,
        chain=tuple(chain),
        joints=tuple(joints),
        gripper=gripper,
        tools=tools,
        servo=servo,
        rest_pose=rest,
        masses=tuple(masses),
        source=src,
        rated_payload=rated,
    )
