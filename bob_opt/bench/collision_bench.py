"""``bob bench collision``: in_collision / clearance cost and swept-check throughput on
the pick-and-place scene."""

from __future__ import annotations

import time

import numpy as np

from bob_opt.collision.swept import check_path
from bob_opt.collision.world import CollisionWorld
from bob_opt.ik.closed_form import inverse_kinematics, solve_closed_form
from bob_opt.scene.library import REPORT_HOLDERS, pick_and_place_scene


def _reachable_configs(world: CollisionWorld, n: int, seed: int) -> np.ndarray:
    """Configurations over the scene's workspace: tips above the table near the holders."""
    rng = np.random.default_rng(seed)
    out = []
    while sum(len(o) for o in out) < n:
        p = np.column_stack([rng.uniform(0.08, 0.30, n), rng.uniform(-0.2, 0.2, n),
                             rng.uniform(0.01, 0.20, n)])
        sol = solve_closed_form(p, rng.uniform(0.0, np.pi / 2, n), tool=world.tool)
        out.append(sol.q[sol.ok])
    return np.concatenate(out)[:n]


def run(n: int = 2000, seed: int = 0, echo=print) -> dict:
    world = CollisionWorld(tool="standard", obstacles=pick_and_place_scene())
    qs = _reachable_configs(world, n, seed)
    world.in_collision(qs[0])
    t_coll = np.empty(n)
    colliding = 0
    for k, q in enumerate(qs):
        t0 = time.perf_counter()
        colliding += world.in_collision(q).colliding
        t_coll[k] = time.perf_counter() - t0
    t_clear = np.empty(n)
    for k, q in enumerate(qs):
        t0 = time.perf_counter()
        world.clearance(q)
        t_clear[k] = time.perf_counter() - t0
    t0 = time.perf_counter()
    world.in_collision_batch(qs)
    t_batch = (time.perf_counter() - t0) / n
    # Swept: a sweep over the holders at pick height.
    h = REPORT_HOLDERS
    targets = np.array([[h[0].x, h[0].y, 0.11], [h[1].x, h[1].y, 0.11], [h[2].x, h[2].y, 0.11]])
    path = inverse_kinematics(targets, 1.2)
    path = np.vstack([path, path[::-1]])
    t0 = time.perf_counter()
    res = check_path(world, path)
    t_swept = time.perf_counter() - t0
    figures = {
        "in_collision_median_us": float(np.median(t_coll) * 1e6),
        "in_collision_batch_us": t_batch * 1e6,
        "clearance_median_us": float(np.median(t_clear) * 1e6),
        "swept_configs_per_s": res.checks / t_swept,
        "colliding_fraction": colliding / n,
    }
    echo(f"scene: table + {len(REPORT_HOLDERS)} holders + cubes, standard gripper; "
         f"{n} configurations over the holders ({colliding / n:.0%} colliding)")
    echo(f"in_collision: median {figures['in_collision_median_us']:.1f} us, "
         f"p95 {np.percentile(t_coll, 95) * 1e6:.1f} us  (target <= 100 us); batched "
         f"{figures['in_collision_batch_us']:.1f} us per configuration")
    echo(f"clearance: median {figures['clearance_median_us']:.1f} us, "
         f"p95 {np.percentile(t_clear, 95) * 1e6:.1f} us")
    echo(f"swept check over the holders at 1 mm: {res.checks} clearance queries in "
         f"{t_swept * 1e3:.1f} ms = {figures['swept_configs_per_s']:,.0f} configurations/s, "
         f"{'clear' if res.ok else 'contact ' + str(res.contact_pair)}, min clearance "
         f"{res.min_clearance * 1e3:.1f} mm")
    return figures
