"""``bob bench startup``: how fast ``bob`` answers, in one run on this machine (wall
clock; the tests assert what is loaded, this measures how long it takes).

Each figure is the median of ``repeat`` fresh processes (``python -m bob_opt.cli``, so
no launcher shim is counted):

* ``import bob_opt``; ``bob --help``;
* a broken task file's one-line error (``bob run broken.toml``);
* ``bob run TASK --plan-only``, warm (numba's compiled code cached) and cold (an empty
  numba cache, as on a new machine: ``NUMBA_CACHE_DIR`` set to a fresh folder);
* a full ``bob run TASK`` on the emulated arm, warm and cold: its wall time, and the
  motion time it ran in simulated time (the real-time factor is motion / execution).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bob_opt.bench.record_bench import print_table

#: A task file with a key missing (no holders): the error comes from validation.
BROKEN = 'kind = "pick_and_place"\ntimings = "toppra"\n'


def _timed(argv: list[str], env: dict | None = None, ok: tuple[int, ...] = (0,)) -> float:
    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, *argv], capture_output=True, text=True, env=env,
                         timeout=900)
    wall = time.perf_counter() - t0
    if res.returncode not in ok:
        raise RuntimeError(f"{' '.join(argv)} exited {res.returncode}: {res.stderr[-500:]}")
    return wall


def run(task: str | Path = "tasks/pick_and_place.toml", repeat: int = 5,
        runs: int = 3) -> dict:
    """Measure and print; returns the figures [s]."""
    folder = Path(tempfile.mkdtemp(prefix="bob_bench_startup_"))
    broken = folder / "broken.toml"
    broken.write_text(BROKEN)
    cli = ["-m", "bob_opt.cli"]
    plan_only = [*cli, "run", str(task), "--plan-only", "--out", str(folder / "plan")]
    full = [*cli, "run", str(task), "--no-plots", "--no-replay", "--out", str(folder / "run")]

    def cold_env() -> dict:
        return {**os.environ, "NUMBA_CACHE_DIR": tempfile.mkdtemp(dir=folder, prefix="numba_")}

    def motion() -> tuple[float, float]:
        report = json.loads((folder / "run" / "report.json").read_text())
        return report["duration_s"], report["wall_clock"]["execution_s"]

    figures: dict[str, dict] = {}

    def add(name: str, walls: list[float], **extra) -> None:
        figures[name] = {"median_s": float(np.median(walls)), "min_s": float(np.min(walls)),
                         "n": len(walls), **extra}

    add("import bob_opt", [_timed(["-c", "import bob_opt"]) for _ in range(repeat)])
    add("bob --help", [_timed([*cli, "--help"]) for _ in range(repeat)])
    add("broken task file's error", [_timed([*cli, "run", str(broken), "--out",
                                             str(folder / "broken")], ok=(2,))
                                     for _ in range(repeat)])
    _timed(plan_only)  # the numba cache beside the sources, filled if it was not
    add("--plan-only, warm", [_timed(plan_only) for _ in range(repeat)])
    add("--plan-only, cold", [_timed(plan_only, cold_env()) for _ in range(max(1, runs))])
    for label, env in (("warm", None), ("cold", "cold")):
        walls, motions, executions = [], [], []
        for _ in range(max(1, runs)):
            walls.append(_timed(full, cold_env() if env else None))
            m, e = motion()
            motions.append(m)
            executions.append(e)
        add(f"full run, {label}", walls, motion_s=float(np.median(motions)),
            execution_s=float(np.median(executions)))
    rows = [[name, f"{f['median_s']:.2f}", f"{f['min_s']:.2f}", f["n"]] for name, f in figures.items()]
    print(f"bob's start-up and run times, wall clock, this machine ({task}):")
    print_table(["what", "median s", "min s", "runs"], rows)
    warm, cold = figures["--plan-only, warm"]["median_s"], figures["--plan-only, cold"]["median_s"]
    full_warm = figures["full run, warm"]
    print(f"\n--plan-only cold / warm: {cold / warm:.2f}x; full run: "
          f"{full_warm['motion_s']:.1f} s of motion (simulated) executed in "
          f"{full_warm['execution_s']:.1f} s ({full_warm['motion_s'] / full_warm['execution_s']:.1f}x "
          f"real time), {full_warm['median_s']:.1f} s from the command to its exit")
    return figures
