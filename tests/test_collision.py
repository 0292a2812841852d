"""The FCL collision world and swept checks."""

import numpy as np
import pytest

from bob_opt import inverse_kinematics
from bob_opt.collision.swept import check_path, check_trajectory, motion_radii
from bob_opt.collision.world import CollisionWorld
from bob_opt.errors import InputError
from bob_opt.timing import time_path

from scenes import block, pick_world, thin_plate
from bob_opt.model.arm_model import default_model

MODEL = default_model()


def test_home_is_free_in_the_pick_scene():
    world = pick_world()
    res = world.in_collision(np.zeros(4))
    assert not res.colliding and res.pairs == ()
    c = world.clearance(np.zeros(4))
    assert c.distance > 0.01
    np.testing.assert_allclose(np.linalg.norm(c.points[0] - c.points[1]), c.distance, atol=1e-9)


def test_touching_the_table_names_the_pair():
    world = pick_world()
    q = inverse_kinematics([0.18, -0.05, 0.005], 1.3)  # fingertips into the table
    res = world.in_collision(q)
    assert res.colliding
    assert ("finger_left", "table") in res.pairs or ("finger_right", "table") in res.pairs
    assert world.clearance(q).distance <= 0.0


def test_cube_between_open_fingers_is_clear_but_closed_fingers_touch():
    cube = block("cube", 0.17, 0.0, 0.08, 0.025)
    q = inverse_kinematics([0.17, 0.0, 0.08], np.pi / 2)
    open_world = CollisionWorld(MODEL, obstacles=[cube], opening=0.04)
    assert not open_world.in_collision(q).colliding
    assert open_world.clearance(q).distance == pytest.approx(0.0075, abs=1e-4)
    closed = CollisionWorld(MODEL, obstacles=[cube], opening=0.02)
    assert set(closed.in_collision(q).pairs) == {("finger_left", "cube"), ("finger_right", "cube")}
    allowed = CollisionWorld(MODEL, obstacles=[cube], opening=0.02,
                             allowed=[("finger_left", "cube"), ("finger_right", "cube")])
    assert not allowed.in_collision(q).colliding


def test_self_collision_is_reported(model):
    world = CollisionWorld(MODEL)
    # Fold the wrist back: the gripper into the upper arm.
    q = np.array([0.0, 0.2, 1.35, 2.0])
    res = world.in_collision(q)
    robot = set(world.body_names)
    assert res.colliding and all(a in robot and b in robot for a, b in res.pairs)


def test_batch_matches_single(rng, model):
    world = pick_world()
    qs = rng.uniform(model.lower, model.upper, (200, 4))
    batch = world.in_collision_batch(qs)
    assert batch == [world.in_collision(q) for q in qs]
    assert 0 < sum(r.colliding for r in batch) < len(qs)
    clear = world.clearance_batch(qs[:30])
    for q, c in zip(qs[:30], clear):
        assert c.distance == pytest.approx(world.clearance(q).distance)
        assert (c.distance <= 0) == world.in_collision(q).colliding


def test_clearance_is_the_true_minimum(rng, model):
    """Branch-and-bound clearance equals a brute-force minimum over all checked pairs."""
    world = pick_world()
    for q in rng.uniform(model.lower * 0.6, model.upper * 0.6, (25, 4)):
        c = world.clearance(q)
        brute = world.exact_clearance(q)
        if brute <= 0:
            assert c.distance <= 0
        else:
            assert c.distance == pytest.approx(brute, abs=1e-9)


def test_bad_allowed_name():
    with pytest.raises(InputError, match="unknown body 'wall'"):
        CollisionWorld(MODEL, allowed=[("tool", "wall")])


# ----------------------------------------------------------------- swept checks


def test_thin_obstacle_between_clear_ends_is_found():
    """MoveIt's continuous-collision test: both ends miss a thin plate, the motion
    between them passes through it."""
    world = CollisionWorld(MODEL, obstacles=[thin_plate()])
    qa, qb = np.array([0.3, 0, 0, 0]), np.array([-0.3, 0, 0, 0])
    assert not world.in_collision(qa).colliding and not world.in_collision(qb).colliding
    res = check_path(world, [qa, qb])
    assert not res.ok and res.contact_pair[1] == "plate"
    assert 0.0 < res.contact_index < 1.0
    # moved out of the way, the same motion is clear
    res = check_path(CollisionWorld(MODEL, obstacles=[thin_plate(x0=0.40, x1=0.5)]), [qa, qb])
    assert res.ok and res.min_clearance > 0.03  # base to upper arm, 32 mm


def test_no_tunnelling_against_dense_sampling(rng, model):
    """Wherever very dense sampling (0.1 mm of motion) sees contact, the swept check
    does too, for random motions through a field of small blocks."""
    blocks = [block(f"b{k}", *rng.uniform([0.10, -0.15, 0.05], [0.25, 0.15, 0.25]), 0.006)
              for k in range(10)]
    world = CollisionWorld(MODEL, obstacles=blocks)
    radii = motion_radii(world)
    found = tested = 0
    while tested < 25:
        qa = rng.uniform(model.lower * 0.5, model.upper * 0.5)
        qb = qa + rng.normal(0.0, 0.3, 4)
        if world.in_collision(qa).colliding or world.in_collision(qb).colliding:
            continue
        tested += 1
        n = max(int(np.abs(qb - qa) @ radii / 1e-4), 2)
        dense = qa + np.linspace(0, 1, n)[:, None] * (qb - qa)
        truth = any(r.colliding for r in world.in_collision_batch(dense))
        swept = check_path(world, [qa, qb])
        if truth:
            found += 1
            assert not swept.ok
    assert found >= 2  # the scenario exercises hits between clear ends


def test_motion_bound_holds(rng, model):
    """No mesh vertex moves further than sum_i R_i |dq_i|."""
    world = CollisionWorld(MODEL, tool="offset")
    radii = motion_radii(world)
    corners = world.robot_corners()
    for _ in range(50):
        qa = rng.uniform(model.lower, model.upper)
        qb = qa + rng.normal(0, 0.05, 4)
        Ta, Tb = world.body_transforms(qa), world.body_transforms(qb)
        moved = max(np.linalg.norm((Tb[i] @ c.T - Ta[i] @ c.T)[:3], axis=0).max()
                    for i, c in enumerate(corners))
        assert moved <= np.abs(qb - qa) @ radii + 1e-12


def test_trajectory_check_reports_time():
    world = CollisionWorld(MODEL, obstacles=[thin_plate()])
    traj = time_path(np.array([[0.3, 0, 0, 0], [-0.3, 0, 0, 0]]), "toppra")
    res = check_trajectory(world, traj)
    assert not res.ok and 0 < res.contact_index < traj.duration
    q = traj.position(res.contact_index)
    assert np.abs(q - res.contact_q).max() < 1e-3


def test_single_configuration_path():
    world = pick_world()
    assert check_path(world, [np.zeros(4)]).ok
    assert check_path(world, [np.zeros(4)]).checks == 1


def test_swept_bad_input():
    world = pick_world()
    with pytest.raises(InputError, match="path"):
        check_path(world, [[0, 0, np.nan, 0]])
    with pytest.raises(InputError, match="resolution"):
        check_path(world, [np.zeros(4)], resolution=0.0)
