"""Judges without holes: every object, every tip path, every grasp, judged by what the
physics did, never by what the plan said. Each failure class changes the world (the
physics' scene) or the command, and must end "not ok" with the right outcome. Runs are
on the emulated arm in simulated time."""

import math
from pathlib import Path

import numpy as np
import pytest

import bob_opt
from bob_opt.emulator import EmulatorConfig
from bob_opt.tasks.task import load_task

TASKS = Path(__file__).resolve().parent.parent / "tasks"


def _scene():
    scene = bob_opt.Scene(tool="standard")
    scene.add_holder("A", x=0.17, y=0.08, cube="cube_A")
    scene.add_holder("C", x=0.11, y=0.13)
    scene.add_holder("D", x=0.2, y=-0.06, cube="cube_D")  # never touched
    return scene


def _execute(plan, physics_scene=None, edit_plan=None):
    """Time, verify and run ``plan`` with the physics' scene edited by
    ``physics_scene(spec)``; the Run."""
    verified = plan.time("toppra").verify()
    if edit_plan is not None:
        edit_plan(plan)
    spec = plan.scene.spec()
    if physics_scene is not None:
        physics_scene(spec)
    config = EmulatorConfig(q0=tuple(plan.phases[0].vias[0]), scene=spec)
    return verified.execute(emulator_config=config)


def _move(spec, name, dx=(0.0, 0.0, 0.0), yaw_deg=0.0):
    body = next(o for o in spec["objects"] + spec["obstacles"] if o["name"] == name)
    pose = np.asarray(body["pose"])
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    pose[:3, :3] = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ pose[:3, :3]
    pose[:3, 3] += dx
    body["pose"] = pose.tolist()


def _objects(report):
    return {o["name"]: o for o in report["task_figures"]["objects"]}


@pytest.fixture(scope="module")
def out_and_back():
    """An API task that takes cube_A out and puts it back, and a Line."""
    scene = _scene()
    steps = [bob_opt.Gripper.open(), bob_opt.Pick("cube_A"), bob_opt.Place(on="A"),
             bob_opt.Line([0.2, 0.0, 0.15], pitch=1.2)]
    return bob_opt.plan(scene, steps)


@pytest.mark.slow
def test_an_object_put_back_and_one_never_touched_are_judged(out_and_back):
    run = _execute(out_and_back)
    report = run.report()
    objects = _objects(report)
    assert objects["cube_A"]["plan"] == "returned" and objects["cube_D"]["plan"] == "untouched"
    assert all(o["outcome"] == "on_target" for o in objects.values()), objects
    assert report["status"] == run.status == "ok"  # one status, judged once
    # the Pick's and Place's lines and the Line are tip paths, each with its figure
    lines = [k + 1 for k, ph in enumerate(out_and_back.phases) if ph.kind in ("line", "path")]
    assert [t["index"] for t in report["task_figures"]["tip_paths"]] == lines
    assert report["task_figures"]["tip_path_max_deviation_mm"] < 2.0


@pytest.mark.slow
def test_a_cube_put_back_8_mm_off_is_out_of_tolerance(out_and_back):
    """Before: a cube the plan returns was never judged, and this ended ok."""
    def shift(spec):
        _move(spec, "cube_A", dx=(0.008 * 0.9, 0.008 * 0.43, 0.0))  # along the arm's reach

    run = _execute(out_and_back, physics_scene=shift)
    report = run.report()
    assert _objects(report)["cube_A"]["outcome"] == "off_target"
    assert report["status"] == run.status == "out_of_tolerance"
    assert any("objects_not_on_target" in why for why in report["out_of_tolerance"])


@pytest.mark.slow
def test_an_untouched_cube_out_of_place_is_out_of_tolerance(out_and_back):
    def shift(spec):
        _move(spec, "cube_D", dx=(0.0, 0.01, 0.0))  # on its holder's edge, 10 mm off

    report = _execute(out_and_back, physics_scene=shift).report()
    assert _objects(report)["cube_D"]["outcome"] == "off_target"
    assert _objects(report)["cube_D"]["position_error_mm"] > 5.0
    assert report["status"] == "out_of_tolerance"


def _rot(axis: str, deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    i, j = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}[axis]
    R = np.eye(3)
    R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
    return R


@pytest.mark.parametrize("kind", ["cube", "pen"])
def test_a_quarter_turned_object_turned_about_the_vertical_is_seen(kind):
    """A cube turned a quarter turn about a horizontal axis on the way (as cube_B is),
    then 5 deg about the world vertical: the full rotation angle and the yaw say 5 deg
    (the old turn about the cube's own, now horizontal, z axis said 0); its up
    direction is unchanged (no tilt). Tipped 12 deg about a horizontal axis, it tilts
    12 deg. A pen spun about its own axis is not turned at all."""
    from bob_opt.report.physics import orientation_errors

    target = _rot("z", 30.0) @ _rot("x", 90.0)
    rotation, yaw, tilt = orientation_errors(_rot("z", 5.0) @ target, target, kind)
    if kind == "cube":
        assert rotation == pytest.approx(5.0) and yaw == pytest.approx(5.0) and tilt < 1e-6
    else:  # a pen's axis is its z: lying quarter-turned, a turn about the vertical moves it
        assert rotation == pytest.approx(5.0) and yaw == 0.0
    rotation, yaw, tilt = orientation_errors(_rot("y", 12.0) @ target, target, kind)
    assert tilt == pytest.approx(12.0)
    assert (rotation == pytest.approx(12.0)) if kind == "cube" else (0 < rotation <= 12.0 + 1e-9)
    upright = np.eye(3)
    rotation, _, tilt = orientation_errors(upright @ _rot("z", 40.0), upright, kind)
    assert (rotation == pytest.approx(40.0)) if kind == "cube" else (rotation < 1e-6)
    assert tilt < 1e-6


@pytest.mark.slow
def test_a_pen_never_let_go_is_out_of_tolerance(tmp_path):
    """The drawing's release and retreat commanded as a grip: the pen leaves with the
    arm. Before: drawn 1.0, ok, with the pen 105 mm from its holder."""
    text = (TASKS / "drawing.toml").read_text()
    text = text.split("[[strokes]]")[0] + '[[strokes]]\nkind = "line"\nfrom = [0.19, -0.02]\nto = [0.22, -0.02]\n'
    (tmp_path / "draw.toml").write_text(text)
    task = load_task(tmp_path / "draw.toml")
    plan = task.plan()

    def keep_gripping(plan):
        release = next(k for k, ph in enumerate(plan.phases) if ph.event and ph.event[0] == "release")
        grip = plan.phases[release - 1].gripper
        for ph in plan.phases[release:]:  # (a phase is frozen: this one is forged on purpose)
            object.__setattr__(ph, "gripper", grip)

    report = _execute(plan, edit_plan=keep_gripping).report()
    pen = _objects(report)["pen"]
    assert pen["outcome"] != "on_target" and pen["position_error_mm"] > 20.0
    assert report["status"] == "out_of_tolerance"


@pytest.mark.slow
def test_a_wire_away_from_the_loop_is_not_threaded(shipped):
    """The wire stands 60 mm from where the plan has it: no buzz, and before this the
    run said ok; the game was never played."""
    plan = shipped.plan("buzz_wire")
    nominal = _execute(plan).report()
    assert nominal["task_figures"]["wire_threaded_fraction"] == 1.0
    assert nominal["status"] == "ok"
    away = _execute(plan, physics_scene=lambda s: _move(s, "wire", dx=(0.0, 0.0, -0.06))).report()
    figures = away["task_figures"]
    assert figures["buzzes"] == 0 and figures["wire_not_threaded"] == 1
    assert figures["wire_threaded_fraction"] < 0.5
    assert away["status"] == "out_of_tolerance"
    assert any("wire_not_threaded" in why for why in away["out_of_tolerance"])


def test_an_empty_grasp_is_a_grasp_error_before_the_lift():
    """The cube is not there: the fingers close to 2 mm under its width on nothing. The
    read-back (opening and current, as on a real arm) says so before the lift."""
    scene = bob_opt.Scene(tool="standard")
    scene.add_holder("A", x=0.17, y=0.08, cube="cube_A")
    plan = bob_opt.plan(scene, [bob_opt.Gripper.open(), bob_opt.Pick("cube_A"),
                                bob_opt.Move([0.2, 0.0, 0.2], pitch=0.0)])

    def remove(spec):
        spec["objects"] = [o for o in spec["objects"] if o["name"] != "cube_A"]

    run = _execute(plan, physics_scene=remove)
    assert run.outcome == "fault" and run.status == "fault"
    assert run.fault_phase[1].endswith("close the gripper")
    message = run.faults[0]
    assert "is not on cube_A" in message or "does not grip cube_A" in message, message
    assert "25.0 mm" in message and "before the lift" in message
    lift = next(k for k, ph in enumerate(plan.phases) if ph.name.endswith("lift"))
    assert len(run.records) < lift + 1  # the lift never ran


@pytest.mark.slow
def test_a_tip_path_beyond_the_tasks_tolerance_is_out_of_tolerance(tmp_path):
    """``tip_tolerance_mm`` in a task file: the square's sides judged against it."""
    text = (TASKS / "square.toml").read_text()
    (tmp_path / "tight.toml").write_text("tip_tolerance_mm = 0.05\n" + text)
    task = load_task(tmp_path / "tight.toml")
    report = _execute(task.plan()).report()
    assert report["task_figures"]["tip_path_max_deviation_mm"] > 0.05
    assert report["status"] == "out_of_tolerance"
    assert any("tip_tolerance_mm" in why for why in report["out_of_tolerance"])


@pytest.mark.slow
@pytest.mark.parametrize("name", ["square", "pick_and_place", "drawing", "buzz_wire"])
def test_every_object_and_tip_path_of_a_shipped_task_is_judged(name, shipped_runs, shipped):
    """Walk the report: each scene object has an outcome, each tip-path phase a figure."""
    import json

    code, out, _ = shipped_runs[name]
    report = json.loads((out / "report.json").read_text())
    assert code == 0 and report["status"] == "ok"
    task = shipped.task(name)
    figures = report["task_figures"]
    assert sorted(o["name"] for o in figures.get("objects", [])) == sorted(task.scene.objects)
    assert all(o["outcome"] == "on_target" for o in figures.get("objects", []))
    plan = shipped.plan(name)
    paths = [k + 1 for k, ph in enumerate(plan.phases) if ph.kind in ("line", "path")]
    assert paths and [t["index"] for t in figures["tip_paths"]] == paths
    assert all(t["max_mm"] <= 2.0 for t in figures["tip_paths"])


def test_slip_is_judged_against_the_measured_tip(out_and_back):
    """The cube moves 8 mm in the gripper between the grip and the lift: slipped. The
    arm lagging 8 mm behind its plan with the cube fast in the fingers: not slipped
    (judged against the planned tip, it was)."""
    from types import SimpleNamespace

    from bob_opt.kinematics.forward import forward_kinematics
    from bob_opt.report.physics import judge_objects

    plan = out_and_back
    held = [k for k, ph in enumerate(plan.phases) if ph.held is not None][:2]  # grip, lift
    rel = plan.phases[held[0]].held.pose
    physics = {"objects": {n: plan.final_poses[n] for n in plan.scene.objects}}
    lag = np.array([0.03, 0.0, 0.0, 0.0])  # joint 1 behind by 30 mrad: ~5 mm at the tip

    def judged(q_end, cube_shift):
        records = [SimpleNamespace(q=np.array([ph.vias[-1]])) for ph in plan.phases]
        observed = []
        for k in held:
            records[k] = SimpleNamespace(q=np.array([q_end(plan.phases[k])]))
            tip = forward_kinematics(records[k].q[-1], plan.tool, plan.model)
            shifted = rel.copy()
            shifted[:3, 3] += cube_shift if k == held[1] else 0.0
            observed.append((k, {"cube_A": tip @ shifted}))
        return {o["name"]: o for o in judge_objects(plan, observed, physics, records)["objects"]}

    assert judged(lambda ph: ph.vias[-1], np.array([0.0, 0.0, 0.008]))["cube_A"]["outcome"] == "slipped"
    lagging = judged(lambda ph: ph.vias[-1] - (lag if ph is plan.phases[held[1]] else 0), np.zeros(3))
    assert lagging["cube_A"]["outcome"] == "on_target"
