"""Pick and place of cubes between holders (the BOB report's section 2), declaratively.

The task file names the holders (position, angle, height), the cubes on them at the
start, and the steps: which cube (or which holder's cube) goes to which holder, at
which tool pitch it is picked and placed -- picking at 0 deg and placing at 90 deg turns
the cube a quarter turn on the way. Pitches are this project's: the tool axis's angle
below the horizontal (90 = pointing down); the BOB report's theta_g is minus that.

Each step is: approach above, descend, close the gripper, lift, transfer, descend, open,
retreat. Moves between holders are planned with the held cube attached to the gripper in
the collision world; the straight descents and lifts allow the cube to touch the holder
it leaves or lands on. The whole sequence is built (and then timed and verified) before
anything moves.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bob_opt.collision import geometry
from bob_opt.collision.world import Attachment, CollisionWorld, Obstacle
from bob_opt.errors import InputError
from bob_opt.ik.closed_form import solve_closed_form
from bob_opt.kinematics.forward import forward_kinematics
from bob_opt.model.arm_model import ArmModel
from bob_opt.scene.library import pose
from bob_opt.tasks.phases import Sequence
from bob_opt.tasks.schema import Table

REACH = 0.40  # [m] no holder centre further than this from the base axis
GRASP_SHORT_OF_CENTRE = 0.004  # [m] the tip grips this far short of the cube's centre
MIN_RADIUS = 0.08  # [m] nor closer than this


@dataclass(frozen=True)
class HolderSpec:
    name: str
    x: float
    y: float
    angle: float  # [rad] the holder's yaw (its faces), default facing the arm
    height: float
    width: float
    cube: str | None  # the cube on it at the start


@dataclass(frozen=True)
class StepSpec:
    cube: str
    to: str
    pick_pitch: float  # [rad]
    place_pitch: float


@dataclass(frozen=True)
class PickAndPlaceTask:
    source: str
    tool: str
    holders: tuple[HolderSpec, ...]
    steps: tuple[StepSpec, ...]
    cube_edge: float
    cube_mass: float
    approach: float  # [m] above the cube's top


def parse(root: Table, model: ArmModel) -> PickAndPlaceTask:
    tool = root.string("tool", "standard", choices=("standard", "offset"))
    approach = root.number("approach_height", 0.05, min=0.01, max=0.2)
    cube_t = root.table("cube", {})
    edge = cube_t.number("edge", 0.025, positive=True, max=0.045)
    mass = cube_t.number("mass", 0.01, min=0.0, max=0.3)
    cube_t.done()
    holders: list[HolderSpec] = []
    cubes: dict[str, str] = {}
    for t in root.tables("holders", min_count=1):
        name = t.string("name")
        if any(h.name == name for h in holders):
            raise t.error("name", f"holder {name!r} is defined twice")
        x = t.number("x", min=-REACH, max=REACH)
        y = t.number("y", min=-REACH, max=REACH)
        r = math.hypot(x, y)
        if not MIN_RADIUS <= r <= REACH:
            raise t.error("x", f"holder {name!r} is {r:.3f} m from the base axis; it must be "
                               f"between {MIN_RADIUS} and {REACH} m")
        facing = math.degrees(math.atan2(y, x))
        angle = math.radians(t.number("angle_deg", facing, min=-360.0, max=360.0))
        off = (math.degrees(angle - math.atan2(y, x)) + 45.0) % 90.0 - 45.0
        if abs(off) > 10.0:
            raise t.error("angle_deg", f"holder {name!r} is turned {off:+.0f} deg from facing the "
                                       f"arm; the gripper needs its faces within 10 deg of that")
        cube_value = t.raw("cube", False)
        if isinstance(cube_value, bool):
            cube = f"cube_{name}" if cube_value else None
        elif isinstance(cube_value, str) and cube_value:
            cube = cube_value
        else:
            raise t.error("cube", f"expected true, false or a cube name, got {cube_value!r}")
        if cube is not None:
            if cube in cubes:
                raise t.error("cube", f"cube {cube!r} is already on holder {cubes[cube]!r}")
            cubes[cube] = name
        holders.append(HolderSpec(name, x, y, angle,
                                  t.number("height", 0.03, positive=True, max=0.15),
                                  t.number("width", 0.035, min=edge, max=0.08), cube))
        t.done()
    for a in range(len(holders)):
        for b in range(a + 1, len(holders)):
            ha, hb = holders[a], holders[b]
            gap = math.hypot(ha.x - hb.x, ha.y - hb.y)
            if gap < (ha.width + hb.width) / math.sqrt(2):
                raise InputError(f"holders[{b}]", f"holder {hb.name!r} overlaps holder {ha.name!r} "
                                 f"({gap * 1000:.0f} mm apart)", root.source)
    by_name = {h.name: h for h in holders}
    where = dict(cubes)  # cube -> holder, as the steps move them
    steps: list[StepSpec] = []
    for t in root.tables("steps", min_count=1):
        if t.has("cube") == t.has("from"):
            raise t.error("cube", "give either cube = \"name\" or from = \"holder\"")
        if t.has("cube"):
            cube = t.string("cube")
            if cube not in where:
                raise t.error("cube", f"unknown cube {cube!r}; cubes: {', '.join(where) or 'none'}")
        else:
            src = t.string("from", choices=list(by_name))
            cube = next((c for c, h in where.items() if h == src), None)
            if cube is None:
                raise t.error("from", f"holder {src!r} holds no cube at this step")
        to = t.string("to", choices=list(by_name))
        if to == where[cube]:
            raise t.error("to", f"cube {cube!r} is already on holder {to!r}")
        if any(h == to for h in where.values()):
            raise t.error("to", f"holder {to!r} is occupied at this step")
        pick = math.radians(t.number("pick_pitch_deg", 90.0, min=-30.0, max=120.0))
        place = math.radians(t.number("place_pitch_deg", math.degrees(pick), min=-30.0, max=120.0))
        turn = math.degrees(place - pick)
        if abs(turn - 90.0 * round(turn / 90.0)) > 1e-6:
            raise t.error("place_pitch_deg", f"the cube would land tilted by {turn:.1f} deg; the "
                                             f"pitch change must be a multiple of 90 deg")
        t.done()
        where[cube] = to
        steps.append(StepSpec(cube, to, pick, place))
    return PickAndPlaceTask(root.source, tool, tuple(holders), tuple(steps), edge, mass, approach)


def _scene(task: PickAndPlaceTask, cube_poses: dict[str, np.ndarray], held: str | None):
    obstacles = [Obstacle("table", geometry.table())]
    for h in task.holders:
        obstacles.append(Obstacle(h.name, geometry.cube_holder(h.width, h.height), pose(h.x, h.y, 0.0, h.angle)))
    for cube, T in cube_poses.items():
        if cube != held:
            obstacles.append(Obstacle(cube, geometry.cube(task.cube_edge), T))
    return obstacles


def build(task: PickAndPlaceTask, model: ArmModel, seq: Sequence) -> dict:
    """Add every step's phases to ``seq``. Returns task figures for the report."""
    g = model.gripper
    opened = g.open_position
    gripped = g.position_for_opening(max(task.cube_edge - 0.002, g.closed_opening))
    by_name = {h.name: h for h in task.holders}
    cube_poses = {h.cube: pose(h.x, h.y, h.height + task.cube_edge / 2, h.angle)
                  for h in task.holders if h.cube}
    location = {h.cube: h.name for h in task.holders if h.cube}
    cube_mesh = geometry.cube(task.cube_edge)
    free_world = CollisionWorld(model, task.tool, _scene(task, cube_poses, None), opening=g.open_opening)
    seq.hold("open the gripper", free_world, opened)
    for k, step in enumerate(task.steps, start=1):
        src, dst = by_name[location[step.cube]], by_name[step.to]
        label = f"step {k} ({step.cube}: {src.name} -> {dst.name})"
        centre = cube_poses[step.cube][:3, 3]
        # grip a little short of the centre along the tool axis: fingertips clear the holder
        grasp = centre - GRASP_SHORT_OF_CENTRE * _tool_axis(centre, step.pick_pitch)
        above = grasp + [0, 0, task.cube_edge / 2 + task.approach]
        _check_reach(model, task, label, f"holder {src.name!r}", [above, grasp], step.pick_pitch)
        world = CollisionWorld(model, task.tool, _scene(task, cube_poses, None), opening=g.open_opening)
        seq.move(f"{label}: approach above {src.name}", world, above, step.pick_pitch)
        seq.line(f"{label}: descend", world, grasp, step.pick_pitch)
        # the cube rides with the tip from here on
        T_tip = forward_kinematics(seq.q, task.tool, model)
        tip_to_cube = np.linalg.inv(T_tip) @ cube_poses[step.cube]
        held = Attachment(step.cube, cube_mesh, tip_to_cube)
        grip_world = CollisionWorld(model, task.tool, _scene(task, cube_poses, step.cube),
                                    opening=task.cube_edge, attached=held,
                                    allowed=[(step.cube, src.name)])
        seq.hold(f"{label}: close the gripper", grip_world, gripped,
                 event=("grasp", task.cube_edge, task.cube_mass))
        seq.line(f"{label}: lift", grip_world, above, step.pick_pitch)
        place_centre = np.array([dst.x, dst.y, dst.height + task.cube_edge / 2])
        # where the tip must be for the cube (held at tip_to_cube) to sit on the holder
        place_tip = _tip_for_cube(place_centre, tip_to_cube[:3, 3], step.place_pitch)
        place_above = place_tip + [0, 0, task.cube_edge / 2 + task.approach]
        _check_reach(model, task, label, f"holder {dst.name!r}", [place_above, place_tip], step.place_pitch)
        carry = CollisionWorld(model, task.tool, _scene(task, cube_poses, step.cube),
                               opening=task.cube_edge, attached=held)
        seq.move(f"{label}: transfer to above {dst.name}", carry, place_above, step.place_pitch)
        land = CollisionWorld(model, task.tool, _scene(task, cube_poses, step.cube),
                              opening=task.cube_edge, attached=held, allowed=[(step.cube, dst.name)])
        seq.line(f"{label}: descend", land, place_tip, step.place_pitch)
        seq.hold(f"{label}: open the gripper", land, opened, event=("release",))
        cube_poses[step.cube] = forward_kinematics(seq.q, task.tool, model) @ tip_to_cube
        location[step.cube] = dst.name
        after = CollisionWorld(model, task.tool, _scene(task, cube_poses, None), opening=g.open_opening)
        seq.line(f"{label}: retreat", after, place_above, step.place_pitch)
    return {"steps": len(task.steps), "final_positions": {c: location[c] for c in location}}


def _tool_axis(point: np.ndarray, pitch: float) -> np.ndarray:
    """The tool axis (unit, base frame) when the tip is at ``point`` with ``pitch``."""
    yaw = math.atan2(point[1], point[0])
    return np.array([math.cos(pitch) * math.cos(yaw), math.cos(pitch) * math.sin(yaw), -math.sin(pitch)])


def _tip_for_cube(centre: np.ndarray, cube_in_tip: np.ndarray, pitch: float) -> np.ndarray:
    """The tip position that puts a cube held at ``cube_in_tip`` (tip frame, in the arm
    plane) at ``centre`` with tool pitch ``pitch``: the tip and the cube share the
    vertical plane through the base axis."""
    yaw = math.atan2(centre[1], centre[0])
    c, s = math.cos(pitch), math.sin(pitch)
    Ry = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    cz, sz = math.cos(yaw), math.sin(yaw)
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return centre - Rz @ Ry @ cube_in_tip


def _check_reach(model, task, label, what, points, pitch) -> None:
    from bob_opt.errors import UnreachableError

    sol = solve_closed_form(np.asarray(points), pitch, tool=task.tool, model=model)
    if not np.all(sol.ok):
        k = int(np.flatnonzero(~sol.ok)[0])
        detail = (f"{sol.reach_excess[k] * 1000:.0f} mm out of reach" if not sol.in_reach[k]
                  else f"joint {int(np.argmax(sol.limit_excess[k])) + 1} past its limit")
        raise UnreachableError(f"{task.source}: {label}: {what} cannot be reached at pitch "
                               f"{math.degrees(pitch):.0f} deg ({detail})",
                               reason="out_of_reach" if not sol.in_reach[k] else "joint_limit")
