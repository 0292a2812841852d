"""``bob view``'s viewer: the timeline, the phase list, the plots and the outcome move and
show what they say (server side), and the page shows them in headless Chromium."""

import dataclasses
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import bob_opt
from bob_opt.report.replay import FPS, frames_from_run, viewer_server
from bob_opt.report.viewer import Viewer, outcome_markdown

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def square():
    timed = bob_opt.load_task(ROOT / "tasks" / "square.toml").plan().time("toppra")
    frames = frames_from_run(timed, [])
    # as if executed, 0.01 rad off the plan
    executed = [dataclasses.replace(f, executed=f.planned + 0.01) for f in frames]
    return timed, frames, executed


@pytest.fixture
def server():
    server = viewer_server()
    yield server
    server.stop()


def _arm(viewer):
    planned = next(iter(viewer.scene._worlds.values()))[0]
    return np.array([h.position for h in planned.values()])


REPORT = {"status": "out_of_tolerance", "out_of_tolerance": ["tip_path_max_deviation_mm"],
          "tolerances": [{"figure": "tip_path_max_deviation_mm", "limit": 2.0, "bound": "max"}],
          "task_figures": {"tip_path_max_deviation_mm": 2.4,
                           "tip_paths": [{"phase": "square 1 (xy): trace", "index": 2,
                                          "max_mm": 2.4, "rms_mm": 0.3}]}}


def test_the_timeline_moves_the_arm_and_the_phase_list_jumps(server, square):
    timed, frames, executed = square
    viewer = Viewer(server, timed.plan, executed, REPORT)
    at_start = _arm(viewer)
    assert viewer.index == 0 and viewer.slider.value == 0.0
    viewer.seek(viewer.duration / 2)
    assert not np.allclose(_arm(viewer), at_start)  # the arm moved
    assert viewer.slider.value == pytest.approx(viewer.duration / 2, abs=1e-3)
    for k, phase in enumerate(timed.plan.phases):
        viewer.jump(k)
        assert viewer.frame.phase == k and viewer.t == viewer.starts[k]
        assert f"**{k + 1}/{len(timed.plan.phases)}** {phase.name}" in viewer.phase_text.content
    assert [b.label for b in viewer.phase_buttons] == [f"{k + 1}. {p.name}" for k, p in
                                                       enumerate(timed.plan.phases)]
    with pytest.raises(ValueError, match="no phase 99"):
        viewer.jump(98)


def test_play_pause_speed_and_the_wrap(server, square):
    timed, frames, _ = square
    viewer = Viewer(server, timed.plan, frames)
    viewer.tick(0.5)
    assert viewer.t == pytest.approx(0.5)
    viewer.pause()
    assert viewer.play_button.label == "Play"
    viewer.tick(1.0)
    assert viewer.t == pytest.approx(0.5)  # paused: still
    viewer.play()
    viewer.speed = 4.0
    viewer.tick(0.25)
    assert viewer.t == pytest.approx(1.5)
    viewer.seek(viewer.duration)
    viewer.tick(1.0)  # past the end: from the start again
    assert viewer.t == 0.0 and viewer.index == 0
    assert viewer.plots == []  # nothing executed, no tracking plots


def test_tracking_plots_and_the_outcome(server, square):
    timed, _, executed = square
    viewer = Viewer(server, timed.plan, executed, REPORT)
    assert len(viewer.plots) == 4
    t, planned, measured = viewer.plots[1].data
    np.testing.assert_allclose(measured - planned, np.degrees(0.01), atol=1e-9)
    assert t[0] == 0.0 and len(t) == len(executed)
    text = viewer.outcome.content
    assert "status: out_of_tolerance" in text and "✗ tip_path_max_deviation_mm: 2.4 (≤ 2.0)" in text
    assert "square 1 (xy): trace" in text and "max_mm 2.4" in text
    ok = outcome_markdown({**REPORT, "status": "ok", "out_of_tolerance": []})
    assert "✓ tip_path_max_deviation_mm" in ok


def test_each_judged_object_has_its_outcome_over_it_where_the_physics_left_it(server):
    timed = bob_opt.load_task(ROOT / "tasks" / "pick_and_place.toml").plan().time("toppra")
    names = sorted(timed.plan.scene.objects)
    moved = np.array(timed.plan.scene.objects[names[0]].pose, dtype=float)
    moved[:3, 3] += [0.05, -0.02, 0.0]
    report = {"status": "out_of_tolerance", "task_figures": {"objects": [
        {"name": names[0], "outcome": "off_target", "position_error_mm": 12.34},
        {"name": names[1], "outcome": "missing"}]}}
    viewer = Viewer(server, timed.plan, frames_from_run(timed, []), report,
                    physics={"objects": {names[0]: moved.tolist()}})
    labels = viewer.outcome_labels
    assert set(labels) == {names[0], names[1]}
    assert labels[names[0]].text == f"{names[0]}: off_target (12.3 mm)"
    assert labels[names[1]].text == f"{names[1]}: missing"
    np.testing.assert_allclose(labels[names[0]].position, moved[:3, 3] + [0, 0, 0.04], atol=1e-6)
    start = np.asarray(timed.plan.scene.objects[names[1]].pose)[:3, 3]
    np.testing.assert_allclose(labels[names[1]].position, start + [0, 0, 0.04], atol=1e-6)
    assert Viewer(server, timed.plan, frames_from_run(timed, [])).outcome_labels == {}
    # bob view of a run's folder: the report says where the physics left it
    report["task_figures"]["objects"][0]["final_position_m"] = moved[:3, 3].tolist()
    again = Viewer(server, timed.plan, frames_from_run(timed, []), report).outcome_labels
    np.testing.assert_allclose(again[names[0]].position, moved[:3, 3] + [0, 0, 0.04], atol=1e-6)


@pytest.mark.slow
def test_the_viewer_page_shows_its_timeline_and_moves_the_arm_in_chromium(square, chromium,
                                                                         tmp_path):
    from bob_opt.bench.browser import ARM_MIN_PIXELS, Browser, arm_pixels, changed, free_port, pixels
    from bob_opt.report.viewer import serve_viewer

    timed, _, executed = square
    port = free_port()
    up, stop = [], threading.Event()
    thread = threading.Thread(target=serve_viewer, args=(timed.plan, executed, port, REPORT),
                              kwargs={"ready": up.append, "stop": stop}, daemon=True)
    thread.start()
    browser = Browser()
    try:
        deadline = time.monotonic() + 60.0
        while not up and time.monotonic() < deadline:
            time.sleep(0.05)
        viewer = up[0]
        viewer.pause()
        viewer.seek(0.0)
        browser.navigate(f"http://127.0.0.1:{port}/")
        # guards against a hang, not figures (software WebGL on a loaded machine)
        deadline = time.monotonic() + 180.0
        first = pixels(browser.screenshot())
        while arm_pixels(first) < ARM_MIN_PIXELS and time.monotonic() < deadline:
            browser.pump(0.25)
            first = pixels(browser.screenshot())
        first_png = browser.screenshot()
        text = browser.evaluate("document.body.innerText")
        # the page's phase list, clicked in the page: the server's timeline jumps, the arm follows
        browser.evaluate("[...document.querySelectorAll('button')]"
                         ".find(b => b.innerText.trim().startsWith('3. ')).click()")
        while viewer.index == 0 and time.monotonic() < deadline:
            browser.pump(0.1)
        jumped = (viewer.frame.phase, viewer.t)
        second = pixels(browser.screenshot())
        while changed(first, second) <= 0.002 and time.monotonic() < deadline:
            browser.pump(0.25)
            second = pixels(browser.screenshot())
        second_png = browser.screenshot()
    finally:
        browser.close()
        stop.set()
        thread.join(timeout=20)
    for label in ("Timeline", "Phases", "Outcome", "Tracking", "1. " + timed.plan.phases[0].name):
        assert label in text, label
    assert jumped == (2, viewer.starts[2])
    assert arm_pixels(first) >= ARM_MIN_PIXELS and changed(first, second) > 0.002
    # (tests/screenshots/viewer_*.png are two such, committed)
    (tmp_path / "viewer_start.png").write_bytes(first_png)
    (tmp_path / "viewer_phase3.png").write_bytes(second_png)
    assert first_png[:8] == second_png[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_bench_view_times_bob_view_from_the_command_to_the_arm(shipped_runs, chromium, capsys):
    from bob_opt.bench import view_bench
    from bob_opt.cli import main
    from bob_opt.errors import InputError

    assert main(["bench", "view", "--run", str(shipped_runs["square"][1]), "--repeat", "1"]) == 0
    out = capsys.readouterr().out
    rows = {line.split("|")[1].strip(): float(line.split("|")[2]) for line in out.splitlines()
            if line.startswith("| ") and not line.startswith("| figure")}
    order = ["serving", "page loaded", "first frame", "the arm drawn"]
    assert [k for k in rows if k in order] == order
    assert 0 < rows["serving"] <= rows["page loaded"] <= rows["first frame"] <= rows["the arm drawn"]
    assert any(k.startswith("for scale: a bare viser page") for k in rows)
    with pytest.raises(InputError, match="no report.json"):
        view_bench.run(ROOT / "tasks", repeat=1)


def test_bench_view_without_chromium_is_one_line(monkeypatch, capsys):
    from bob_opt.bench import view_bench
    from bob_opt.cli import main

    monkeypatch.setattr(view_bench, "chromium_path", lambda: None)
    assert main(["bench", "view", "--repeat", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "apt-get install chromium" in err
