"""The README's Python API example, run verbatim, and the public names it promises."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

import bob_opt

README = Path(__file__).resolve().parent.parent / "README.md"


def _api_block() -> str:
    text = README.read_text()
    section = text.split("## Python API", 1)[1]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_the_readme_example_is_short_and_uses_only_bob_opt():
    block = _api_block()
    lines = [line for line in block.splitlines() if line.strip()]
    assert len(lines) <= 15
    imports = [line for line in lines if line.startswith(("import ", "from "))]
    assert imports == ["import bob_opt"]


@pytest.mark.slow
def test_the_readme_example_runs_verbatim(tmp_path):
    res = subprocess.run([sys.executable, "-c", _api_block()], cwd=tmp_path, capture_output=True,
                         text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    status, duration, rms = res.stdout.split()
    assert status == "ok" and float(duration) > 1.0 and float(rms) < 0.5
    assert "bob_opt: [1/" in res.stderr and "bob_opt: writing replay.html" in res.stderr
    for name in ("report.json", "trajectory.csv", "executed.csv", "tracking.png"):
        assert (tmp_path / "out" / "api" / name).stat().st_size > 0


def test_every_public_name_resolves():
    for name in bob_opt.__all__:
        assert getattr(bob_opt, name) is not None


def test_a_cube_picked_twice_gives_unique_phase_names_with_the_step_index():
    scene = bob_opt.Scene()
    scene.add_holder("A", x=0.17, y=0.08, cube="cube_A")
    scene.add_holder("C", x=0.11, y=0.13)
    steps = [bob_opt.Pick("cube_A"), bob_opt.Place(on="C"), bob_opt.Pick("cube_A"),
             bob_opt.Place(on="A")]
    names = [ph.name for ph in bob_opt.plan(scene, steps).phases]
    assert len(set(names)) == len(names)
    assert "pick cube_A (step 1): close the gripper" in names
    assert "pick cube_A (step 3): close the gripper" in names


def test_steps_that_do_not_fit_the_scene_say_why():
    scene = bob_opt.Scene()
    scene.add_holder("A", x=0.17, y=0.08, cube="cube_A")
    with pytest.raises(bob_opt.BobError, match="unknown object 'cube_Z'; objects: cube_A"):
        bob_opt.plan(scene, [bob_opt.Pick("cube_Z")])
    with pytest.raises(bob_opt.BobError, match="nothing is held to place"):
        bob_opt.plan(scene, [bob_opt.Place(on="A")])
    with pytest.raises(bob_opt.BobError, match="unknown support 'Q'; supports: A"):
        bob_opt.plan(scene, [bob_opt.Pick("cube_A"), bob_opt.Place(on="Q")])
    with pytest.raises(bob_opt.BobError, match="not a step"):
        bob_opt.plan(scene, ["go left"])
    with pytest.raises(bob_opt.BobError, match="already in the scene"):
        scene.add_holder("A", x=0.1, y=0.1)


@pytest.mark.parametrize("steps, field, text", [
    ([bob_opt.Gripper(float("nan"))], "steps[0].opening", "must be finite"),
    ([], "steps", "no steps to plan"),
    ([bob_opt.Move("home")], "steps[0].position", "expected 3 numbers [m], got 'home'"),
    ([bob_opt.Gripper.open(), bob_opt.Move([1e300, 0.0, 0.1])], "steps[1].position",
     "beyond any sensible value"),
    ([bob_opt.Move([0.2, 0.0, 0.1], pitch=float("inf"))], "steps[0].pitch", "must be finite"),
    ([bob_opt.Line([0.2, 0.0, float("nan")])], "steps[0].position", "must be finite"),
    ([bob_opt.Path([[0.2, 0.0, 0.1]])], "steps[0].points", "at least 2 points"),
    ([bob_opt.Arc((0.2, 0.0), (0.25, 0.0, 0.1), sweep=float("nan"))], "steps[0].sweep", "finite"),
    ([bob_opt.Pick(3)], "steps[0].object", "expected a name"),
    ([bob_opt.Gripper(opening=-0.01)], "steps[0].opening", "must be >= 0"),
])
def test_bad_step_values_are_input_errors_naming_the_step(steps, field, text, recwarn):
    """NaN, inf, absurd sizes, wrong types, no steps at all: a short InputError naming
    the step and its argument, before anything is planned (and no numpy warning)."""
    scene = bob_opt.Scene()
    scene.add_holder("A", x=0.17, y=0.08, cube="cube_A")
    with pytest.raises(bob_opt.errors.InputError) as exc:
        bob_opt.plan(scene, steps)
    assert exc.value.field == field and text in str(exc.value), str(exc.value)
    assert len(str(exc.value)) < 120
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]


@pytest.mark.parametrize("add, field", [
    (lambda s: s.add_holder("B", x=float("nan"), y=0.1), "holder 'B'.x"),
    (lambda s: s.add_holder("B", x=1e300, y=0.1), "holder 'B'.x"),
    (lambda s: s.add_holder("B", x=0.1, y=0.1, height=0.0), "holder 'B'.height"),
    (lambda s: s.add_cube("c", on="A", edge=float("inf")), "cube 'c'.edge"),
    (lambda s: s.add_box("b", (0.02, 0.02, 0.02), (0.3, float("nan"), 0.01)), "box 'b'.center[1]"),
    (lambda s: s.add_whiteboard("w", x=0.2, y=0.0, width=-0.1, depth=0.1), "whiteboard 'w'.width"),
])
def test_bad_scene_values_are_input_errors_naming_the_object(add, field):
    scene = bob_opt.Scene()
    scene.add_holder("A", x=0.17, y=0.08)
    with pytest.raises(bob_opt.errors.InputError) as exc:
        add(scene)
    assert exc.value.field == field, str(exc.value)


def test_an_unopenable_port_raises_a_bus_error_and_nothing_moves():
    scene = bob_opt.Scene()
    scene.add_holder("A", x=0.17, y=0.08)
    verified = bob_opt.plan(scene, [bob_opt.Move([0.2, 0.0, 0.15], pitch=0.5)]).time().verify()
    with pytest.raises(bob_opt.errors.BusError, match="cannot open /dev/nope"):
        verified.execute(port="/dev/nope")
    # a run's settings are checked before any port is opened
    with pytest.raises(bob_opt.InputError, match="marign: not a run setting; the settings are baud"):
        verified.execute(port="/dev/nope", marign=0.002)
    with pytest.raises(bob_opt.InputError, match="unknown controller 'pid'"):
        verified.execute(port="/dev/nope", controller="pid")
    with pytest.raises(bob_opt.InputError, match="margin: must be within 0..0.05 m"):
        verified.execute(port="/dev/nope", margin=1.0)  # (mm meant: the API is in metres)


def test_every_error_class_is_exported_and_nothing_shadows_the_standard_library():
    import inspect
    import sys

    import bob_opt
    from bob_opt import errors

    classes = {name for name, value in inspect.getmembers(errors, inspect.isclass)
               if issubclass(value, BaseException) and value.__module__ == errors.__name__}
    assert len(classes) >= 19
    assert classes <= set(bob_opt.__all__) and all(getattr(bob_opt, n) is getattr(errors, n)
                                                   for n in classes)
    shadowing = set(bob_opt.__all__) & set(sys.stdlib_module_names | set(dir(__builtins__)))
    import pathlib, typing  # noqa: E401 - the names a star import would rebind
    shadowing |= set(bob_opt.__all__) & (set(pathlib.__all__) | set(typing.__all__))
    assert not shadowing, shadowing
    assert bob_opt.Path.__module__ == "bob_opt.planning.steps"  # still reachable by name


@pytest.mark.slow
def test_the_readme_example_is_typed_stage_by_stage(tmp_path):
    """A type checker knows each stage's value all along the README's chain (and from a
    task file): not Any anywhere."""
    from mypy import api

    probe = tmp_path / "chain.py"
    probe.write_text(_api_block() + "\n".join([
        "", "reveal_type(plan)", "reveal_type(verified)", "reveal_type(run)",
        "reveal_type(report)", "reveal_type(verified.timed)",
        "reveal_type(bob_opt.load_task('tasks/square.toml').plan())", ""]))
    root = README.parent
    out, err, code = api.run([str(probe), str(root / "tests" / "test_laws.py"),  # a Bus of its own
                              "--config-file", str(root / "pyproject.toml"),
                              "--cache-dir", str(tmp_path / "cache")])
    revealed = re.findall(r'Revealed type is "([^"]+)"', out)
    assert revealed == ["bob_opt.api.Plan", "bob_opt.api.VerifiedPlan", "bob_opt.api.Run",
                        "dict[Any, Any]", "bob_opt.timing.plan.TimedPlan",
                        "bob_opt.api.Plan"], out + err
    assert code == 0 and "Success: no issues found" in out, out
