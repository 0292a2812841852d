import math
from pathlib import Path

import numpy as np
import pytest

from bob_opt import forward_kinematics
from bob_opt.errors import InputError, UnreachableError
from bob_opt.tasks.square import Square, load_square_task, trace_squares
from bob_opt.model.arm_model import default_model

MODEL = default_model()

TASKS = Path(__file__).resolve().parent.parent / "tasks"


def test_square_points_lie_on_the_square():
    sq = Square("xz", (0.2, 0.0, 0.15), 0.08, 5, 0.0)
    pts = sq.points()
    assert len(pts) == 21
    np.testing.assert_allclose(pts[0], pts[-1])
    np.testing.assert_allclose(pts[:, 1], 0.0)
    # each point is on the boundary: max-norm distance to the centre = side / 2
    rel = pts[:, [0, 2]] - [0.2, 0.15]
    np.testing.assert_allclose(np.abs(rel).max(axis=1), 0.04, atol=1e-12)


def test_shipped_squares_trace_within_1um():
    task = load_square_task(TASKS / "square.toml", MODEL)
    assert {s.plane for s in task.squares} == {"xy", "xz", "yz"}
    trace = trace_squares(task, MODEL)
    for sq, pts, q in zip(task.squares, trace.targets, trace.joints):
        tip = forward_kinematics(q, tool=task.tool)[:, :3, 3]
        assert np.abs(tip - pts).max() < 1e-6
        pitch = q[:, 1:].sum(axis=1)
        np.testing.assert_allclose(pitch, sq.pitch, atol=1e-9)


def _write(tmp_path, text):
    path = tmp_path / "sq.toml"
    path.write_text(text)
    return path


GOOD = """kind = "square"
[[squares]]
plane = "xz"
centre = [0.22, 0.0, 0.18]
side = 0.08
"""


def test_good_minimal_file(tmp_path):
    task = load_square_task(_write(tmp_path, GOOD), MODEL)
    assert task.tool == "standard" and task.squares[0].pitch == 0.0


@pytest.mark.parametrize("edit, key", [
    (GOOD.replace('plane = "xz"', 'plane = "ab"'), "squares[0].plane"),
    (GOOD.replace("side = 0.08", "side = -0.08"), "squares[0].side"),
    (GOOD.replace("side = 0.08", "side = nan"), "squares[0].side"),
    (GOOD.replace("side = 0.08", 'side = "big"'), "squares[0].side"),
    (GOOD.replace("centre = [0.22, 0.0, 0.18]", "centre = [0.22, 0.0]"), "squares[0].centre"),
    (GOOD + "colour = 3\n", "squares[0].colour"),
    ('kind = "square"\ntool = "laser"\n' + GOOD.split("\n", 1)[1], "tool"),
    ('kind = "square"\n', "squares"),
])
def test_bad_square_files_name_the_key(tmp_path, edit, key):
    with pytest.raises(InputError) as exc:
        load_square_task(_write(tmp_path, edit), MODEL)
    assert exc.value.field == key
    assert str(tmp_path / "sq.toml") in str(exc.value)


def test_unreachable_square_names_it(tmp_path):
    path = _write(tmp_path, GOOD.replace("centre = [0.22, 0.0, 0.18]", "centre = [0.6, 0.0, 0.18]"))
    with pytest.raises(UnreachableError, match=r"squares\[0\]"):
        trace_squares(load_square_task(path, MODEL), MODEL)


def test_pitch_in_degrees(tmp_path):
    task = load_square_task(_write(tmp_path, GOOD + "pitch_deg = 30\n"), MODEL)
    assert task.squares[0].pitch == pytest.approx(math.radians(30))
