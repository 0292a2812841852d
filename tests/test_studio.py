"""bob studio: a release of the gizmo plans, times and checks the move and shows it; kept
moves save as a task file that bob run accepts (and runs ok on the emulated arm)."""

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import bob_opt
from bob_opt.report.replay import viewer_server
from bob_opt.studio import Studio
from bob_opt.tasks.task import load_task

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def task():
    return load_task(ROOT / "tasks" / "pick_and_place.toml")


@pytest.fixture
def studio(task):
    server = viewer_server()
    yield Studio(server, task)
    server.stop()


def test_a_gizmo_held_still_plans_where_it_is_and_a_release_there_adds_nothing(task):
    """While the gizmo is dragged, a pause of ``settle`` plans where it is (as a
    release would); the release at the same place then keeps that plan."""
    import time

    server = viewer_server()
    studio = Studio(server, task, settle=0.05)
    try:
        studio.gizmo.position = (0.20, 0.05, 0.12)
        studio.on_gizmo(SimpleNamespace(phase="update"))
        deadline = time.monotonic() + 60.0  # a hang guard, not a figure
        while studio.planned_by != "pause" and time.monotonic() < deadline:
            time.sleep(0.01)
        p = studio.preview
        assert p is not None and p.check.ok and studio.planned_by == "pause"
        np.testing.assert_allclose(p.target, (0.20, 0.05, 0.12), atol=1e-12)
        studio.on_gizmo(SimpleNamespace(phase="end"))
        assert studio.preview is p and studio.planned_by == "pause"
        assert list(studio.gizmo_phases) == ["update", "end"]
        studio.gizmo.position = (0.21, 0.05, 0.12)  # moved on: the release plans anew
        studio.on_gizmo(SimpleNamespace(phase="end"))
        assert studio.preview is not p and studio.planned_by == "release"
    finally:
        studio.close()
        server.stop()


def test_a_release_plans_times_checks_and_shows_the_move(studio):
    goal = (0.20, 0.05, 0.12)
    studio.gizmo.position = goal
    studio.on_gizmo(SimpleNamespace(phase="update"))  # while dragging: nothing yet
    assert studio.preview is None
    studio.on_gizmo(SimpleNamespace(phase="end"))  # the release
    p = studio.preview
    assert p is not None and p.check.ok and studio.error == ""
    np.testing.assert_allclose(studio.tip(p.q[-1]), goal, atol=1e-9)
    assert p.trajectory.duration > 0 and p.stage_s["total"] >= p.stage_s["plan"] > 0
    assert studio.shown().preview_path and "clearance" in studio.status.content
    # the arm is drawn at the goal
    T = studio.world.body_transforms(p.q[-1])
    np.testing.assert_allclose(studio.shown().arm[-1], T[-1][:3, 3], atol=1e-6)


def test_keep_undo_save_and_the_saved_file_plans_the_same_moves(studio, tmp_path):
    with pytest.raises(ValueError, match="no clear move"):
        studio.keep()
    targets = [(0.20, 0.05, 0.12), (0.15, -0.10, 0.10), (0.22, 0.0, 0.08)]
    for goal in targets:
        assert studio.target(goal) is not None
        studio.keep()
    assert len(studio.moves) == 3 and studio.shown().kept_paths == 3
    studio.undo()
    assert len(studio.moves) == 2 and studio.shown().kept_paths == 2
    np.testing.assert_array_equal(studio.q_end, studio.moves[-1].q[-1])
    path = studio.save(tmp_path / "mine.toml")
    saved = load_task(path)
    assert saved.kind == "moves" and [s.position for s in saved.steps] == [tuple(t) for t in targets[:2]]
    assert set(saved.scene.objects) == set(studio.scene.objects)  # the same scene
    plan = saved.plan()
    np.testing.assert_allclose(plan.phases[-1].vias[-1], studio.moves[-1].q[-1], atol=1e-6)


def test_a_move_the_servos_cannot_drive_is_shown_but_cannot_be_kept(studio):
    from bob_opt.timing import JointLimits

    # the move as TOPP-RA times it to the model's limits: within the servos' torque
    p = studio.target((0.15, -0.10, 0.10))
    assert p is not None and p.check.ok and 0 < p.check.peak_load < 1
    # timed three times as hard, the limits still pass but the servos' speed-torque line not
    studio.limits = JointLimits.from_model(studio.model, 3.0)
    p = studio.target((0.20, 0.05, 0.12))
    assert p is not None and not p.check.ok and p.check.peak_load > 1
    assert all("needs" in problem and "N m" in problem for problem in p.check.problems)
    assert studio.error.startswith("not runnable: joint ") and "its servo has" in studio.error
    assert "not runnable" in studio.status.content
    with pytest.raises(ValueError, match="no clear move"):
        studio.keep()
    assert studio.moves == []


def test_out_of_reach_says_where_it_can_reach_and_the_pitch_moves_the_shell(studio):
    assert studio.target((0.40, 0.0, 0.05), pitch=math.radians(90)) is None
    assert "out of reach" in studio.error and "the nearest it reaches at 90 deg" in studio.error
    assert studio.region().contains(np.array(
        [float(v) for v in studio.error.split("deg: (")[1].split(")")[0].split(",")]))
    studio.pitch_slider.value = 30.0
    studio.pitch_changed()
    assert studio.pitch == pytest.approx(math.radians(30))
    assert studio.shown().shells == 3  # 70 deg (the start), 90 deg, 30 deg: one shell each


def test_bench_studio_prints_the_latency(capsys):
    from bob_opt.cli import main

    assert main(["bench", "studio", "--moves", "3"]) == 0
    out = capsys.readouterr().out
    assert "3 releases" in out and "shown  median" in out and "p95" in out


@pytest.mark.slow
def test_a_saved_studio_task_runs_ok_on_the_emulated_arm(studio, tmp_path):
    from bob_opt.cli import main

    for goal in [(0.20, 0.05, 0.12), (0.15, -0.10, 0.10)]:
        studio.target(goal)
        studio.keep()
    path = studio.save(tmp_path / "studio.toml")
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 0
    import json

    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report["status"] == "ok" and report["kind"] == "moves"


@pytest.mark.slow
def test_the_run_button_runs_the_kept_moves_on_the_emulated_arm(studio):
    for goal in [(0.20, 0.05, 0.12), (0.15, -0.10, 0.10)]:
        studio.target(goal)
        studio.keep()
    studio.run_in_background()  # what the button does
    assert "on the emulated arm" in studio.status.content
    assert studio.wait_for_run(300)
    assert "run: **ok**" in studio.run_text and "s of motion (simulated)" in studio.run_text
    assert "run: **ok**" in studio.status.content
    studio.run_in_background()  # a second run, once the first is over ...
    studio.stop_run()  # ... stopped at once: it ends interrupted, the arm at rest
    assert studio.wait_for_run(300)
    assert "run: **interrupted**" in studio.run_text, studio.run_text


ORANGE = (240, 140, 20)  # the preview's tip path


def _orange(png: bytes) -> int:
    from bob_opt.bench.browser import pixels

    img = pixels(png)
    return int((np.abs(img - ORANGE).max(axis=-1) <= 30).sum())


@pytest.mark.slow
def test_a_gizmo_drag_in_chromium_plans_the_move_and_keep_keeps_it(task, chromium, tmp_path):
    """A real drag of the gizmo's x arrow in the page (DevTools mouse events over the
    arrow, found by projecting it with the client's camera): the release plans the move
    to where the page left the gizmo, and the page shows it; the page's Keep keeps it."""
    import json
    import threading
    import time

    from bob_opt.bench.browser import Browser, free_port, page_pixel
    from bob_opt.studio import GIZMO, serve_studio

    port = free_port()
    up, stop = [], threading.Event()
    thread = threading.Thread(target=serve_studio, args=(task, port),
                              kwargs={"ready": up.append, "stop": stop}, daemon=True)
    thread.start()
    browser = Browser()
    # guards against a hang, not figures (software WebGL on a loaded machine)
    deadline = time.monotonic() + 180.0
    try:
        while not up and time.monotonic() < deadline:
            time.sleep(0.05)
        studio = up[0]
        start = np.array([0.18, 0.05, 0.12])
        studio.gizmo.position = start  # placed, not released: nothing planned yet
        browser.navigate(f"http://127.0.0.1:{port}/")
        while not studio.server.get_clients() and time.monotonic() < deadline:
            browser.pump(0.1)
        client = next(iter(studio.server.get_clients().values()))
        eye = start + [0.05, -0.35, 0.25]
        seen: list = []  # the cameras the page reports back
        client.camera.on_update(lambda cam: seen.append((cam.position.copy(), cam.look_at.copy())))
        client.camera.position = eye
        client.camera.look_at = start
        while not any(np.allclose(pos, eye, atol=1e-6) and np.allclose(at, start, atol=1e-6)
                      for pos, at in seen) and time.monotonic() < deadline:
            browser.pump(0.1)
        camera = client.camera
        rect = json.loads(browser.evaluate(
            "JSON.stringify(document.querySelector('canvas').getBoundingClientRect())"))
        browser.pump(1.0)  # the page draws from the new camera
        before = browser.screenshot()
        assert studio.preview is None
        # grab the x arrow three quarters along it and pull it 3 cm further out
        grab = page_pixel(camera, rect, start + [0.75 * GIZMO, 0, 0])
        to = page_pixel(camera, rect, start + [0.75 * GIZMO + 0.03, 0, 0])
        browser.drag(grab, to)

        def at_gizmo() -> bool:  # a preview planned where the gizmo is now
            return studio.preview is not None and np.array_equal(studio.preview.target,
                                                                 studio.gizmo.position)

        # until the page has said all it will (no new gizmo event over a pump) and the
        # preview is where it left the gizmo: a pause mid-drag may have planned before
        events = -1
        while not (at_gizmo() and studio.gizmo_events == events) and time.monotonic() < deadline:
            events = studio.gizmo_events
            browser.pump(0.5)
        p = studio.preview
        shows = "no preview" if p is None else f"{p.trajectory.duration:.2f} s, clearance"
        after, text = before, ""
        # the page shows the plan and draws its tip path (the software-WebGL warning has an
        # orange bar of its own)
        while not (shows in text and _orange(after) > _orange(before) + 100) \
                and time.monotonic() < deadline:
            browser.pump(0.2)
            after = browser.screenshot()
            text = browser.evaluate("document.body.innerText")
        browser.evaluate("[...document.querySelectorAll('button')]"
                         ".find(b => b.innerText.trim() === 'Keep').click()")
        kept, listed = "", "no preview" if p is None else (
            f"to ({p.target[0]:.3f}, {p.target[1]:.3f}, {p.target[2]:.3f}) m at 70 deg")
        while listed not in kept and time.monotonic() < deadline:
            browser.pump(0.1)
            kept = browser.evaluate("document.body.innerText")
    finally:
        browser.close()
        stop.set()
        thread.join(timeout=20)
    moved = np.asarray(studio.gizmo.position) - start
    assert moved[0] == pytest.approx(0.03, abs=0.005) and np.allclose(moved[1:], 0, atol=1e-9)
    # (the release plans it, or, should the page's release message not come, the pause
    # after the last update does: the same move either way)
    phases = list(studio.gizmo_phases)
    assert p is not None and p.check.ok, (studio.error, studio.planned_by, phases)
    assert "start" in phases and "update" in phases, phases
    np.testing.assert_allclose(p.target, studio.gizmo.position, atol=1e-12)  # where the page left it
    np.testing.assert_allclose(studio.tip(p.q[-1]), p.target, atol=1e-6)
    assert shows in text and _orange(after) > _orange(before) + 100  # the page shows it
    assert len(studio.moves) == 1 and studio.moves[0] is p
    assert listed in kept  # the page lists it
    # (tests/screenshots/studio_drag.png is one such, committed)
    (tmp_path / "studio_drag.png").write_bytes(after)
