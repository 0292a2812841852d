"""Pick and place of cubes between holders (the BOB report's section 2), declaratively.

The task file names the holders (position, angle, height), the cubes on them at the
start, and the steps: which cube (or which holder's cube) goes to which holder, at
which tool pitch it is picked and placed -- picking at 0 deg and placing at 90 deg turns
the cube a quarter turn on the way. Pitches are this project's: the tool axis's angle
below the horizontal (90 = pointing down); the BOB report's theta_g is minus that.

Each step is a :class:`~bob_opt.planning.steps.Pick` (approach above, descend, close the
gripper, lift) and a :class:`~bob_opt.planning.steps.Place` (transfer, descend, open,
retreat); planning attaches the held cube to the gripper and lets it touch the holder it
leaves or lands on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from bob_opt.errors import InputError
from bob_opt.model.arm_model import ArmModel
from bob_opt.planning.steps import Gripper, Pick, Place, Step
from bob_opt.tasks.schema import Table
from bob_opt.planning.tolerance import Tolerance

REACH = 0.40  # [m] no holder centre further than this from the base axis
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
    tolerance: float = 0.003  # [m] a cube's final position from its target
    tolerance_deg: float = 3.0  # its final rotation from its target (the full angle)

def parse(root: Table, model: ArmModel) -> PickAndPlaceTask:
    tool = root.string("tool", "standard", choices=("standard", "offset"))
    approach = root.number("approach_height", 0.05, min=0.01, max=0.2)
    tol_mm = root.number("tolerance_mm", 3.0, positive=True, max=100.0)
    tol_deg = root.number("tolerance_deg", 3.0, positive=True, max=45.0)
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
    return PickAndPlaceTask(root.source, tool, tuple(holders), tuple(steps), edge, mass, approach,
                            tol_mm / 1000.0, tol_deg)


def describe(task: PickAndPlaceTask, model: ArmModel):
    """The holders and cubes as a scene; each step a pick and a place."""
    from bob_opt.scene.scene import Scene

    scene = Scene(task.tool, model)
    for h in task.holders:
        scene.add_holder(h.name, h.x, h.y, h.angle, h.height, h.width, cube=h.cube,
                         cube_edge=task.cube_edge, cube_mass=task.cube_mass)
    steps: list[Step] = [Gripper.open("open the gripper")]
    location = {h.cube: h.name for h in task.holders if h.cube}
    for k, step in enumerate(task.steps, start=1):
        label = f"step {k} ({step.cube}: {location[step.cube]} -> {step.to})"
        steps += [Pick(step.cube, step.pick_pitch, task.approach, label),
                  Place(step.to, step.place_pitch, task.approach, label)]
        location[step.cube] = step.to
    figures = {"steps": len(task.steps), "final_positions": dict(location)}
    return scene, steps, figures, tolerances(task)


def tolerances(task: PickAndPlaceTask) -> tuple[Tolerance, ...]:
    """Every cube ends on its target: within ``tolerance_mm`` and ``tolerance_deg``, and
    neither slipped, fell nor toppled on the way."""
    return (Tolerance("cube_position_error_mm", task.tolerance * 1000.0, True, "tolerance_mm"),
            Tolerance("cube_rotation_error_deg", task.tolerance_deg, True, "tolerance_deg"),
            Tolerance("cubes_not_on_target", 0, True, "tolerance_mm, tolerance_deg"))
