"""Start-up loads only what the command needs: ``import bob_opt``, ``bob --help``,
``bob --version`` and a broken task file's error load none of the heavy libraries
(what they cost in time is ``bob bench startup``'s to measure)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

#: Libraries that take a tenth of a second or more to import, or compile code.
HEAVY = ("numba", "scipy", "trimesh", "fcl", "casadi", "toppra", "ruckig", "mujoco",
         "matplotlib", "dynamixel_sdk", "viser", "manifold3d")


def _loaded_after(code: str) -> tuple[list[str], str]:
    probe = (f"import sys, json\n{code}\n"
             f"print(json.dumps(sorted(m for m in {HEAVY!r} if m in sys.modules)))")
    res = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         timeout=120)
    return json.loads(res.stdout.strip().splitlines()[-1]), res.stderr


def test_import_bob_opt_loads_not_even_numpy():
    loaded, err = _loaded_after("import bob_opt\nassert 'numpy' not in sys.modules")
    assert loaded == [], err


@pytest.mark.parametrize("argv", [["--help"], ["--version"], ["run", "--help"],
                                  ["bench", "--help"]])
def test_the_command_line_answers_without_loading_anything_heavy(argv):
    loaded, err = _loaded_after(
        "from bob_opt import cli\n"
        "try:\n"
        f"    cli.main({argv!r})\n"
        "except SystemExit as exc:\n"
        "    assert exc.code == 0, exc.code\n")
    assert loaded == [], err


def test_version():
    from bob_opt import __version__, cli

    with pytest.raises(SystemExit) as exc:
        cli.main(["--version"])
    assert exc.value.code == 0 and __version__.count(".") == 2


@pytest.mark.parametrize("body, says", [
    ('kind = "pick_and_place"\n', "holders: missing required key"),
    ('kind = "drawing"\n[pen]\nlength = -1\n', "pen.length"),
    ('kind = "square"\nsquares = 3\n', "squares"),
    ('kind = "buzz_wire"\nwire = "x"\n', "wire"),
    ('kind = "pick_and_place\n', "not valid TOML"),
])
def test_a_broken_task_file_is_reported_before_the_heavy_libraries_load(tmp_path, body, says):
    task = tmp_path / "broken.toml"
    task.write_text(body)
    loaded, err = _loaded_after(
        "from bob_opt import cli\n"
        f"code = cli.main(['run', {str(task)!r}, '--out', {str(tmp_path / 'out')!r}])\n"
        "assert code == 2, code\n")
    assert loaded == [], err
    assert err.count("\n") == 1 and err.startswith(f"bob: error: {task}") and says in err, err


def test_a_lazy_name_that_is_also_its_modules_stays_the_function():
    code = ("import bob_opt.planning.astar\n"
            "from bob_opt.planning import astar\n"
            "assert callable(astar) and astar.__module__ == 'bob_opt.planning.astar', astar\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr


def test_every_packages_public_names_resolve_and_are_listed():
    import importlib

    for package in ("bob_opt", "bob_opt.control", "bob_opt.ik", "bob_opt.kinematics",
                    "bob_opt.planning", "bob_opt.scene", "bob_opt.timing", "bob_opt.verify"):
        module = importlib.import_module(package)
        for name in module.__all__:
            assert getattr(module, name) is not None, (package, name)
            assert name in dir(module), (package, name)


def test_toppra_times_a_path_without_loading_pyplot_until_a_plot_is_drawn():
    """toppra imports matplotlib.pyplot at module level for its plotting helpers (half a
    second): it is deferred until used, and still works once it is."""
    loaded, err = _loaded_after(
        "import numpy as np\n"
        "from bob_opt.timing import time_path\n"
        "traj = time_path(np.array([[0.0, 0, 0, 0], [0.5, 0.2, 0.1, 0.3]]), 'toppra')\n"
        "assert 'matplotlib.axes' not in sys.modules\n"
        "import toppra.parametrizer\n"
        "assert toppra.parametrizer.plt.figure is sys.modules['matplotlib.pyplot'].figure\n"
        "assert 'matplotlib.axes' in sys.modules\n")
    assert "toppra" in loaded, err
