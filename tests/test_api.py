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


def test_the_readme_example_runs_verbatim(tmp_path):
    res = subprocess.run([sys.executable, "-c", _api_block()], cwd=tmp_path, capture_output=True,
                         text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    status, duration, rms = res.stdout.split()
    assert status == "ok" and float(duration) > 1.0 and float(rms) < 0.5
    for name in ("report.json", "trajectory.csv", "executed.csv", "tracking.png"):
        assert (tmp_path / "out" / "api" / name).stat().st_size > 0


def test_import_stays_light():
    res = subprocess.run([sys.executable, "-c", "import sys, bob_opt; print(sorted(m for m in "
                          "('trimesh', 'fcl', 'casadi', 'toppra', 'dynamixel_sdk', 'matplotlib') "
                          "if m in sys.modules))"], capture_output=True, text=True, timeout=120)
    assert res.stdout.strip() == "[]", res.stdout + res.stderr


def test_every_public_name_resolves():
    for name in bob_opt.__all__:
        assert getattr(bob_opt, name) is not None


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
