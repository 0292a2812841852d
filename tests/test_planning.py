"""Grid, A* and the refined planner."""

import math

import numpy as np
import pytest

from bob_opt import forward_kinematics, inverse_kinematics
from bob_opt.collision.swept import check_path
from bob_opt.collision.world import CollisionWorld, Obstacle
from bob_opt.collision import geometry
from bob_opt.errors import GoalInCollision, PlanningError, StartInCollision, UnreachableError
from bob_opt.kinematics.forward import tool_pitch
from bob_opt.model.arm_model import default_model
from bob_opt.planning import GridSpec, Planner, PlannerConfig, astar, build_grid
from bob_opt.planning.grid import object_bounds, obstacle_layer, tip_to_grid
from bob_opt.planning.rrt import RRTConfig
from bob_opt.scene.library import REPORT_HOLDERS, Holder, pick_and_place_scene, pose

MODEL = default_model()

WALL = Obstacle("wall", geometry.box_between([-0.02, -0.004, 0.0], [0.02, 0.004, 0.16]), pose(0.2, 0.0, 0.0))


def _grid(obstacles, pitches=(1.2,), model=None, spec=None):
    from bob_opt.model.arm_model import default_model

    model = model or default_model()
    return build_grid(spec or GridSpec.for_model(model), model, model.tool("standard"), list(obstacles),
                      list(pitches), inflation=0.02)


def test_default_grid_resolution_spans_a_holder_with_several_cells():
    spec = GridSpec.for_model(default_model())
    assert spec.dr == 0.005 and spec.dh == 0.005 and spec.dtheta == pytest.approx(math.radians(1))
    assert 0.035 / spec.dr >= 5


def test_holder_cells_are_occupied_around_its_angle():
    h = Holder("h", 0.2, 0.1, math.radians(26.6))
    obs = pick_and_place_scene([h], with_table=False)
    grid = _grid(obs)
    spec = grid.spec
    r, hh, th = tip_to_grid([0.2, 0.1, 0.02], 0.077)
    assert grid.occupied[spec.index_of(r, hh, th)]
    # theta bounds: the angles to the near corners around the object's own angle
    r_lo, r_hi, h_lo, h_hi, t_lo, t_hi = object_bounds(obs[0], 0.077)
    assert t_lo < math.atan2(0.1, 0.2) < t_hi
    assert r_lo < math.hypot(0.2, 0.1) < r_hi
    # a cell well beside it is free
    assert not grid.occupied[spec.index_of(r, 0.0, th + math.radians(40))]


def test_grid_is_built_with_slices_not_cell_loops():
    """A thousand obstacles still build quickly (no Python loop over the 1.6 M cells)."""
    import time

    obs = [Obstacle(f"b{k}", geometry.cube(0.01), pose(0.15 + 0.0001 * k, 0.0, 0.05)) for k in range(200)]
    t0 = time.perf_counter()
    _grid(obs)
    assert time.perf_counter() - t0 < 5.0


def test_astar_is_optimal_in_free_space():
    spec = GridSpec.for_model(default_model())
    grid = _grid([], spec=spec)
    grid.occupied[...] = False
    a, b = (10, 40, 100), (30, 20, 140)
    path = astar(grid, a, b)
    assert tuple(path.cells[0]) == a and tuple(path.cells[-1]) == b
    steps = np.abs(np.diff(path.cells, axis=0))
    assert steps.max() <= 1  # 26-connected moves
    # The optimum of 26-connected moves: as many 3-axis diagonal steps as the smallest
    # count, then 2-axis ones, then straight ones (Euclidean step costs).
    counts = np.abs(np.array(b) - np.array(a))
    order = np.argsort(counts)[::-1]
    c, sc = counts[order], spec.scale[order]
    optimum = (c[2] * np.linalg.norm(sc) + (c[1] - c[2]) * np.linalg.norm(sc[:2])
               + (c[0] - c[1]) * sc[0])
    assert path.cost == pytest.approx(optimum, rel=1e-12)
    assert path.cost >= np.linalg.norm(counts * spec.scale)  # the heuristic is a lower bound


@pytest.mark.parametrize("scale", [tuple(GridSpec.for_model(MODEL).scale), (0.002, 0.007, 0.004)])
def test_the_heuristic_is_the_empty_lattice_distance(scale):
    """The search's heuristic is the exact shortest 26-connected path length where
    nothing is in the way (Dijkstra over a small lattice), so it is admissible and
    tight; compiled and pure Python give the same bits."""
    import heapq
    import itertools

    from bob_opt.planning.astar import _h, _h_py

    n = 6
    offsets = [d for d in itertools.product((-1, 0, 1), repeat=3) if d != (0, 0, 0)]
    cost = {d: float(np.linalg.norm(np.array(d) * np.array(scale))) for d in offsets}
    dist, heap = {(0, 0, 0): 0.0}, [(0.0, (0, 0, 0))]
    while heap:
        d, c = heapq.heappop(heap)
        if d > dist[c]:
            continue
        for o in offsets:
            nb = (c[0] + o[0], c[1] + o[1], c[2] + o[2])
            if max(map(abs, nb)) <= n and d + cost[o] < dist.get(nb, math.inf):
                dist[nb] = d + cost[o]
                heapq.heappush(heap, (dist[nb], nb))
    for cell, d in dist.items():
        h = _h_py(*cell, *scale)
        assert h == pytest.approx(d, rel=1e-12, abs=1e-15)
        assert _h(*cell, *scale) == h
        assert h >= np.linalg.norm(np.array(cell) * np.array(scale)) - 1e-15  # >= Euclidean


def test_astar_goes_round_a_wall_and_reports_no_path():
    spec = GridSpec.for_model(default_model())
    grid = _grid([], spec=spec)
    grid.occupied[...] = False
    grid.occupied[20, :, :] = True
    grid.occupied[20, 5:10, 100] = False  # a hole
    path = astar(grid, (10, 7, 100), (30, 7, 100))
    assert (20, 7, 100) in {tuple(c) for c in path.cells} or any(c[0] == 20 for c in path.cells)
    grid.occupied[20, 5:10, 100] = True
    with pytest.raises(PlanningError, match="from the start to the goal"):
        astar(grid, (10, 7, 100), (30, 7, 100))


def test_snap_distance_reported():
    spec = GridSpec.for_model(default_model())
    grid = _grid([], spec=spec)
    grid.occupied[...] = False
    grid.occupied[10, 7, 100] = True
    path = astar(grid, (10, 7, 100), (20, 7, 100))
    assert path.start_snap == pytest.approx(min(spec.scale))


@pytest.fixture(scope="module")
def pick_planner():
    return Planner(CollisionWorld(MODEL, obstacles=pick_and_place_scene()))


def _above(h: Holder, dz: float):
    return np.array([h.x, h.y, h.height + h.cube_edge + dz])


@pytest.mark.parametrize("dz", [0.05, 0.012])
def test_plans_between_holders_collision_free(pick_planner, dz):
    a, b = REPORT_HOLDERS[0], REPORT_HOLDERS[1]
    qa = inverse_kinematics(_above(a, dz), 1.2)
    res = pick_planner.plan(qa, _above(b, dz), 1.2)
    np.testing.assert_allclose(res.q[0], qa)
    np.testing.assert_allclose(forward_kinematics(res.q[-1])[:3, 3], _above(b, dz), atol=1e-9)
    assert check_path(pick_planner.world, res.q).ok
    assert res.min_clearance > 0.001
    assert res.tip_length >= np.linalg.norm(_above(b, dz) - _above(a, dz)) - 1e-9
    assert set(res.stage_times) >= {"grid", "search", "refine", "total"}


def test_low_transfer_uses_the_grid_and_stays_clear():
    """With a wall between the holders the direct segment fails and A* is needed."""
    world = CollisionWorld(MODEL, obstacles=pick_and_place_scene() + [WALL])
    planner = Planner(world)
    a, b = REPORT_HOLDERS[0], REPORT_HOLDERS[1]
    qa = inverse_kinematics(_above(a, 0.02), 1.2)
    res = planner.plan(qa, _above(b, 0.02), 1.2)
    assert res.used_grid and res.expansions > 0
    assert check_path(world, res.q).ok


def test_pure_rotation_becomes_dense(pick_planner):
    tip = _above(REPORT_HOLDERS[0], 0.05)
    q0 = inverse_kinematics(tip, -0.3)
    res = pick_planner.plan(q0, tip, -0.3 + math.pi / 2)
    pitch = tool_pitch(res.q)
    assert len(res.q) >= 16  # >= 15 intermediate waypoints per 90 deg
    assert np.all(np.abs(np.diff(pitch)) <= (math.pi / 2) / 15 + 1e-9)
    tips = forward_kinematics(res.q)[:, :3, 3]
    assert np.abs(tips - tip).max() < 1e-6  # the tip stays put while turning


def test_start_and_goal_in_collision_name_pairs(pick_planner):
    h = REPORT_HOLDERS[0]
    inside = inverse_kinematics([h.x, h.y, 0.005], 1.2)  # finger ends into the table
    free = inverse_kinematics(_above(h, 0.05), 1.2)
    with pytest.raises(StartInCollision) as exc:
        pick_planner.plan(inside, _above(h, 0.05), 1.2)
    assert ("finger_left", "table") in exc.value.pairs and "finger_left touches table" in str(exc.value)
    with pytest.raises(GoalInCollision, match="goal configuration is in collision"):
        pick_planner.plan(free, [h.x, h.y, 0.005], 1.2)


def test_unreachable_and_outside_grid(pick_planner):
    q0 = inverse_kinematics(_above(REPORT_HOLDERS[0], 0.05), 1.2)
    with pytest.raises(UnreachableError, match="goal"):
        pick_planner.plan(q0, [0.6, 0.0, 0.1], 1.2)
    grid = GridSpec.for_model(pick_planner.world.model, r_max=0.15)
    small = Planner(pick_planner.world, PlannerConfig(grid=grid, fallback=False))
    with pytest.raises(PlanningError, match="outside the planning grid"):
        small.plan(q0, _above(REPORT_HOLDERS[1], 0.05), 1.2)


def test_the_joint_space_fallback_plans_where_the_grid_cannot(pick_planner):
    world = pick_planner.world
    q0 = inverse_kinematics(_above(REPORT_HOLDERS[0], 0.05), 1.2)
    small = Planner(world, PlannerConfig(grid=GridSpec.for_model(world.model, r_max=0.15)))
    # low over the cubes, so the straight joint motion is not free: RRTConnect has to search
    goal = _above(REPORT_HOLDERS[2], 0.005)
    res = small.plan(q0, goal, 1.2)
    assert res.used_rrt and not res.used_grid and len(res.q) > 2
    check = check_path(world, res.q)
    assert check.ok and res.min_clearance >= 0.002
    assert np.allclose(world.tip_positions(res.q[-1]), goal, atol=1e-9)
    assert np.array_equal(small.plan(q0, goal, 1.2).q, res.q)  # seeded: the same path again
    # out of samples: the error names what the grid said and what the fallback tried
    starved = Planner(world, PlannerConfig(grid=GridSpec.for_model(world.model, r_max=0.15),
                                           rrt=RRTConfig(samples=0)))
    with pytest.raises(PlanningError, match="the grid: the start tip .* outside the planning grid; joint-space RRTConnect: none found in 0 samples"):
        starved.plan(q0, goal, 1.2)


def test_joint_shortcuts_shorten_the_joint_path_and_keep_it_clear():
    """Round a wall, the grid path's vias joined straight in joint space where the motion
    checker certifies it: a path no longer in joint length, from the same ends, that
    passes the swept check with the margin; seeded, so the same again."""
    from bob_opt.bench.plan_bench import motion_duration
    from bob_opt.timing.limits import JointLimits

    world = CollisionWorld(MODEL, obstacles=pick_and_place_scene() + [WALL])
    a, b = REPORT_HOLDERS[0], REPORT_HOLDERS[1]
    qa = inverse_kinematics(_above(a, 0.02), 1.2)
    plain = Planner(world).plan(qa, _above(b, 0.02), 1.2)
    short_planner = Planner(world, PlannerConfig(joint_shortcuts=60))
    short = short_planner.plan(qa, _above(b, 0.02), 1.2)
    assert plain.used_grid and short.used_grid
    assert np.array_equal(short.q[0], plain.q[0]) and np.allclose(short.q[-1], plain.q[-1])
    assert short.joint_length < plain.joint_length - 0.05
    check = check_path(world, short.q, exact_below=0.003)
    assert check.ok and check.min_clearance >= 0.003 and short.min_clearance >= 0.003
    limits = JointLimits.from_model(MODEL)
    assert motion_duration(short.q, limits) < motion_duration(plain.q, limits)
    assert "shortcuts" in short.stage_times and "shortcuts" not in plain.stage_times
    assert np.array_equal(short_planner.plan(qa, _above(b, 0.02), 1.2).q, short.q)


def test_a_kept_obstacle_layer_gives_the_same_grid(pick_planner):
    world, spec, model = pick_planner.world, pick_planner.grid, pick_planner.world.model
    obstacles = list(world.obstacles)
    extra = {"cube_holder_a": 0.02}
    layer = obstacle_layer(spec, model, obstacles, 0.02, extra)
    assert not layer.occupied.flags.writeable
    for pitches in ([1.2], [0.3, 1.5, 0.9]):
        fresh = build_grid(spec, model, world.tool, obstacles, pitches, 0.02, extra)
        kept = build_grid(spec, model, world.tool, obstacles, pitches, 0.02, extra, layer=layer)
        assert np.array_equal(fresh.padded, kept.padded) and fresh.owner == kept.owner
    other = build_grid(spec, model, world.tool, obstacles, [1.2], 0.02)  # no extra inflation
    assert other.occupied.sum() < build_grid(spec, model, world.tool, obstacles, [1.2], 0.02,
                                             extra, layer=layer).occupied.sum()
