"""``bob bench studio``: ``bob studio``'s replanning latency, from a release of the gizmo to
the new motion drawn, per stage (wall clock, server side)."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from bob_opt._resources import shipped_task
from bob_opt.report.replay import viewer_server
from bob_opt.studio import Studio
from bob_opt.tasks.task import load_task


def run(n: int = 20, seed: int = 0, task_file: str | Path | None = None, echo=print) -> dict:
    """The studio's replanning latency (wall clock): ``n`` releases of the gizmo at seeded
    targets within 12-24 cm at 70 deg over pick_and_place's scene, each planned from the
    last kept move; medians and p95 per stage, and from the release to the new motion
    drawn (sent to the page), server side."""

    task = load_task(task_file or shipped_task("pick_and_place"))
    server = viewer_server()
    try:
        studio = Studio(server, task)
        rng = np.random.default_rng(seed)
        studio.target([0.2, 0.0, 0.12])  # imports and first compilations, not counted
        rows: list[dict[str, float]] = []
        failed = 0
        while len(rows) + failed < n:
            r, th = rng.uniform(0.12, 0.24), rng.uniform(-1.2, 1.2)
            goal = [r * math.cos(th), r * math.sin(th), rng.uniform(0.06, 0.18)]
            t0 = time.perf_counter()
            p = studio.target(goal)
            shown = time.perf_counter() - t0
            if p is None:
                failed += 1
                continue
            rows.append({**p.stage_s, "shown": shown})
            if p.check.ok:
                studio.keep()
    finally:
        server.stop()
    out = {k: {"median_ms": float(np.median([r[k] for r in rows]) * 1e3),
               "p95_ms": float(np.percentile([r[k] for r in rows], 95) * 1e3)}
           for k in ("plan", "time", "check", "total", "shown")} if rows else {}
    echo(f"bob studio replanning, {n} releases over pick_and_place's scene at 70 deg (seed "
         f"{seed}; {failed} out of reach or without a path): per release, server side")
    for k, f in out.items():
        echo(f"  {k:6s} median {f['median_ms']:7.1f} ms   p95 {f['p95_ms']:7.1f} ms")
    echo("  (wall clock, this run; the target: p95 <= 100 ms from release to the new motion)")
    return out
