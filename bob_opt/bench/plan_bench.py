"""``bob bench plan``: this planner against its earlier path and OMPL's RRTConnect + path
simplification, in the same run.

* ``bob_opt``: sphere-bounded collision world, compiled A*.
* ``bob_opt, FCL + Python A*``: the same planner on the earlier path -- a world without
  sphere covers (FCL with bounding boxes) and the pure-Python search.
* ``ompl RRTConnect``: OMPL with ``CollisionWorld.in_collision`` as its state validity
  checker.

All plan the same moves in the same scenes. Every returned path, from any planner, must
then pass the same 1 mm swept check (FCL's exact clearance figure) to count as a success.

Scenes: the BOB report's Task-2 layout and seeded random holder layouts. Moves: from above one
holder to above another, 5 cm over the cube tops (high transfers) and 12 mm over them
(low transfers, which have to go round the cubes in between).
"""

from __future__ import annotations

import math
import time

import numpy as np

from bob_opt.collision.swept import check_path
from bob_opt.collision.world import CollisionWorld
from bob_opt.errors import BobError
from bob_opt.ik.closed_form import solve_closed_form
from bob_opt.planning.planner import Planner, PlannerConfig, path_lengths
from bob_opt.scene.library import REPORT_HOLDERS, Holder, pick_and_place_scene

APPROACHES = (0.05, 0.012)  # [m] tip above the cube top: high transfers and low ones
PITCH = math.radians(70.0)


def random_layout(rng: np.random.Generator, n: int = 3) -> tuple[Holder, ...]:
    """``n`` holders within reach, apart from each other, with cubes on all but one."""
    holders: list[Holder] = []
    while len(holders) < n:
        r, th = rng.uniform(0.13, 0.23), rng.uniform(-1.3, 1.3)
        x, y = r * math.cos(th), r * math.sin(th)
        if all(math.hypot(x - h.x, y - h.y) > 0.07 for h in holders):
            edge = 0.0 if len(holders) == n - 1 else 0.025
            holders.append(Holder(f"holder_{len(holders)}", x, y, th + rng.uniform(-0.3, 0.3),
                                  cube_edge=edge))
    return tuple(holders)


def approach_q(holder: Holder, world: CollisionWorld, above: float):
    tip = np.array([holder.x, holder.y, holder.height + 0.025 + above])
    sol = solve_closed_form(tip, PITCH, tool=world.tool)
    return (tip, sol.q) if bool(sol.ok) else (tip, None)


def _moves(holders, world: CollisionWorld):
    """(start q, goal tip, goal q) for every ordered pair of holders and approach height
    whose ends are reachable and clear."""
    for above in APPROACHES:
        poses = [approach_q(h, world, above) for h in holders]
        for a, (_, qa) in enumerate(poses):
            for b, (tip_b, qb) in enumerate(poses):
                if a == b or qa is None or qb is None:
                    continue
                if world.in_collision(qa).colliding or world.in_collision(qb).colliding:
                    continue
                yield qa, tip_b, qb


def _ompl_plan(world: CollisionWorld, qa, qb, time_limit: float):
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_NONE)
    space = ob.RealVectorStateSpace(4)
    bounds = ob.RealVectorBounds(4)
    for i, (lo, hi) in enumerate(zip(world.model.lower, world.model.upper)):
        bounds.setLow(i, float(lo))
        bounds.setHigh(i, float(hi))
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    ss.setStateValidityChecker(lambda s: not world.in_collision([s[0], s[1], s[2], s[3]]).colliding)
    start, goal = space.allocState(), space.allocState()
    for i in range(4):
        start[i], goal[i] = float(qa[i]), float(qb[i])
    ss.setStartAndGoalStates(start, goal)
    ss.setPlanner(og.RRTConnect(ss.getSpaceInformation()))
    t0 = time.perf_counter()
    solved = ss.solve(time_limit)
    if not solved or not ss.haveExactSolutionPath():
        return None, time.perf_counter() - t0
    ss.simplifySolution()
    path = ss.getSolutionPath()
    q = np.array([[path.getState(k)[i] for i in range(4)] for k in range(path.getStateCount())])
    return q, time.perf_counter() - t0


def _summary(rows: list[dict]) -> dict:
    ok = [r for r in rows if r["ok"]]
    times = np.array([r["time"] for r in rows]) * 1e3
    out = {"success": len(ok) / max(len(rows), 1), "n": len(rows),
           "median_ms": float(np.median(times)), "p95_ms": float(np.percentile(times, 95))}
    for key in ("joint_length", "tip_length", "min_clearance"):
        vals = np.array([r[key] for r in ok]) if ok else np.array([np.nan])
        out[key] = float(np.median(vals))
    out["worst_clearance"] = float(min((r["min_clearance"] for r in ok), default=np.nan))
    return out


def run(n_layouts: int = 50, seed: int = 0, ompl_time: float = 2.0, echo=print) -> dict:
    rng = np.random.default_rng(seed)
    layouts = [REPORT_HOLDERS] + [random_layout(rng) for _ in range(n_layouts)]
    try:
        import ompl  # noqa: F401

        have_ompl = True
    except ImportError:
        have_ompl = False
        echo("ompl is not installed (pip install -e '.[bench]'): running bob_opt's planner only")
    old_name = "bob_opt, FCL + Python A*"
    rows: dict[str, list[dict]] = {"bob_opt": [], old_name: [], "ompl RRTConnect": []}
    for holders in layouts:
        scene = pick_and_place_scene(holders)
        world = CollisionWorld(obstacles=scene)
        planners = {"bob_opt": Planner(world),
                    old_name: Planner(CollisionWorld(obstacles=scene, spheres=False),
                                      PlannerConfig(compiled_search=False))}
        for qa, tip_b, qb in _moves(holders, world):
            for name, planner in planners.items():
                t0 = time.perf_counter()
                try:
                    res = planner.plan(qa, tip_b, PITCH)
                    dt = time.perf_counter() - t0
                    check = check_path(world, res.q)
                    # the margin the planner keeps: 3 mm, or the ends' own clearance if less
                    ends = min(world.clearance(qa).distance, world.clearance(res.q[-1]).distance)
                    row = {"ok": check.ok, "time": dt, "joint_length": res.joint_length,
                           "tip_length": res.tip_length, "min_clearance": check.min_clearance,
                           "grid": res.used_grid,
                           "keeps_margin": check.min_clearance >= min(0.003, ends) - 1e-9}
                except BobError:
                    row = {"ok": False, "time": time.perf_counter() - t0}
                rows[name].append(row)
            if have_ompl:
                q, dt = _ompl_plan(world, qa, qb, ompl_time)
                row = {"ok": False, "time": dt}
                if q is not None:
                    check = check_path(world, q)
                    joint, tip = path_lengths(world, q)
                    row = {"ok": check.ok, "time": dt, "joint_length": joint,
                           "tip_length": tip, "min_clearance": check.min_clearance}
                rows["ompl RRTConnect"].append(row)
    figures = {name: _summary(r) for name, r in rows.items() if r}
    echo(f"{len(layouts)} scenes (the BOB report's Task-2 layout + {n_layouts} random), "
         f"{len(rows['bob_opt'])} moves between holder approach poses")
    echo(f"{'planner':26s} {'success':>8s} {'median ms':>10s} {'p95 ms':>8s} {'joint rad':>10s} "
         f"{'tip m':>7s} {'min clear mm':>13s} {'worst mm':>9s}")
    for name, f in figures.items():
        echo(f"{name:26s} {f['success']:8.1%} {f['median_ms']:10.2f} {f['p95_ms']:8.2f} "
             f"{f['joint_length']:10.3f} {f['tip_length']:7.3f} {f['min_clearance'] * 1e3:13.1f} "
             f"{f['worst_clearance'] * 1e3:9.1f}")
    new, old = figures["bob_opt"], figures[old_name]
    grid = [r for r in rows["bob_opt"] if r.get("grid")]
    echo(f"bob_opt against its earlier path: median {old['median_ms'] / new['median_ms']:.1f}x, "
         f"p95 {old['p95_ms'] / new['p95_ms']:.1f}x faster; {len(grid)} of "
         f"{len(rows['bob_opt'])} moves needed the grid search")
    kept = sum(bool(r.get("keeps_margin")) for r in rows["bob_opt"])
    echo(f"bob_opt keeps min(3 mm, the ends' own clearance) on {kept} of "
         f"{len(rows['bob_opt'])} moves")
    echo("(wall-clock, this run; lengths and clearance: medians over successful moves; a path "
         "counts as a success only if it passes the 1 mm swept check)")
    return figures
