"""replay.html, the run in 3-D: self-contained, and it plays in a real browser (headless
Chromium), with no request leaving the file."""

import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from bob_opt.bench.browser import (ARM_MIN_PIXELS, VIEWPORT, Browser, arm_pixels, changed,
                                    free_port, pixels)


@pytest.mark.slow
def test_replay_is_written_beside_the_report_and_small(shipped_runs):
    for name, (code, out, _) in shipped_runs.items():
        page = out / "replay.html"
        assert code == 0 and page.is_file(), name
        text = page.read_text()
        assert "__VISER_EMBED_DATA__" in text
        assert f"<title>{name}: bob_opt replay</title>" in text and "<title>Viser" not in text
        assert page.stat().st_size <= 10_000_000, name


@pytest.mark.slow
def test_replay_plays_in_headless_chromium_from_the_file_alone(shipped_runs, chromium):
    page = shipped_runs["pick_and_place"][1] / "replay.html"
    browser = Browser()
    try:
        browser.navigate(page.as_uri())
        # a guard against a hang, not a figure: on a loaded machine software WebGL can
        # take tens of seconds for its first frames; each wait ends as soon as it is met
        deadline = time.monotonic() + 180.0
        first = pixels(browser.screenshot())
        while arm_pixels(first) < ARM_MIN_PIXELS and time.monotonic() < deadline:
            browser.pump(0.25)
            first = pixels(browser.screenshot())
        browser.pump(1.0)
        second = pixels(browser.screenshot())
        while changed(first, second) <= 0.002 and time.monotonic() < deadline:
            browser.pump(0.5)
            second = pixels(browser.screenshot())
        requests = list(browser.requests)
    finally:
        browser.close()
    # nothing but the page itself and what it carries inline
    assert requests and all(u == page.as_uri() or u.startswith(("data:", "blob:")) for u in requests), \
        [u for u in requests if not u.startswith("data:")]
    assert len(np.unique(first[VIEWPORT].reshape(-1, 3), axis=0)) > 50  # not blank
    assert arm_pixels(first) >= ARM_MIN_PIXELS  # the arm is in view
    assert changed(first, second) > 0.002  # it moved


@pytest.mark.slow
@pytest.mark.parametrize("what", ["plan", "run"])
def test_bob_view_serves_on_localhost_and_stops_on_ctrl_c(shipped_runs, what):
    import signal
    import sys
    import urllib.request

    root = Path(__file__).resolve().parent.parent
    target = str(root / "tasks" / "square.toml") if what == "plan" else str(shipped_runs["square"][1])
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "bob_opt.cli", "view", target, "--port", str(port)],
                            cwd=root, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline, page = time.monotonic() + 60.0, ""
        while time.monotonic() < deadline and proc.poll() is None:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=2) as reply:
                    page = reply.read().decode("utf-8", "replace")
                break
            except OSError:
                time.sleep(0.2)
        assert "<html" in page.lower(), proc.stderr.read() if proc.poll() is not None else "no page"
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert "stopped the viewer" in err and "Traceback" not in err


def test_bob_view_of_nothing_is_one_line(tmp_path, capsys):
    from bob_opt.cli import main

    assert main(["view", str(tmp_path / "nowhere")]) == 2
    assert main(["view", str(tmp_path)]) == 2  # a folder with no report.json
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "nowhere" in err[0] and "report.json" in err[1]
