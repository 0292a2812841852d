"""The shipped tasks end to end, and a fuzz set of broken task files."""

import copy
import io
import json
import math
import random
import tomllib
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import numpy as np
import pytest

import bob_opt.api  # noqa: F401 (binds the real execute_plan before a test patches it: imported
#                    first under the patch, the API would keep the patch for the process)
from bob_opt import cli
from bob_opt.control import run as run_module
from bob_opt.planning.steps import arc_points
from bob_opt.tasks.task import RUN_TIMINGS, load_task

from tomlgen import dumps

TASKS = Path(__file__).resolve().parent.parent / "tasks"
SHIPPED = ("square", "pick_and_place", "drawing", "buzz_wire")


def _verified(path, timing=None):
    task = load_task(path)
    return task.plan().time(timing or task.timing).verify()


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_task_plans_and_verifies(name, shipped):
    verified = shipped.verified(name)
    plan = verified.plan
    assert plan.phases and len(verified.timed.trajectories) == len(plan.phases)
    for check in verified.checks:
        assert check.ok
        assert check.metrics.velocity_ratio.max() <= 1 + 1e-6
        assert check.metrics.acceleration_ratio.max() <= 1 + 1e-6
        assert check.swept is None or check.swept.ok


def test_pick_and_place_with_the_offset_gripper(tmp_path):
    text = (TASKS / "pick_and_place.toml").read_text().replace('tool = "standard"', 'tool = "offset"', 1)
    path = tmp_path / "offset.toml"
    path.write_text(text)
    verified = _verified(path)
    plan = verified.plan
    assert plan.tool == "offset" and all(c.ok for c in verified.checks)
    assert all(ph.world.tool.name == "offset" for ph in plan.phases)


@pytest.mark.slow
@pytest.mark.parametrize("timing", RUN_TIMINGS)
def test_every_timing_method_plans_pick_and_place(timing, shipped):
    assert all(c.ok for c in shipped.verified("pick_and_place", timing).checks)


@pytest.mark.slow
@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_task_runs_on_the_emulator(name, shipped_runs):
    code, out_dir, stdout = shipped_runs[name]
    assert code == 0, stdout
    report = json.loads((out_dir / "report.json").read_text())
    assert report["status"] == "ok" and report["executed"] and not report["faults"]
    assert report["clock"] == "simulated" and report["overruns"] == 0
    assert report["min_clearance_m"] > 0.001
    assert report["max_limit_ratio"] <= 1.0 + 1e-6
    assert max(report["tracking_rms_deg"]) <= 0.5 and max(report["tracking_max_deg"]) <= 1.5
    for f in ("report.json", "trajectory.csv", "executed.csv", "joints.png", "tracking.png", "scene.png"):
        assert (out_dir / f).stat().st_size > 0
    header = (out_dir / "trajectory.csv").read_text().splitlines()[0]
    assert header.startswith("t,q1,q2,q3,q4") and header.endswith("gripper,phase")
    figures = report["task_figures"]
    if name == "drawing":
        assert figures["drawing_max_deviation_mm"] <= 2.0
        assert report["tolerances"][0]["figure"] == "drawing_max_deviation_mm"
        assert (out_dir / "drawing.png").exists()
    if name == "buzz_wire":
        assert figures["planned_wire_clearance_mm"] > 1.0
        assert figures["executed_wire_clearance_mm"] > 0.0
        assert "executed_wire_contact" not in figures


@pytest.mark.slow
@pytest.mark.parametrize("name", SHIPPED)
def test_csvs_have_one_row_per_time(name, shipped_runs):
    _, out_dir, _ = shipped_runs[name]
    for csv in ("trajectory.csv", "executed.csv"):
        t = np.loadtxt(out_dir / csv, delimiter=",", skiprows=1, usecols=0)
        assert np.all(np.diff(t) > 0), csv
    planned = np.loadtxt(out_dir / "trajectory.csv", delimiter=",", skiprows=1, usecols=0)
    report = json.loads((out_dir / "report.json").read_text())
    assert planned[-1] == pytest.approx(report["duration_s"], abs=1e-6)


TINY_SQUARE = """kind = "square"
tool = "standard"
[[squares]]
plane = "xz"
centre = [0.22, 0.0, 0.18]
side = 0.04
points_per_side = 4
pitch_deg = 0.0
"""


def _run(path, out_dir):
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "bob_opt.cli", "run", str(path), "--out",
                           str(out_dir), "--no-plots", "--no-replay"], capture_output=True,
                          text=True, timeout=600)


@pytest.mark.slow
def test_a_run_is_byte_identical_idle_and_under_load(tmp_path):
    from utils import cpu_load

    task = tmp_path / "tiny.toml"
    task.write_text(TINY_SQUARE)
    idle = _run(task, tmp_path / "idle")
    with cpu_load(2):
        loaded = _run(task, tmp_path / "loaded")
    assert idle.returncode == loaded.returncode == 0, idle.stderr + loaded.stderr
    for csv in ("trajectory.csv", "executed.csv"):
        assert (tmp_path / "idle" / csv).read_bytes() == (tmp_path / "loaded" / csv).read_bytes(), csv
    reports = [json.loads((tmp_path / d / "report.json").read_text()) for d in ("idle", "loaded")]
    for r in reports:
        assert r.pop("wall_clock")["realtime_factor"] > 0
        r.pop("task")
    assert reports[0] == reports[1]


@pytest.mark.slow
def test_a_drawing_out_of_its_tolerance_says_so(tmp_path):
    text = (TASKS / "drawing.toml").read_text()
    text = text.replace("hover_height = 0.03", "hover_height = 0.03\ntolerance_mm = 0.05")
    head, _, _ = text.partition("[[strokes]]")
    task = tmp_path / "strict.toml"
    task.write_text(head + '[[strokes]]\nkind = "line"\nfrom = [0.19, -0.02]\nto = [0.24, -0.02]\n')
    res = _run(task, tmp_path / "out")
    assert res.returncode == 5, res.stderr
    errors = [line for line in res.stderr.splitlines() if line.startswith("bob: error")]
    assert len(errors) == 1 and "drawing_max_deviation_mm" in errors[0] and "tolerance_mm" in errors[0]
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report["status"] == "out_of_tolerance" and report["out_of_tolerance"]
    assert report["task_figures"]["drawing_max_deviation_mm"] > 0.05


def test_semicircle_helper():
    pts = arc_points((0.0, 0.0), (0.1, 0.0), math.pi, 5)
    np.testing.assert_allclose(pts[[0, 2, 4]], [[0.1, 0], [0, 0.1], [-0.1, 0]], atol=1e-12)
    np.testing.assert_allclose(np.hypot(*pts.T), 0.1)
    gaps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    np.testing.assert_allclose(gaps, gaps[0])  # linearly spaced along the arc


# ----------------------------------------------------------------- bad task files

def _numeric_paths(data, prefix=()):
    for k, v in data.items() if isinstance(data, dict) else enumerate(data):
        path = prefix + (k,)
        if isinstance(v, bool):
            continue
        if isinstance(v, (int, float)):
            yield path
        elif isinstance(v, (dict, list)):
            yield from _numeric_paths(v, path)


def _get(data, path):
    for k in path[:-1]:
        data = data[k]
    return data, path[-1]


REQUIRED = {
    "pick_and_place": [("holders", 0, "name"), ("holders", 1, "x"), ("steps", 0, "to"), ("holders",), ("steps",)],
    "drawing": [("pen_holder",), ("whiteboard",), ("strokes",), ("strokes", 0, "kind"), ("pen_holder", "x")],
    "buzz_wire": [("wire",), ("wire", "origin"), ("wire", "bends"), ("wire", "angle_deg")],
    "square": [("squares",), ("squares", 0, "plane"), ("squares", 0, "centre"), ("squares", 0, "side")],
}


def broken_files(n_per_task: int = 55, seed: int = 7):
    """(label, text) of task files that are each broken in one way."""
    rng = random.Random(seed)
    out = []
    for name in SHIPPED:
        base = tomllib.loads((TASKS / f"{name}.toml").read_text())
        numeric = list(_numeric_paths(base))
        for i in range(n_per_task):
            data = copy.deepcopy(base)
            kind = i % 9
            if kind == 0:  # an unknown key somewhere
                target = rng.choice([data] + [v for v in data.values() if isinstance(v, dict)]
                                    + [x for v in data.values() if isinstance(v, list) for x in v if isinstance(x, dict)])
                target[f"bogus_{i}"] = 1
            elif kind == 1:  # a required key missing
                d, k = _get(data, rng.choice(REQUIRED[name]))
                del d[k]
            elif kind == 2:  # a number turned into text, a bool or a table
                d, k = _get(data, rng.choice(numeric))
                d[k] = rng.choice(["fast", True, {"x": 1}])
            elif kind == 3:  # NaN or inf
                d, k = _get(data, rng.choice(numeric))
                d[k] = rng.choice([float("nan"), float("inf"), float("-inf")])
            elif kind == 4:  # far out of range
                d, k = _get(data, rng.choice(numeric))
                d[k] = rng.choice([1e6, -1e6]) if isinstance(d[k], float) else 10**6
            elif kind == 5:  # a wrong kind or timing name
                data[rng.choice(["kind", "timing", "tool"])] = rng.choice(["teleport", "", "quintic"])
            elif kind == 6:  # an empty list of what the task is about
                key = {"pick_and_place": "steps", "drawing": "strokes", "buzz_wire": "wire",
                       "square": "squares"}[name]
                data[key] = [] if key != "wire" else {"origin": [0.2, 0, 0.1], "angle_deg": 90, "bends": []}
            elif kind == 7:  # task-specific: unreachable or overlapping or inconsistent
                if name == "pick_and_place":
                    h = data["holders"]
                    if i % 2:
                        h[1]["x"], h[1]["y"] = h[0]["x"] + 0.005, h[0]["y"]  # overlap
                    else:
                        h[0]["x"], h[0]["y"] = 0.38, 0.05  # out of reach
                elif name == "drawing":
                    data["strokes"][0]["to"] = [5.0, 5.0]
                elif name == "buzz_wire":
                    data["wire"]["origin"] = [0.45, 0.3, 0.4]  # out of reach
                else:
                    data["squares"][0]["centre"] = [0.45, 0.0, 0.3]
            else:  # not TOML at all
                out.append((f"{name}#{i}:syntax", dumps(data)[: rng.randint(5, 60)] + " = = ["))
                continue
            out.append((f"{name}#{i}:{kind}", dumps(data)))
    return out


BROKEN = broken_files()


def test_fuzz_set_is_large_enough():
    assert len(BROKEN) >= 200


@pytest.mark.parametrize("label, text", BROKEN, ids=[b[0] for b in BROKEN])
def test_broken_task_file_fails_cleanly(label, text, tmp_path, monkeypatch):
    def never(*args, **kwargs):
        raise AssertionError("a broken task file reached the bus")

    monkeypatch.setattr(run_module, "execute_plan", never)
    path = tmp_path / "task.toml"
    path.write_text(text)
    err, out = io.StringIO(), io.StringIO()
    with redirect_stderr(err), redirect_stdout(out):
        code = cli.main(["run", str(path), "--out", str(tmp_path / "out")])
    message = [line for line in err.getvalue().splitlines() if line.startswith("bob: error")]
    assert code in (2, 3), (label, code, err.getvalue())
    assert len(message) == 1 and "Traceback" not in err.getvalue(), err.getvalue()
