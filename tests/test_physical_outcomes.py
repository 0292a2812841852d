"""Pick and place judged by the physics: a cube that is not where the plan thinks, a
cube let go above its holder, a grip too weak to close. Each run is on the emulated arm
in simulated time, and each failure must be reported as what it is, never ``ok``."""

import dataclasses

import numpy as np
import pytest

from bob_opt.emulator import EmulatorConfig
from bob_opt.model.arm_model import default_model
from bob_opt.tasks.task import load_task

TASK = """
kind = "pick_and_place"
tool = "standard"
timing = "toppra"
approach_height = 0.04

[cube]
edge = 0.025
mass = {mass}

[[holders]]
name = "A"
x = 0.17
y = 0.08
cube = true

[[holders]]
name = "C"
x = 0.11
y = 0.13

[[steps]]
from = "A"
to = "C"
pick_pitch_deg = 90
place_pitch_deg = 90
"""


def _run(tmp_path, mass=0.01, model=None, physics_scene=None):
    """Plan the one-cube task, run it with the physics' scene edited by
    ``physics_scene(spec)``, and return the report's figures."""
    path = tmp_path / "one_cube.toml"
    path.write_text(TASK.format(mass=mass))
    plan = load_task(path, model=model).plan()
    verified = plan.time("toppra").verify()
    spec = plan.scene.spec()
    if physics_scene is not None:
        physics_scene(spec)
    config = EmulatorConfig(q0=tuple(plan.phases[0].vias[0]), scene=spec)
    return verified.execute(emulator_config=config).report()


def _cube(figures):
    (cube,) = figures["task_figures"]["cubes"]
    return cube


def _obstacle(spec, name):
    return next(o for o in spec["obstacles"] if o["name"] == name)


@pytest.mark.slow
def test_the_one_cube_task_succeeds_as_planned(tmp_path):
    figures = _run(tmp_path)
    assert figures["status"] == "ok"
    cube = _cube(figures)
    assert cube["outcome"] == "on_target"
    assert cube["position_error_mm"] < 1.0 and cube["yaw_error_deg"] < 1.0


@pytest.mark.slow
def test_a_cube_picked_8_mm_off_centre_is_placed_off_target(tmp_path):
    """The cube stands 8 mm further out along the arm than the plan thinks: the fingers,
    closing across it, cannot centre it in that direction."""
    def shift(spec):
        cube = next(o for o in spec["objects"] if o["name"] == "cube_A")
        pose = np.asarray(cube["pose"])
        radial = pose[:2, 3] / np.linalg.norm(pose[:2, 3])
        pose[:2, 3] += 0.008 * radial
        cube["pose"] = pose.tolist()

    figures = _run(tmp_path, physics_scene=shift)
    cube = _cube(figures)
    assert cube["outcome"] == "off_target"
    assert 6.0 < cube["position_error_mm"] < 10.0
    assert figures["status"] == "out_of_tolerance"
    assert any("cube_position_error_mm" in why for why in figures["out_of_tolerance"])


@pytest.mark.slow
def test_a_cube_let_go_30_mm_above_its_holder_falls(tmp_path):
    """Holder C stands 30 mm lower than the plan thinks: the gripper opens with the cube
    30 mm above it."""
    def lower(spec):
        holder = _obstacle(spec, "C")
        pose = np.asarray(holder["pose"])
        pose[2, 3] -= 0.03
        holder["pose"] = pose.tolist()

    figures = _run(tmp_path, physics_scene=lower)
    assert _cube(figures)["outcome"] == "fell"
    assert figures["status"] == "out_of_tolerance"


def test_a_grip_too_weak_to_close_is_a_grasp_error_before_the_lift(tmp_path):
    """A 100 g cube in a grip limited to 10 mA: the fingers cannot even close on it in
    the grasp's time. The read-back of the opening says so, and the arm stops before
    the lift (a grip that closes and then lets the cube slip: test_judges)."""
    model = default_model()
    weak = dataclasses.replace(model, gripper=dataclasses.replace(model.gripper, current_limit=0.01))
    figures = _run(tmp_path, mass=0.1, model=weak)
    assert figures["status"] == "fault"
    assert "is not on cube_A" in figures["faults"][0] and "before the lift" in figures["faults"][0]
    assert figures["fault_phase"]["name"].endswith("close the gripper")
    assert _cube(figures)["outcome"] == "off_target"  # still at A, not on C
