"""``bob bench collision``: query costs on the pick-and-place scene, the sphere-bounded
world against FCL with bounding boxes alone (the earlier path), in the same run.

Figures are wall-clock medians of this run; the same configurations go to both worlds
and their answers are compared (they must agree exactly).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from bob_opt.collision.swept import check_path
from bob_opt.collision.world import CollisionWorld
from bob_opt.ik.closed_form import inverse_kinematics, solve_closed_form
from bob_opt.model.arm_model import default_model
from bob_opt.scene.library import REPORT_HOLDERS, pick_and_place_scene


def reachable_configs(world: CollisionWorld, n: int, seed: int) -> np.ndarray:
    """Configurations over the scene's workspace: tips above the table near the holders."""
    rng = np.random.default_rng(seed)
    out: list[np.ndarray] = []
    while sum(len(o) for o in out) < n:
        p = np.column_stack([rng.uniform(0.08, 0.30, n), rng.uniform(-0.2, 0.2, n),
                             rng.uniform(0.01, 0.20, n)])
        sol = solve_closed_form(p, rng.uniform(0.0, np.pi / 2, n), tool=world.tool)
        out.append(sol.q[sol.ok])
    return np.concatenate(out)[:n]


def _median_us(f, items) -> float:
    times = np.empty(len(items))
    for k, item in enumerate(items):
        t0 = time.perf_counter()
        f(item)
        times[k] = time.perf_counter() - t0
    return float(np.median(times) * 1e6)


def _per_config_us(f, qs, repeats: int = 3) -> float:
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        f(qs)
        best = min(best, time.perf_counter() - t0)
    return best / len(qs) * 1e6


def _figures(world: CollisionWorld, qs: np.ndarray, path: np.ndarray) -> dict[str, Any]:
    world.in_collision(qs[0])
    world.collision_free_batch(qs[:2])
    check_path(world, path[:2])
    out: dict[str, Any] = {
        "in_collision_median_us": _median_us(world.in_collision, qs),
        "in_collision_batch_us": _per_config_us(world.in_collision_batch, qs),
        "free_batch_us": _per_config_us(world.collision_free_batch, qs),
        "clearance_median_us": _median_us(world.clearance, qs[: len(qs) // 4]),
    }
    t0 = time.perf_counter()
    res = check_path(world, path)
    out["swept_ms"] = (time.perf_counter() - t0) * 1e3
    out["swept"] = res
    return out


def run(n: int = 2000, seed: int = 0, echo=print) -> dict:
    scene = pick_and_place_scene()
    new = CollisionWorld(default_model(), "standard", obstacles=scene)
    old = CollisionWorld(default_model(), "standard", obstacles=scene, spheres=False)
    qs = reachable_configs(new, n, seed)
    answers = [r.pairs for r in new.in_collision_batch(qs)]
    if answers != [r.pairs for r in old.in_collision_batch(qs)]:  # pragma: no cover
        raise AssertionError("the sphere-bounded world and FCL disagree")
    colliding = sum(bool(a) for a in answers)
    # Swept: a sweep over the holders at pick height.
    h = REPORT_HOLDERS
    targets = np.array([[h[0].x, h[0].y, 0.11], [h[1].x, h[1].y, 0.11], [h[2].x, h[2].y, 0.11]])
    path = inverse_kinematics(targets, 1.2)
    path = np.vstack([path, path[::-1]])
    assert new.bounds is not None  # a world with spheres
    figures: dict[str, Any] = {"new": _figures(new, qs, path), "old": _figures(old, qs, path),
                               "colliding_fraction": colliding / n, "spheres": new.bounds.n_spheres}
    echo(f"scene: table + {len(REPORT_HOLDERS)} holders + cubes, standard gripper; {n} "
         f"configurations over the holders ({colliding / n:.0%} colliding); both worlds "
         f"give the same answer for every one")
    echo(f"sphere covers: {new.bounds.n_spheres} spheres over {len(new.robot_names)} bodies "
         f"(slack <= 3 mm)")
    echo(f"{'query':34s} {'spheres + FCL':>14s} {'FCL + boxes':>12s} {'ratio':>6s}")
    rows = (("in_collision, one configuration [us]", "in_collision_median_us"),
            ("in_collision_batch per config [us]", "in_collision_batch_us"),
            ("collision_free_batch per config [us]", "free_batch_us"),
            ("clearance, one configuration [us]", "clearance_median_us"),
            ("swept check over the holders [ms]", "swept_ms"))
    for label, key in rows:
        a, b = figures["new"][key], figures["old"][key]
        echo(f"{label:34s} {a:14.1f} {b:12.1f} {b / a:5.1f}x")
    for name in ("new", "old"):
        res = figures[name]["swept"]
        echo(f"swept ({'spheres' if name == 'new' else 'FCL only'}): "
             f"{'clear' if res.ok else 'contact ' + str(res.contact_pair)}, min clearance "
             f"{res.min_clearance * 1e3:.1f} mm, {res.checks} FCL queries, "
             f"{res.bounded} sphere bounds")
    figures["motion"] = motion = _motion_figures(new, qs, seed)
    echo(f"compiled motion checker (collision.motion): free(q) {motion['free_us']:.1f} us "
         f"median (FCL's answer on all {n}); motion_free of a segment (+-0.1 rad per joint, "
         f"{motion['segments']} from free configurations) {motion['segment_us']:.1f} us median, "
         f"{motion['segment_p95_us']:.0f} us p95, against check_path's "
         f"{motion['check_path_us']:.0f} us median ({motion['check_path_us'] / motion['segment_us']:.0f}x); "
         f"{motion['agree']} of {motion['segments']} verdicts the same as check_path's")
    echo("(wall-clock medians of this run; collision_free_batch stops at the first "
         "colliding pair, in_collision_batch names every pair)")
    return figures


def _motion_figures(world: CollisionWorld, qs: np.ndarray, seed: int, n: int = 300,
                    scale: float = 0.1) -> dict[str, Any]:
    """The compiled checker's costs: single configurations, and short segments (a
    sampling planner's motions) against the swept check of the same segments."""
    from bob_opt.collision.motion import MotionChecker

    checker = MotionChecker(world)
    free = np.array([checker.free(q) for q in qs])  # (also compiles)
    if not np.array_equal(free, world.collision_free_batch(qs)):  # pragma: no cover
        raise AssertionError("the motion checker and FCL disagree")
    rng = np.random.default_rng(seed + 1)
    starts = qs[free][rng.integers(int(free.sum()), size=n)]
    ends = np.clip(starts + rng.uniform(-scale, scale, starts.shape), world.model.lower,
                   world.model.upper)
    pairs = list(zip(starts, ends))
    checker.motion_free(*pairs[0])
    verdicts = [checker.motion_free(a, b) for a, b in pairs]
    agree = sum(v == check_path(world, np.array(p)).ok for v, p in zip(verdicts, pairs))
    seg = np.empty(n)
    for k, (a, b) in enumerate(pairs):
        t0 = time.perf_counter()
        checker.motion_free(a, b)
        seg[k] = time.perf_counter() - t0
    return {"free_us": _median_us(checker.free, qs), "segment_us": float(np.median(seg) * 1e6),
            "segment_p95_us": float(np.percentile(seg, 95) * 1e6), "segments": n,
            "check_path_us": _median_us(lambda p: check_path(world, np.array(p)), pairs),
            "agree": agree}
