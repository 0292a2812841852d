"""``bob bench record``: how soon a signal ends ``bob run`` at each stage, and how much of
the record a SIGKILL costs (wall clock, this machine; the tests assert what happens,
this measures how fast).

* For each stage -- loading, planning, timing, verifying, moving, writing -- ``bob run``
  of a small task on the emulated arm is started ``tries`` times, the signal (SIGINT and
  SIGTERM alternately) is sent as the stage's progress line appears, and the time from
  the signal to the process's exit is taken; median and p95 per stage.
* SIGKILL at ``tries`` instants of the motion: the wall time from the last write of
  executed.csv (its modification time) to the kill.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


#: A small square task (two phases, about 3 s of motion): quick to plan and to run.
TASK = """kind = "square"
tool = "standard"
[[squares]]
plane = "xz"
centre = [0.22, 0.0, 0.18]
side = 0.05
points_per_side = 4
pitch_deg = 0.0
"""

#: The progress line that opens each stage (stderr of ``bob run``).
STAGES = {"loading": None, "planning": "bob: planning", "timing": "timing with",
          "verifying": "bob: verifying", "moving": "bob: [1/", "writing": "bob: writing the report"}


def print_table(header: list[str], rows: list[list]) -> None:
    """A Markdown table."""
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for row in rows:
        print("| " + " | ".join(str(v) for v in row) + " |")


def _spawn(task: Path, out: Path, plots: bool) -> subprocess.Popen:
    extra = [] if plots else ["--no-plots", "--no-replay"]
    return subprocess.Popen([sys.executable, "-m", "bob_opt.cli", "run", str(task), "--out",
                             str(out), *extra], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)


def _await(proc: subprocess.Popen, text: str | None, out: Path | None = None) -> bool:
    if text is None:  # loading: from when the record says so
        while out is not None and not (out / "report.json").exists():
            if proc.poll() is not None:
                return False
            time.sleep(0.001)
        return True
    assert proc.stderr is not None  # _spawn pipes it
    while True:
        line = proc.stderr.readline()
        if not line:
            return False
        if text in line:
            return True


def run(tries: int = 10) -> dict:
    folder = Path(tempfile.mkdtemp(prefix="bob_bench_record_"))
    task = folder / "task.toml"
    task.write_text(TASK)
    rows, figures = [], {}
    for stage, line in STAGES.items():
        latencies, statuses = [], []
        for k in range(tries):
            out = folder / f"{stage}{k}"
            proc = _spawn(task, out, plots=stage == "writing")
            if not _await(proc, line, out):
                proc.wait()
                continue
            sig = signal.SIGINT if k % 2 == 0 else signal.SIGTERM
            t0 = time.perf_counter()
            proc.send_signal(sig)
            proc.communicate(timeout=120)
            latencies.append(time.perf_counter() - t0)
            try:
                report = json.loads((out / "report.json").read_text())
                statuses.append(f"{report['status']}/{report.get('stage')}")
            except (OSError, ValueError):
                statuses.append("no report")
        lat = np.array(latencies) * 1000
        figures[stage] = {"median_ms": float(np.median(lat)), "p95_ms": float(np.percentile(lat, 95)),
                          "n": len(lat), "outcomes": sorted(set(statuses))}
        rows.append([stage, f"{np.median(lat):.0f}", f"{np.percentile(lat, 95):.0f}", len(lat),
                     ", ".join(sorted(set(statuses)))])
    print("time from the signal to bob run's exit (wall; SIGINT and SIGTERM alternately):")
    print_table(["stage", "median ms", "p95 ms", "tries", "status/stage in report.json"], rows)
    gaps = []
    for k, delay in enumerate(np.linspace(0.0, 2.0, tries)):
        out = folder / f"kill{k}"
        proc = _spawn(task, out, plots=False)
        if not _await(proc, STAGES["moving"]):
            proc.wait()
            continue
        time.sleep(float(delay))
        killed = time.time()
        proc.kill()
        proc.communicate(timeout=60)
        path = out / "executed.csv"
        if path.exists() and json.loads((out / "report.json").read_text())["status"] == "running":
            gaps.append(killed - os.stat(path).st_mtime)
    gap = np.array(gaps) * 1000
    if len(gap):
        figures["sigkill_gap_ms"] = {"median": float(np.median(gap)), "max": float(gap.max()),
                                     "n": len(gap)}
        print(f"\nSIGKILL while moving ({len(gap)} kills): executed.csv last written "
              f"{np.median(gap):.0f} ms (median), {gap.max():.0f} ms (max) before the kill")
    return figures
