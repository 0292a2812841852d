"""The robot's collision bodies: its links, the tool (with fingers set to an opening, or
a buzzer loop at an angle), and a held object on the tip; and the contacts that are
always allowed among them (adjacent links, the tool's parts with joint 4 and each
other, the tool's parts with what they hold)."""

from __future__ import annotations

import logging
from itertools import combinations
from pathlib import Path
from typing import NamedTuple

import numpy as np
import trimesh

from bob_opt._validate import finite_array
from bob_opt.collision import geometry
from bob_opt.collision.bodies import Attachment, Body, pair_key
from bob_opt.collision.meshes import generate, load_mesh
from bob_opt.errors import InputError
from bob_opt.kinematics.forward import frames
from bob_opt.model.arm_model import ArmModel, Tool

log = logging.getLogger(__name__)

ROBOT_LINKS = ("base", "link1", "link2", "link3", "link4")


class Robot(NamedTuple):
    """The bodies, the always-allowed pairs, the buzzer loop's body index and the tip in
    link 4's frame (None when the tool has no loop), and per body the mesh file it came
    from (its path under meshes/, None for a held object)."""

    bodies: list[Body]
    allowed: frozenset
    loop_index: int | None
    loop_tip: np.ndarray | None
    sources: list[str | None]


def build_robot(model: ArmModel, tool: Tool, opening: float | None, buzzer_angle: float,
                attached: Attachment | None, mesh_dir) -> Robot:
    """The robot's bodies for ``tool``: fingers ``opening`` apart (default fully open),
    the loop turned ``buzzer_angle``, ``attached`` on the tip."""
    tip_frame = f"{tool.name}_tip"
    frame_names = ROBOT_LINKS + (tip_frame,)
    home = frames(np.zeros(model.n_joints), tool, model)
    link4_home = home["link4"]
    loop_tip = None
    meshes = _robot_meshes(model, tool, mesh_dir)
    bodies: list[Body] = []
    sources: list[str | None] = []
    for k, name in enumerate(ROBOT_LINKS):
        bodies.append(Body(name, k, np.eye(4), meshes[f"robot/{name}.stl"]))
        sources.append(f"robot/{name}.stl")
    link4 = ROBOT_LINKS.index("link4")
    bodies.append(Body("tool", link4, np.eye(4), meshes[f"tools/{tool.name}.stl"]))
    sources.append(f"tools/{tool.name}.stl")
    allowed_pairs = {pair_key(a, b) for a, b in zip(ROBOT_LINKS[:-1], ROBOT_LINKS[1:])}
    allowed_pairs |= {pair_key("link4", "tool"), pair_key("link3", "tool")}
    tool_parts = ["tool"]
    finger_key = f"tools/{tool.name}_finger.stl"
    if finger_key in meshes:
        if opening is None:
            opening = model.gripper.open_opening
        if not np.isfinite(opening) or opening < 0:
            raise InputError("opening", f"must be >= 0 m, got {opening}")
        half = opening / 2 + geometry.FINGER[1] / 2
        side = np.linalg.inv(link4_home)[:3, :3] @ np.array([0.0, 1.0, 0.0])
        for label, sign in (("finger_left", 1.0), ("finger_right", -1.0)):
            offset = np.eye(4)
            offset[:3, 3] = sign * half * side
            bodies.append(Body(label, link4, offset, meshes[finger_key]))
            sources.append(finger_key)
            tool_parts.append(label)
    loop_key = f"tools/{tool.name}_loop.stl"
    loop_index = None
    if loop_key in meshes:
        loop_tip = (np.linalg.inv(link4_home) @ home[tip_frame])[:3, 3]
        turn = loop_offset(np.asarray(buzzer_angle, dtype=float), loop_tip)
        loop_index = len(bodies)
        bodies.append(Body("buzzer_loop", link4, turn, meshes[loop_key]))
        sources.append(loop_key)
        tool_parts.append("buzzer_loop")
    for a, b in combinations(tool_parts + ["link4"], 2):
        allowed_pairs.add(pair_key(a, b))
    if attached is not None:
        if attached.name in {b.name for b in bodies}:
            raise InputError("attached", f"name {attached.name!r} is taken by a robot body")
        tip = len(frame_names) - 1
        offset = finite_array(attached.tip_to_object, "attached.tip_to_object")
        bodies.append(Body(attached.name, tip, offset, attached.mesh))
        sources.append(None)
        for part in tool_parts:
            allowed_pairs.add(pair_key(part, attached.name))
    return Robot(bodies, frozenset(allowed_pairs), loop_index, loop_tip, sources)


def _robot_meshes(model, tool, mesh_dir) -> dict[str, trimesh.Trimesh]:
    needed = [f"robot/{n}.stl" for n in ROBOT_LINKS] + [
        f"tools/{tool.name}{s}.stl" for s in ("", "_finger", "_loop")]
    if mesh_dir is not None and Path(mesh_dir).is_dir():
        out = {}
        for rel in needed:
            path = Path(mesh_dir) / rel
            if rel.endswith(("_finger.stl", "_loop.stl")) and not path.exists():
                continue
            out[rel] = load_mesh(path)
        return out
    log.info("mesh folder %s not found: generating the robot meshes in memory", mesh_dir)
    return {k: v for k, v in generate(model).items() if k in needed}


def loop_offset(angle, tip: np.ndarray) -> np.ndarray:
    """Loop body offset(s) in the link4 frame: a turn ``angle`` about the tool axis
    (link4's x axis) through the tip, shape angle.shape + (4, 4)."""
    c, s = np.cos(angle), np.sin(angle)
    T = np.zeros(np.shape(angle) + (4, 4))
    T[..., 0, 0] = 1.0
    T[..., 1, 1], T[..., 1, 2], T[..., 2, 1], T[..., 2, 2] = c, -s, s, c
    T[..., 3, 3] = 1.0
    # T(tip) R T(-tip): translation = tip - R tip
    T[..., :3, 3] = tip - np.einsum("...ij,j->...i", T[..., :3, :3], tip)
    return T
