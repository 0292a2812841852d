"""``bob bench plan``: this planner against OMPL, on two scene generators, in the same run.

Planners:

* ``bob_opt``: the planner as ``bob run`` uses it (grid A*, shortcuts on the swept check,
  the joint-space RRTConnect fallback).
* ``bob_opt, joint shortcuts``: the same, then :data:`JOINT_SHORTCUTS` random joint-space
  shortcuts on its path (``PlannerConfig.joint_shortcuts``), each kept where the motion
  checker certifies it: shorter motions, the tip off its task-space path between vias.
* ``bob_opt, FCL + Python A*`` (the report generator only): the same planner on its
  earlier path -- FCL with bounding boxes, the pure-Python search.
* ``OMPL RRTConnect, as usually set up``: ``CollisionWorld.in_collision`` as the state
  validity checker at OMPL's default discrete motion resolution, and
  ``simplifySolution()`` unbounded -- what a user writes from OMPL's tutorials.
* ``OMPL <planner>, fair``: RRTConnect, BIT* and PRM* given the same checks as bob_opt's
  fallback: the compiled :class:`~bob_opt.collision.motion.MotionChecker` as both the
  state validity checker and the motion validator (the same threshold,
  :func:`~bob_opt.planning.planner.rrt_margin`: the 3 mm margin, relaxed to the ends'
  clearance), the same budget, a bounded
  simplification (``reduceVertices`` then ``partialShortcutPath``), and stopped at the
  first exact solution.

Every OMPL planner gets :data:`BUDGET` seconds of wall time per move; bob_opt has no time
limit (its budgets are cells and samples). Every returned path, from any planner, is
judged by one check the planners do not use: the 1 mm swept check on a world *without*
sphere covers (FCL with bounding boxes only). A move counts as a success only if it
passes. Each successful path is also timed the same way (:func:`motion_duration`): how
long the arm takes along it, which a planning time of milliseconds is beside.

Generators (every seed is printed):

* ``report``: the BOB report's Task-2 layout and random three-holder layouts in front of
  the arm, moves from above one holder to above another at a 70 deg pitch, 5 cm and
  12 mm over the cube tops.
* ``hard``: five holders of random heights all round the front half of the base (some
  close to it), one or two thin walls (1-3 mm) standing between them, moves low over
  the cube tops (3-25 mm) at random pitches (20-90 deg).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Callable, Iterator

import numpy as np

from bob_opt.collision import geometry
from bob_opt.collision.bodies import Obstacle
from bob_opt.collision.motion import MotionChecker
from bob_opt.collision.swept import check_path
from bob_opt.collision.world import CollisionWorld
from bob_opt.errors import BobError
from bob_opt.ik.closed_form import solve_closed_form
from bob_opt.model.arm_model import default_model
from bob_opt.planning.planner import (Planner, PlannerConfig, dense_edges, path_lengths,
                                     rrt_margin)
from bob_opt.scene.library import REPORT_HOLDERS, Holder, pick_and_place_scene, pose
from bob_opt.timing import time_path
from bob_opt.timing.limits import JointLimits

#: The judge's contact distance [m]: the swept check's resolution.
RESOLUTION = 1e-3
APPROACHES = (0.05, 0.012)  # [m] tip above the cube top: high transfers and low ones
PITCH = math.radians(70.0)
#: [rad] The longest step between the vias a path is timed through (:func:`motion_duration`).
MOTION_STEP = 0.02
#: Wall time [s] each OMPL planner gets per move.
BUDGET = 1.0
OLD = "bob_opt, FCL + Python A*"
SHORTCUT = "bob_opt, joint shortcuts"
#: Random joint-space shortcuts the ``bob_opt, joint shortcuts`` row tries per move.
JOINT_SHORTCUTS = 60
TYPICAL = "OMPL RRTConnect, as usually set up"
FAIR = ("RRTConnect", "BIT*", "PRM*")


@dataclass(frozen=True)
class Move:
    """One planning problem: from ``qa`` to the tip at ``tip`` with ``pitch`` (whose IK
    solution is ``qb``), in ``scene``."""

    scene: int
    qa: np.ndarray
    tip: np.ndarray
    pitch: float
    qb: np.ndarray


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


def hard_layout(rng: np.random.Generator) -> tuple[tuple[Holder, ...], list[Obstacle]]:
    """Five holders of random heights round the front half of the base, and one or two
    thin walls between them: the ``hard`` generator's scene."""
    holders: list[Holder] = []
    while len(holders) < 5:
        r, th = rng.uniform(0.10, 0.25), rng.uniform(-1.7, 1.7)
        x, y = r * math.cos(th), r * math.sin(th)
        if all(math.hypot(x - h.x, y - h.y) > 0.065 for h in holders):
            edge = 0.0 if len(holders) == 4 else 0.025
            holders.append(Holder(f"holder_{len(holders)}", x, y, th + rng.uniform(-0.4, 0.4),
                                  height=float(rng.uniform(0.005, 0.04)), cube_edge=edge))
    walls: list[Obstacle] = []
    tries = 0
    while len(walls) < int(rng.integers(1, 3)) and tries < 200:
        tries += 1
        r, th = rng.uniform(0.12, 0.24), rng.uniform(-1.5, 1.5)
        x, y = r * math.cos(th), r * math.sin(th)
        length, thick, height = rng.uniform(0.05, 0.10), rng.uniform(0.001, 0.003), rng.uniform(0.05, 0.12)
        yaw = th + rng.uniform(-0.5, 0.5)  # roughly radial: between holders, not round them
        if any(math.hypot(x - h.x, y - h.y) < 0.03 + length / 2 for h in holders):
            continue
        walls.append(Obstacle(f"wall_{len(walls)}", geometry.box([length, thick, height]),
                              pose(x, y, height / 2, yaw)))
    return tuple(holders), walls


def _ik(tip: np.ndarray, pitch: float, world: CollisionWorld) -> np.ndarray | None:
    sol = solve_closed_form(tip, pitch, tool=world.tool)
    return np.asarray(sol.q) if bool(sol.ok) else None


def _moves(holders, world: CollisionWorld, scene: int, rng: np.random.Generator | None
           ) -> Iterator[Move]:
    """Every ordered pair of holders, at each approach (fixed pitch), or with ``rng`` at a
    random low approach and pitch per holder; ends that are unreachable or closer than
    the judge's contact distance (:data:`RESOLUTION`) to anything are left out."""
    rounds = APPROACHES if rng is None else (None,)
    for above in rounds:
        poses = []
        for h in holders:
            a = above if above is not None else float(rng.uniform(0.003, 0.025))  # type: ignore[union-attr]
            pitch = PITCH if rng is None else float(rng.uniform(math.radians(20), math.radians(90)))
            tip = np.array([h.x, h.y, h.height + h.cube_edge + a])
            q = _ik(tip, pitch, world)
            # an end closer than the judge's contact distance could never pass it
            clear = q is not None and world.clearance(q, RESOLUTION).distance >= RESOLUTION
            poses.append((tip, pitch, q) if q is not None and clear else None)
        for a, pa in enumerate(poses):
            for b, pb in enumerate(poses):
                if a != b and pa is not None and pb is not None:
                    yield Move(scene, pa[2], pb[0], pb[1], pb[2])


def problems(generator: str, n_layouts: int, seed: int
             ) -> tuple[list[list[Obstacle]], list[Move]]:
    """The scenes and moves of a generator, from ``seed``."""
    rng = np.random.default_rng(seed)
    scenes: list[list[Obstacle]] = []
    moves: list[Move] = []
    layouts: list[tuple[tuple[Holder, ...], list[Obstacle]]]
    if generator == "report":
        layouts = [(REPORT_HOLDERS, [])] + [(random_layout(rng), []) for _ in range(n_layouts)]
    else:
        layouts = [hard_layout(rng) for _ in range(n_layouts)]
    for k, (holders, walls) in enumerate(layouts):
        scene = pick_and_place_scene(holders) + walls
        scenes.append(scene)
        moves += _moves(holders, CollisionWorld(default_model(), obstacles=scene), k,
                        None if generator == "report" else rng)
    return scenes, moves


def _ompl_plan(world: CollisionWorld, qa, qb, planner: str, fair: bool,
               budget: float) -> tuple[np.ndarray | None, float]:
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
    si = ss.getSpaceInformation()
    keep: list[Any] = []  # the validator must outlive the planner

    def q_of(s) -> np.ndarray:
        return np.array([s[0], s[1], s[2], s[3]])

    if fair:
        checker = MotionChecker(world, margin=rrt_margin(world, qa, qb, PlannerConfig()))
        ss.setStateValidityChecker(lambda s: checker.free(q_of(s)))

        class Validator(ob.MotionValidator):
            def checkMotion(self, s1, s2, *rest) -> bool:  # noqa: N802 (OMPL's name)
                return checker.motion_free(q_of(s1), q_of(s2))

        keep.append(Validator(si))
        si.setMotionValidator(keep[-1])
    else:
        ss.setStateValidityChecker(lambda s: not world.in_collision(q_of(s)).colliding)
    start, goal = space.allocState(), space.allocState()
    for i in range(4):
        start[i], goal[i] = float(qa[i]), float(qb[i])
    ss.setStartAndGoalStates(start, goal)
    if planner != "RRTConnect":
        # the asymptotically optimal planners stop at their first solution too: an
        # objective that any path satisfies
        objective = ob.PathLengthOptimizationObjective(si)
        objective.setCostThreshold(ob.Cost(math.inf))
        ss.setOptimizationObjective(objective)
    ss.setPlanner({"RRTConnect": og.RRTConnect, "BIT*": og.BITstar, "PRM*": og.PRMstar}[planner](si))
    t0 = time.perf_counter()
    ptc = ob.plannerOrTerminationCondition(
        ob.timedPlannerTerminationCondition(budget),
        ob.exactSolnPlannerTerminationCondition(ss.getProblemDefinition()))
    solved = ss.solve(ptc)
    if not solved or not ss.haveExactSolutionPath():
        return None, time.perf_counter() - t0
    if fair:
        path = ss.getSolutionPath()
        simplifier = og.PathSimplifier(si)
        simplifier.reduceVertices(path)
        simplifier.partialShortcutPath(path)
    else:
        ss.simplifySolution()
        path = ss.getSolutionPath()
    q = np.array([q_of(path.getState(k)) for k in range(path.getStateCount())])
    return q, time.perf_counter() - t0


def _summary(rows: list[dict]) -> dict:
    ok = [r for r in rows if r["ok"]]
    times = np.array([r["time"] for r in rows]) * 1e3
    out = {"success": len(ok) / max(len(rows), 1), "n": len(rows),
           "median_ms": float(np.median(times)) if len(times) else math.nan,
           "p95_ms": float(np.percentile(times, 95)) if len(times) else math.nan}
    for key in ("joint_length", "tip_length", "min_clearance", "motion"):
        vals = np.array([r[key] for r in ok]) if ok else np.array([np.nan])
        out[key] = float(np.median(vals))
    out["worst_clearance"] = float(min((r["min_clearance"] for r in ok), default=np.nan))
    return out


def motion_duration(q: np.ndarray, limits: JointLimits, step: float = MOTION_STEP) -> float:
    """How long [s] the arm takes along the joint polyline ``q`` (m, 4): TOPP-RA under
    ``limits`` through vias at most ``step`` [rad] apart on it (every planner's path
    alike, so the spline keeps to the segments that were checked)."""
    vias = np.vstack([q[:1]] + [edge[1:] for edge in dense_edges(q, step)])
    return float(time_path(vias, "toppra", limits).duration)


def _judged(judge: CollisionWorld, world: CollisionWorld, q: np.ndarray | None, dt: float,
            **extra) -> dict:
    """A planner's row: the FCL-only swept check of its path decides success."""
    if q is None:
        return {"ok": False, "time": dt}
    check = check_path(judge, q)
    joint, tip = path_lengths(world, q)
    motion = motion_duration(q, JointLimits.from_model(world.model)) if check.ok else math.nan
    return {"ok": check.ok, "time": dt, "joint_length": joint, "tip_length": tip,
            "min_clearance": check.min_clearance, "motion": motion, **extra}


def run_generator(generator: str, n_layouts: int, seed: int, ompl: bool,
                  budget: float = BUDGET, echo: Callable[[str], None] = print) -> dict:
    """Every planner on every move of one generator; prints the table, returns figures."""
    scenes, moves = problems(generator, n_layouts, seed)
    names = ["bob_opt", SHORTCUT] + ([OLD] if generator == "report" else [])
    if ompl:
        names += [TYPICAL] + [f"OMPL {p}, fair" for p in FAIR]
    rows: dict[str, list[dict]] = {name: [] for name in names}
    for k, scene in enumerate(scenes):
        world = CollisionWorld(default_model(), obstacles=scene)
        judge = CollisionWorld(default_model(), obstacles=scene, spheres=False)
        planners = {"bob_opt": Planner(world),
                    SHORTCUT: Planner(world, PlannerConfig(joint_shortcuts=JOINT_SHORTCUTS))}
        if OLD in rows:
            planners[OLD] = Planner(judge, PlannerConfig(compiled_search=False, fallback=False))
        for move in (m for m in moves if m.scene == k):
            for name, planner in planners.items():
                t0 = time.perf_counter()
                try:
                    res = planner.plan(move.qa, move.tip, move.pitch)
                    dt = time.perf_counter() - t0
                    rows[name].append(_judged(judge, world, res.q, dt, grid=res.used_grid,
                                              rrt=res.used_rrt))
                except BobError:
                    rows[name].append({"ok": False, "time": time.perf_counter() - t0})
            if ompl:
                q, dt = _ompl_plan(world, move.qa, move.qb, "RRTConnect", False, budget)
                rows[TYPICAL].append(_judged(judge, world, q, dt))
                for p in FAIR:
                    q, dt = _ompl_plan(world, move.qa, move.qb, p, True, budget)
                    rows[f"OMPL {p}, fair"].append(_judged(judge, world, q, dt))
    figures = {name: _summary(r) for name, r in rows.items()}
    what = ("the BOB report's Task-2 layout + random three-holder layouts" if generator == "report"
            else "five holders of random heights, thin walls, low approaches, random pitches")
    echo(f"generator {generator} (seed {seed}): {len(scenes)} scenes ({what}), {len(moves)} moves")
    echo(f"  {'planner':36s} {'success':>8s} {'median ms':>10s} {'p95 ms':>8s} {'joint rad':>10s} "
         f"{'tip m':>7s} {'motion s':>9s} {'min clear mm':>13s} {'worst mm':>9s}")
    for name, f in figures.items():
        echo(f"  {name:36s} {f['success']:8.1%} {f['median_ms']:10.2f} {f['p95_ms']:8.2f} "
             f"{f['joint_length']:10.3f} {f['tip_length']:7.3f} {f['motion']:9.3f} "
             f"{f['min_clearance'] * 1e3:13.1f} "
             f"{f['worst_clearance'] * 1e3:9.1f}")
    ours = figures["bob_opt"]
    grid = sum(bool(r.get("grid")) for r in rows["bob_opt"])
    rrt = sum(bool(r.get("rrt")) for r in rows["bob_opt"])
    echo(f"  bob_opt: {grid} of {len(moves)} moves needed the grid search, {rrt} the "
         f"joint-space fallback")
    if OLD in figures:
        old = figures[OLD]
        echo(f"  bob_opt against its earlier path: median {old['median_ms'] / ours['median_ms']:.1f}x, "
             f"p95 {old['p95_ms'] / ours['p95_ms']:.1f}x faster")
    fair = figures.get("OMPL RRTConnect, fair")
    if fair is not None:
        lead = ours["success"] >= fair["success"]
        echo(f"  against fair OMPL RRTConnect: success {ours['success']:.1%} vs {fair['success']:.1%}"
             f" ({'at least as high' if lead else 'LOWER'}); median time "
             f"{ours['median_ms'] / fair['median_ms']:.2f}x, p95 {ours['p95_ms'] / fair['p95_ms']:.2f}x"
             f" of OMPL's")
        for name in ("bob_opt", SHORTCUT):
            both = [(a["motion"], b["motion"]) for a, b in zip(rows[name], rows["OMPL RRTConnect, fair"])
                    if a["ok"] and b["ok"]]
            ratio = np.array([a / b for a, b in both])
            if len(ratio):
                echo(f"  motion time (TOPP-RA) on the {len(ratio)} moves both solve, {name} / "
                     f"fair OMPL RRTConnect: median {np.median(ratio):.3f}, shorter on "
                     f"{(ratio < 1).mean():.0%} of them")
    return {"figures": figures, "moves": len(moves), "scenes": len(scenes)}


def scaling_scenes(seed: int, counts: tuple[int, ...]) -> list[list[Obstacle]]:
    """Nested scenes: the table and the first ``n`` of ``max(counts)`` seeded boxes
    (1.5-3 cm, anywhere round the arm up to 40 cm out and 35 cm up), for each ``n``."""
    rng = np.random.default_rng(seed)
    boxes = []
    for k in range(max(counts)):
        r, th, z = rng.uniform(0.08, 0.40), rng.uniform(-math.pi, math.pi), rng.uniform(0.0, 0.35)
        edge = float(rng.uniform(0.015, 0.03))
        boxes.append(Obstacle(f"box_{k}", geometry.box([edge, edge, edge]),
                              pose(r * math.cos(th), r * math.sin(th), z + edge / 2,
                                   float(rng.uniform(-math.pi, math.pi)))))
    table = pick_and_place_scene(())
    return [table + boxes[:n] for n in counts]


def scaling_moves(scene: list[Obstacle], n: int, seed: int) -> list[Move]:
    """``n`` moves between random tips (random pitches) whose ends are clear of
    ``scene`` (the largest of the nested scenes, so they are clear in all)."""
    rng = np.random.default_rng(seed + 1)
    world = CollisionWorld(default_model(), obstacles=scene)
    ends: list[tuple[np.ndarray, float, np.ndarray]] = []
    while len(ends) < 2 * n:
        r, th = rng.uniform(0.12, 0.28), rng.uniform(-1.5, 1.5)
        tip = np.array([r * math.cos(th), r * math.sin(th), rng.uniform(0.03, 0.2)])
        pitch = float(rng.uniform(0.0, math.radians(80)))
        q = _ik(tip, pitch, world)
        if q is not None and world.clearance(q, RESOLUTION).distance >= RESOLUTION:
            ends.append((tip, pitch, q))
    return [Move(0, a[2], b[0], b[1], b[2]) for a, b in zip(ends[::2], ends[1::2])]


def run_scaling(seed: int = 0, counts: tuple[int, ...] = (2, 8, 32, 128), n_moves: int = 30,
                budget: float = BUDGET, echo: Callable[[str], None] = print) -> dict:
    """The same moves in nested scenes of more and more boxes: bob_opt and fair OMPL
    RRTConnect, their medians and how they grow."""
    try:
        import ompl  # noqa: F401

        have_ompl = True
    except ImportError:
        have_ompl = False
    scenes = scaling_scenes(seed, counts)
    moves = scaling_moves(scenes[-1], n_moves, seed)
    names = ["bob_opt"] + (["OMPL RRTConnect, fair"] if have_ompl else [])
    out: dict[str, dict[int, dict]] = {name: {} for name in names}
    for n, scene in zip(counts, scenes):
        world = CollisionWorld(default_model(), obstacles=scene)
        judge = CollisionWorld(default_model(), obstacles=scene, spheres=False)
        planner = Planner(world)
        rows: dict[str, list[dict]] = {name: [] for name in names}
        for move in moves:
            t0 = time.perf_counter()
            try:
                res = planner.plan(move.qa, move.tip, move.pitch)
                rows["bob_opt"].append(_judged(judge, world, res.q, time.perf_counter() - t0))
            except BobError:
                rows["bob_opt"].append({"ok": False, "time": time.perf_counter() - t0})
            if have_ompl:
                q, dt = _ompl_plan(world, move.qa, move.qb, "RRTConnect", True, budget)
                rows["OMPL RRTConnect, fair"].append(_judged(judge, world, q, dt))
        for name in names:
            out[name][n] = _summary(rows[name])
    echo(f"scaling (seed {seed}): the same {len(moves)} moves (random tips and pitches, ends "
         f"clear of every scene) in nested scenes of the table and {', '.join(map(str, counts))} "
         f"boxes")
    head = "".join(f" {name + ' success / median / p95 ms':>44s}" for name in names)
    echo(f"  {'boxes':>5s}{head}")
    for n in counts:
        cells = "".join(f" {out[name][n]['success']:>20.1%} {out[name][n]['median_ms']:>10.2f} "
                        f"{out[name][n]['p95_ms']:>10.2f}" for name in names)
        echo(f"  {n:>5d}{cells}")
    for name in names:
        a, b = out[name][counts[0]], out[name][counts[-1]]
        echo(f"  {name}: median grows {b['median_ms'] / a['median_ms']:.2f}x, p95 "
             f"{b['p95_ms'] / a['p95_ms']:.2f}x from {counts[0]} to {counts[-1]} boxes")
    return out


def run(n_layouts: int = 50, seed: int = 0, generators: tuple[str, ...] = ("report", "hard"),
        budget: float = BUDGET, echo: Callable[[str], None] = print) -> dict:
    try:
        import ompl  # noqa: F401

        have_ompl = True
    except ImportError:
        have_ompl = False
        echo("ompl is not installed (pip install -e '.[bench]'): running bob_opt's planner only")
    out = {g: run_generator(g, n_layouts, seed, have_ompl, budget, echo) for g in generators}
    echo(f"(wall-clock, this run; OMPL gets {budget:g} s per move; lengths, motion time and "
         "clearance: medians over successful moves; motion time: TOPP-RA under the arm's limits "
         f"through vias at most {MOTION_STEP:g} rad apart on the path; a path counts as a success "
         "only if it passes the 1 mm swept check of a world without sphere covers, FCL alone)")
    return out
