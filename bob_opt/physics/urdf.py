"""The arm model as a URDF, for RViz/MoveIt, pinocchio or any URDF reader.

Links follow the model's chain at q = 0 as the MuJoCo model does
(:mod:`bob_opt.physics.mjcf`): each joint's link has its origin on the joint and the
base frame's axes, and turns about the joint's axis; each carries its inertial from the
model file (the ROBOTIS URDF's) and its committed mesh (``meshes/robot/<link>.stl``, in
our frame of that link) as visual and collision geometry. A fixed ``<tool>_tip`` link
has our tip frame's pose, and each of our chain frames is a fixed ``<frame>_frame`` link,
so a URDF reader's FK can be compared frame by frame with ours
(:func:`bob_opt.kinematics.forward.frames`). The fingers are prismatic joints, the right
one mimicking the left; opening = 2 x the left finger's position.
"""

from __future__ import annotations

import math
from xml.sax.saxutils import quoteattr

import numpy as np

from bob_opt.kinematics.forward import frames
from bob_opt.model.arm_model import ArmModel

JOINTS = ("joint1", "joint2", "joint3", "joint4")


def _f(x) -> str:
    return repr(float(x) + 0.0)  # the shortest text that reads back exactly; no "-0.0"


def _v(x) -> str:
    return " ".join(_f(a) for a in np.ravel(x))


def _rpy(R: np.ndarray) -> np.ndarray:
    """URDF's fixed-axis roll, pitch, yaw of a rotation matrix (R = Rz(y) Ry(p) Rx(r))."""
    pitch = math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))
    if abs(math.cos(pitch)) < 1e-12:  # gimbal lock: put it all in yaw
        return np.array([0.0, pitch, math.atan2(-R[0, 1], R[1, 1])])
    return np.array([math.atan2(R[2, 1], R[2, 2]), pitch, math.atan2(R[1, 0], R[0, 0])])


def _origin(T: np.ndarray) -> str:
    return f'<origin xyz="{_v(T[:3, 3])}" rpy="{_v(_rpy(T[:3, :3]))}"/>'


def _inertial(mass) -> list[str]:
    ixx, iyy, izz, ixy, ixz, iyz = mass.inertia or (1e-6, 1e-6, 1e-6, 0.0, 0.0, 0.0)
    return ['    <inertial>', f'      <origin xyz="{_v(mass.com)}" rpy="0 0 0"/>',
            f'      <mass value="{_f(mass.mass)}"/>',
            f'      <inertia ixx="{_f(ixx)}" ixy="{_f(ixy)}" ixz="{_f(ixz)}" iyy="{_f(iyy)}" '
            f'iyz="{_f(iyz)}" izz="{_f(izz)}"/>', '    </inertial>']


def _mesh(filename: str, T: np.ndarray) -> list[str]:
    out = []
    for kind in ("visual", "collision"):
        out += [f'    <{kind}>', f'      {_origin(T)}',
                f'      <geometry><mesh filename={quoteattr(filename)}/></geometry>', f'    </{kind}>']
    return out


def build_urdf(model: ArmModel, tool: str = "standard", mesh_prefix: str = "meshes/") -> str:
    """The URDF XML of the arm with ``tool``; mesh paths start with ``mesh_prefix``."""
    tool_ = model.tool(tool)
    home = frames(np.zeros(model.n_joints), tool_, model)
    origins = {f"link{j}": home[f"link{j}"][:3, 3] for j in range(1, 5)}
    masses = {m.frame: m for m in model.masses}
    g = model.gripper

    def at(p) -> np.ndarray:
        T = np.eye(4)
        T[:3, 3] = p
        return T

    lines = [f'<robot name={quoteattr(model.name.replace(" ", "_"))}>', '  <link name="base">']
    lines += _mesh(f"{mesh_prefix}robot/base.stl", home["base"])
    lines.append('  </link>')
    parent, parent_origin = "base", np.zeros(3)
    for j, joint in enumerate(JOINTS, start=1):
        link = f"link{j}"
        o = origins[link]
        spec = model.joints[j - 1]
        lines += [f'  <joint name="{joint}" type="revolute">', f'    <parent link="{parent}"/>',
                  f'    <child link="{link}"/>', f'    <origin xyz="{_v(o - parent_origin)}" rpy="0 0 0"/>',
                  f'    <axis xyz="{_v(home[link][:3, 2])}"/>',
                  f'    <limit lower="{_f(spec.lower)}" upper="{_f(spec.upper)}" '
                  f'effort="{_f(model.servo.stall_torque)}" velocity="{_f(spec.velocity_limit)}"/>',
                  f'    <dynamics damping="{_f(model.joint_viscous[j - 1])}" '
                  f'friction="{_f(model.joint_coulomb[j - 1])}"/>', '  </joint>',
                  f'  <link name="{link}">']
        if link in masses:
            lines += _inertial(masses[link])
        in_link = np.linalg.inv(at(o)) @ home[link]  # our frame of the link, in the URDF's
        lines += _mesh(f"{mesh_prefix}robot/{link}.stl", in_link)
        if j == 4:
            lines += _mesh(f"{mesh_prefix}tools/{tool}.stl", in_link)
        lines.append('  </link>')
        parent, parent_origin = link, o
    # each of our frames, fixed on the link of the last joint that moves it
    for name in home.names:
        if name == "base":
            continue
        moved_by = [j for j in range(1, 5) if not np.allclose(
            frames(np.eye(4)[j - 1] * 0.3, tool_, model)[name], home[name], atol=1e-12)]
        link = f"link{max(moved_by)}" if moved_by else "base"
        o = origins[link] if moved_by else np.zeros(3)
        child = name if name.endswith("_tip") else f"{name}_frame"
        lines += [f'  <joint name="{child}_fixed" type="fixed">', f'    <parent link="{link}"/>',
                  f'    <child link="{child}"/>', f'    {_origin(np.linalg.inv(at(o)) @ home[name])}',
                  '  </joint>', f'  <link name="{child}"/>']
    o4 = origins["link4"]
    # the fingers: the mesh is one finger centred on the tool plane, moved +-y by half
    # the opening plus half its thickness
    from bob_opt.collision import geometry

    if f"{tool}_finger" in _tool_parts(model, tool):
        thick = geometry.FINGER[1]
        in_link4 = np.linalg.inv(at(o4)) @ home["link4"]
        for side, sign in (("left", 1.0), ("right", -1.0)):
            lines += [f'  <joint name="finger_{side}" type="prismatic">', '    <parent link="link4"/>',
                      f'    <child link="finger_{side}"/>',
                      f'    <origin xyz="0 {_f(sign * thick / 2)} 0" rpy="0 0 0"/>',
                      f'    <axis xyz="0 {sign:g} 0"/>',
                      f'    <limit lower="{_f(g.closed_opening / 2)}" upper="{_f(g.open_opening / 2)}" '
                      f'effort="10" velocity="0.1"/>']
            if side == "right":
                lines.append('    <mimic joint="finger_left" multiplier="1" offset="0"/>')
            lines += ['  </joint>', f'  <link name="finger_{side}">',
                      '    <inertial><origin xyz="0 0 0" rpy="0 0 0"/>'
                      f'<mass value="{_f(g.finger_mass)}"/>'
                      '<inertia ixx="1e-7" ixy="0" ixz="0" iyy="1e-7" iyz="0" izz="1e-7"/></inertial>']
            lines += _mesh(f"{mesh_prefix}tools/{tool}_finger.stl", in_link4)
            lines.append('  </link>')
    lines.append('</robot>')
    return "\n".join(lines) + "\n"


def _tool_parts(model: ArmModel, tool: str) -> set[str]:
    from bob_opt.collision import geometry

    return {tool if part == "body" else f"{tool}_{part}"
            for part in geometry.tool_design(model, model.tool(tool))}


def write_urdf(model: ArmModel, out, tool: str = "standard"):
    """Write ``<out>/<arm>.urdf`` and the committed meshes it names under
    ``<out>/meshes/``; returns the URDF's path and the number of mesh files."""
    import re
    import shutil
    from pathlib import Path

    from bob_opt.collision import meshes

    out = Path(out)
    text = build_urdf(model, model.tool(tool).name, "meshes/")
    names = sorted(set(re.findall(r'filename="meshes/([^"]+)"', text)))
    fresh = None
    for rel in names:
        target = out / "meshes" / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        if (meshes.MESH_DIR / rel).is_file():
            shutil.copyfile(meshes.MESH_DIR / rel, target)
        else:  # no meshes/ beside the package (an installed wheel): the same, generated
            fresh = fresh if fresh is not None else meshes.generate(model)
            fresh[rel].export(target, file_type="stl")
    path = out / f"{model.name.lower().replace('-', '_')}.urdf"
    path.write_text(text)
    return path, len(names)
