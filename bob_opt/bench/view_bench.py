"""``bob bench view``: how soon ``bob view RUN`` shows the arm in a browser, from the
command (wall clock, one run on this machine).

Each repeat starts ``python -m bob_opt.cli view RUN --port P`` afresh (a cold process,
numba's cache warm) while a headless Chromium (Debian's ``chromium``; started before the
clock, as a user's browser is open already) waits. The page is asked for as soon as the
port answers. Four times are taken from the command's start:

* *serving*: the port answers HTTP (the task re-planned and timed, the scene sent);
* *page loaded*: the page's load event;
* *first frame*: the first screenshot with the scene drawn (over 50 colours in the
  viewport; the page fades the scene in, the arm pale at first);
* *the arm drawn*: the first screenshot with the arm in its links' own colour
  (:func:`~bob_opt.bench.browser.arm_pixels`).

For scale, the same browser's time from asking for a bare viser page (one box, no
bob_opt) to its first frame is measured too: what the browser and viser's client cost
before any of the viewer's own work.

Software WebGL (SwiftShader) draws the page, so the last two are upper bounds: a
desktop GPU draws sooner. Screenshots are taken one after another, 0.1 s apart, and each
takes 0.5-5 s while the page plays the run, so each time is late by up to one screenshot.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np

from bob_opt.bench.browser import (ARM_MIN_PIXELS, VIEWPORT, Browser, arm_pixels, chromium_path,
                                   free_port, pixels)
from bob_opt.bench.record_bench import print_table
from bob_opt.errors import InputError

#: Stop waiting for a stage after this long [s] (a hang, not a figure).
PATIENCE = 180.0


def run(run_dir: str | Path | None = None, task: str | Path = "tasks/pick_and_place.toml",
        repeat: int = 3, echo=print) -> dict:
    """Measure and print; returns the median and the worst of each figure [s].

    Args:
        run_dir: A run's output directory to view; None: one is made first with
            ``bob run TASK --no-plots --no-replay`` (not timed).
    """
    if chromium_path() is None:
        raise InputError("bob bench view", "needs Debian's chromium (apt-get install chromium)")
    if run_dir is None:
        run_dir = Path(tempfile.mkdtemp(prefix="bob_bench_view_")) / "run"
        echo(f"making a run to view: bob run {task} --out {run_dir} (not timed)")
        done = subprocess.run([sys.executable, "-m", "bob_opt.cli", "run", str(task), "--no-plots",
                               "--no-replay", "--out", str(run_dir)], capture_output=True, text=True)
        if done.returncode != 0:
            last = (done.stderr.strip().splitlines() or [f"exit {done.returncode}"])[-1]
            raise InputError(str(task), f"its run to view failed: {last}")
    run_dir = Path(run_dir)
    if not (run_dir / "report.json").is_file():
        raise InputError(str(run_dir), "is not a run's output directory (no report.json)")
    rows = [_once(run_dir) for _ in range(max(1, repeat))]
    bare = [_bare_page() for _ in range(max(1, repeat))]
    figures = {name: {"median_s": float(np.median([r[name] for r in rows])),
                      "max_s": float(np.max([r[name] for r in rows])), "n": len(rows)}
               for name in rows[0]}
    echo(f"bob view {run_dir}: from the command to the arm in headless Chromium "
         f"(software WebGL), {len(rows)} fresh processes (wall clock, this run)")
    print_table(["figure", "median [s]", "worst [s]"],
                [[name, f"{f['median_s']:.2f}", f"{f['max_s']:.2f}"] for name, f in figures.items()]
                + [["for scale: a bare viser page, asked for -> first frame",
                    f"{np.median(bare):.2f}", f"{np.max(bare):.2f}"]])
    figures["bare viser page's first frame"] = {"median_s": float(np.median(bare)),
                                                "max_s": float(np.max(bare)), "n": len(bare)}
    return figures


def _first_frame(browser: Browser, deadline: float) -> None:
    """Wait for a screenshot with the scene drawn (over 50 colours in the viewport)."""
    while len(np.unique(pixels(browser.screenshot())[VIEWPORT].reshape(-1, 3), axis=0)) <= 50:
        if time.perf_counter() > deadline:
            raise RuntimeError(f"the page drew nothing within {PATIENCE:.0f} s")
        browser.pump(0.1)


def _bare_page() -> float:
    """Seconds from asking a browser for a bare viser page (one box) to its first frame."""
    from bob_opt.report.replay import viewer_server

    server = viewer_server()
    browser = Browser()
    try:
        server.scene.add_box("/box", color=(70, 75, 90), dimensions=(0.3, 0.3, 0.3))
        t0 = time.perf_counter()
        browser.navigate(f"http://127.0.0.1:{server.get_port()}/", timeout=PATIENCE)
        _first_frame(browser, t0 + PATIENCE)
        return time.perf_counter() - t0
    finally:
        browser.close()
        server.stop()


def _once(run_dir: Path) -> dict[str, float]:
    port = free_port()
    url = f"http://127.0.0.1:{port}/"
    browser = Browser()
    try:
        t0 = time.perf_counter()
        proc = subprocess.Popen([sys.executable, "-m", "bob_opt.cli", "view", str(run_dir),
                                 "--port", str(port)], stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE, text=True)
        try:
            serving = _serving(url, proc) - t0
            browser.navigate(url, timeout=PATIENCE)
            loaded = time.perf_counter() - t0
            deadline = time.perf_counter() + PATIENCE
            _first_frame(browser, deadline)
            first = time.perf_counter() - t0
            while arm_pixels(pixels(browser.screenshot())) < ARM_MIN_PIXELS:
                if time.perf_counter() > deadline:
                    raise RuntimeError(f"bob view: the arm was not drawn within {PATIENCE:.0f} s")
                browser.pump(0.1)
            arm = time.perf_counter() - t0
        finally:
            proc.send_signal(signal.SIGINT)  # as Ctrl-C: the viewer stops
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
    finally:
        browser.close()
    return {"serving": serving, "page loaded": loaded, "first frame": first, "the arm drawn": arm}


def _serving(url: str, proc: subprocess.Popen) -> float:
    """When ``url`` first answers (perf_counter); raises if the process ends first."""
    deadline = time.perf_counter() + PATIENCE
    while time.perf_counter() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"bob view exited {proc.returncode}: "
                               f"{(proc.stderr.read() if proc.stderr else '').strip()[-300:]}")
        try:
            with urllib.request.urlopen(url, timeout=1.0):
                return time.perf_counter()
        except (urllib.error.URLError, OSError):
            time.sleep(0.02)
    raise RuntimeError(f"bob view did not serve {url} within {PATIENCE:.0f} s")
