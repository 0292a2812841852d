"""The compiled motion checker: FCL's answer for single configurations, and the swept
check's guarantee for motions (tested against FCL itself, densely)."""

import numpy as np
import pytest

from bob_opt.bench.collision_bench import reachable_configs
from bob_opt.collision.motion import MotionChecker
from bob_opt.collision.swept import check_path
from bob_opt.errors import InputError
from scenes import pick_world, thin_plate
from bob_opt.collision.world import CollisionWorld
from bob_opt.model.arm_model import default_model

MODEL = default_model()


@pytest.fixture(scope="module")
def world():
    return pick_world()


@pytest.fixture(scope="module")
def configs(world):
    return reachable_configs(world, 600, seed=3)


def test_free_is_fcls_answer_for_every_configuration(world, configs):
    checker = MotionChecker(world)
    mine = np.array([checker.free(q) for q in configs])
    fcl = np.array([not world.in_collision(q).colliding for q in configs])
    assert 0.02 < 1 - fcl.mean() < 0.5  # both answers occur
    assert np.array_equal(mine, fcl)
    assert 0 < checker.exact_calls < len(configs)  # the covers decide most, not all


def _segments(world, configs, n, scale, seed):
    rng = np.random.default_rng(seed)
    free = configs[world.collision_free_batch(configs)]
    for _ in range(n):
        a = free[rng.integers(len(free))]
        yield a, np.clip(a + rng.uniform(-scale, scale, 4), world.model.lower, world.model.upper)


def _dense(world, a, b, step=2e-4):
    total = float(np.abs(b - a) @ world.motion_radii()[:4])
    s = np.linspace(0.0, 1.0, max(2, int(np.ceil(total / step)) + 1))
    return a + s[:, None] * (b - a)


@pytest.mark.parametrize("margin", [0.0, 0.003])
def test_motion_free_keeps_its_threshold_and_blocked_means_near_contact(world, configs, margin):
    checker = MotionChecker(world, margin=margin)
    thr, res = checker.threshold, checker.resolution
    outcomes = []
    for a, b in _segments(world, configs, 60, 0.2, seed=int(margin * 1e4)):
        ok = checker.motion_free(a, b)
        outcomes.append(ok)
        if ok:
            # nothing comes closer than threshold - resolution anywhere along the motion
            if margin == 0.0:
                assert world.collision_free_batch(_dense(world, a, b)).all()
            else:
                assert check_path(world, np.array([a, b]), resolution=thr - res - 1e-4).ok
        else:
            # a visited point was closer than the threshold: the swept check at twice it
            # finds a contact
            assert not check_path(world, np.array([a, b]), resolution=2 * thr).ok
    assert 5 <= sum(outcomes) <= len(outcomes) - 5


def test_a_polyline_is_checked_as_one_motion_with_the_same_guarantee(world, configs):
    """path_free runs the advancement on through the vertices (a pair measured near
    contact stays bounded past them); its verdicts keep the threshold as motion_free's
    do, and on these polylines agree with checking each segment on its own."""
    checker = MotionChecker(world, margin=0.003)
    thr, res = checker.threshold, checker.resolution
    rng = np.random.default_rng(5)
    verdicts = []
    for a, b in _segments(world, configs, 40, 0.15, seed=7):
        mid = np.clip(0.5 * (a + b) + rng.uniform(-0.05, 0.05, 4), world.model.lower,
                      world.model.upper)
        path = np.array([a, mid, b])
        ok = checker.path_free(path)
        verdicts.append(ok)
        if ok:
            assert check_path(world, path, resolution=thr - res - 1e-4).ok
        else:
            assert not check_path(world, path, resolution=2 * thr).ok
        assert ok == (checker.motion_free(a, mid) and checker.motion_free(mid, b))
    assert 5 <= sum(verdicts) <= len(verdicts) - 5


def test_near_contact_fcl_measures_only_the_pairs_the_covers_cannot_clear(world, configs):
    """Where the covers cannot certify a point, FCL is asked for the few pairs below the
    threshold, not for every checked pair, and a measured pair then needs no new look
    while its measured distance covers the motion."""
    checker = MotionChecker(world, margin=0.003)
    measured = []
    real = world.pair_distance

    def spy(T, k):
        measured.append(k)
        return real(T, k)

    world.pair_distance = spy
    try:
        for a, b in _segments(world, configs, 60, 0.2, seed=11):
            checker.motion_free(a, b)
    finally:
        del world.pair_distance
    looks = checker.exact_calls
    assert looks > 20  # near contact happens on these segments
    assert len(measured) <= 2 * looks  # a look measures a pair or two of the 64 checked
    assert len(world.checked_pairs) > 50


@pytest.mark.parametrize("boxes", [0, 128])
@pytest.mark.parametrize("margin", [0.0, 0.003])
def test_the_blocked_motion_probe_keeps_the_advancements_verdict(world, configs, boxes, margin):
    """motion_free probes a motion for a blocking point (one FCL look where the covers'
    bound is deepest) at its first point near contact, or at once where it is long; its
    verdicts are the advancement's alone, on sampling-planner steps from free
    configurations, here and among 128 boxes, and the probe decides most blocked ones."""
    from bob_opt.bench.plan_bench import scaling_scenes

    if boxes:
        world = CollisionWorld(MODEL, obstacles=scaling_scenes(0, (boxes,))[0])
        configs = reachable_configs(world, 300, seed=4)
    checker = MotionChecker(world, margin=margin)
    decided = []
    real = checker._blocked

    def spy(*args):
        out = real(*args)
        decided.append(out)
        return out

    checker._blocked = spy
    verdicts = []
    for scale in (0.05, 0.15, 0.3):
        for a, b in _segments(world, configs, 50, scale, seed=int(scale * 100) + boxes):
            ok = checker.motion_free(a, b)
            assert ok == checker._polyline_free(np.array([a, b]), ("qa", "qb"), probe=False)
            verdicts.append(ok)
    assert 10 <= sum(verdicts) <= len(verdicts) - 10
    assert sum(decided) > 0.5 * (len(verdicts) - sum(verdicts))


def test_the_blocked_motion_probe_keeps_the_verdict_at_every_margin(world, configs):
    """Near a motion's own clearance, where the verdict turns, the probe's FCL distance
    lies within a resolution of the threshold: swept over margins a quarter of a
    resolution apart, the verdicts are still the advancement's alone."""
    segments = list(_segments(world, configs, 30, 0.15, seed=21))
    turned = 0
    for margin in np.arange(0.001, 0.02, 0.00025):
        checker = MotionChecker(world, margin=float(margin))
        for a, b in segments:
            ok = checker.motion_free(a, b)
            assert ok == checker._polyline_free(np.array([a, b]), ("qa", "qb"), probe=False)
            turned += ok
    assert 0 < turned < len(segments) * 76


def test_a_thin_plate_cannot_be_passed_through():
    world = CollisionWorld(MODEL, obstacles=[thin_plate()])
    checker = MotionChecker(world)
    a, b = np.array([-0.6, 0.3, 0.0, 0.3]), np.array([0.6, 0.3, 0.0, 0.3])
    assert checker.free(a) and checker.free(b)
    assert not world.collision_free_batch(_dense(world, a, b, 1e-3)).all()  # the plate is met
    assert not checker.motion_free(a, b)
    assert not checker.path_free(np.array([a, [0.0, -0.5, 0.3, 0.2], b]))  # still crosses it
    assert checker.motion_free(a, a)


def test_bad_input_is_named(world):
    checker = MotionChecker(world)
    with pytest.raises(InputError, match="q"):
        checker.free([0.0, 0.0, 0.0])
    with pytest.raises(InputError, match="finite"):
        checker.free([0.0, np.nan, 0.0, 0.0])
    with pytest.raises(InputError, match="qb"):
        checker.motion_free(np.zeros(4), np.full(4, np.inf))
    for bad in range(4):  # any vertex of a polyline, long or short
        path = np.zeros((4, 4))
        path[bad, 1] = np.nan
        with pytest.raises(InputError, match="path.*finite"):
            checker.path_free(path)
        with pytest.raises(InputError, match="path.*finite"):
            checker.path_free(path[bad:bad + 2] if bad < 3 else path[2:])
    with pytest.raises(InputError, match="sphere covers"):
        MotionChecker(CollisionWorld(MODEL, spheres=False))


def _polylines(world, configs, n, seed):
    """Joint polylines of 1-6 vertices round free configurations, some of them
    repeating a vertex: the shapes the planner's shortcut search checks."""
    rng = np.random.default_rng(seed)
    free = configs[world.collision_free_batch(configs)]
    near = free[[world.clearance(q, 0.02).distance < 0.015 for q in free]]  # the hard cases
    for _ in range(n):
        starts = near if rng.random() < 0.7 else free
        a = starts[rng.integers(len(starts))]
        m = int(rng.integers(1, 7))
        path = a + np.cumsum(rng.uniform(-0.1, 0.1, (m, 4)), axis=0) * (np.arange(m) > 0)[:, None]
        if m > 2 and rng.random() < 0.3:
            path[1] = path[0]
        yield np.clip(path, world.model.lower, world.model.upper)


@pytest.mark.parametrize("margin", [0.0, 0.003, 0.01])
def test_points_clear_is_check_paths_verdict(world, configs, margin):
    """points_clear says what the shortcut search asked check_path: every checked point
    at least the margin (the resolution when smaller), the same on every polyline, both
    verdicts occurring."""
    checker = MotionChecker(world)
    verdicts = []
    for path in _polylines(world, configs, 150, seed=int(margin * 1e3) + 1):
        res = check_path(world, path, checker.resolution, exact_below=margin, first_contact=False)
        ok = checker.points_clear(path, margin)
        assert ok == (res.ok and res.min_clearance >= margin), path
        verdicts.append(ok)
    assert 10 <= sum(verdicts) <= len(verdicts) - 10


def test_points_clear_among_many_boxes_leaves_out_only_far_pairs():
    """In a world of more than 200 pairs the pairs far from a motion are left out first;
    the verdicts stay check_path's."""
    from bob_opt.bench.plan_bench import scaling_scenes

    world = CollisionWorld(MODEL, obstacles=scaling_scenes(0, (64,))[0])
    assert len(world.checked_pairs) > 200
    configs = reachable_configs(world, 300, seed=4)
    checker = MotionChecker(world)
    verdicts = []
    for path in _polylines(world, configs, 60, seed=9):
        res = check_path(world, path, checker.resolution, exact_below=0.003, first_contact=False)
        ok = checker.points_clear(path, 0.003)
        assert ok == (res.ok and res.min_clearance >= 0.003), path
        verdicts.append(ok)
    assert 5 <= sum(verdicts) <= len(verdicts) - 5


def test_points_clear_names_bad_input(world):
    checker = MotionChecker(world)
    with pytest.raises(InputError, match="path.*shape"):
        checker.points_clear(np.zeros((3, 3)), 0.003)
    with pytest.raises(InputError, match="path.*finite"):
        checker.points_clear(np.array([[0.0, 0.0, 0.0, 0.0], [0.0, np.inf, 0.0, 0.0]]), 0.003)
    for q in ([0.0, -0.5, 0.3, 0.7], [0.0, 1.2, 0.6, 0.5]):  # one point: a path of one
        res = check_path(world, np.array([q]), checker.resolution, exact_below=0.003)
        assert checker.points_clear(np.array([q]), 0.003) == (res.ok and res.min_clearance >= 0.003)
