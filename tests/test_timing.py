"""Quintic via solver, heuristics, TOPP-RA and Ruckig retimers, the Trajectory type."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from bob_opt.errors import InputError
from bob_opt.timing import METHODS, JointLimits, motion_metrics, quintic_spline, time_path
from bob_opt.model.arm_model import default_model
from bob_opt.timing.heuristics import allocation_weights, total_time, via_times
from bob_opt.timing.via_sets import VIA_SETS, via_set

from utils import assert_within_limits, one_sided

MODEL = default_model()

LIMITS = JointLimits.from_model(MODEL)
QUINTIC = ("quintic-linear", "quintic-velocity", "quintic-acceleration", "quintic-scaled")
LIMITED = ("quintic-scaled", "toppra", "toppra-jerk", "topp3", "ruckig")
#: Methods that pass near interior vias, not through them (an average over a window).
NEAR_VIAS = ("toppra-jerk",)


def via_arrays(max_vias: int = 10):
    """Random via sequences: 2..max_vias configurations with steps up to 0.6 rad."""
    return st.integers(2, max_vias).flatmap(
        lambda k: arrays(np.float64, (k, 4), elements=st.floats(-0.6, 0.6, width=64))
    ).map(lambda steps: np.cumsum(steps, axis=0)).filter(
        lambda v: np.abs(np.diff(v, axis=0)).max() > 1e-3)


property_settings = settings(max_examples=40, deadline=None, derandomize=True,
                             suppress_health_check=[HealthCheck.too_slow])


@property_settings
@given(vias=via_arrays())
def test_quintic_properties(vias):
    for method in QUINTIC:
        traj = time_path(vias, method)
        # passes every via, at its time
        np.testing.assert_allclose(traj.position(traj.via_times), vias, atol=1e-9)
        # at rest at both ends
        for order in (1, 2):
            d = traj.pp.derivative(order)
            assert np.abs(d(traj.via_times[[0, -1]])).max() < 1e-7
        # continuous position ... snap across every interior via (the C4 closure)
        # (relative to the derivative's size over the whole trajectory)
        t_in = traj.via_times[1:-1]
        t_all = np.linspace(0.0, traj.duration, 2001)
        for order in range(5):
            before, after = one_sided(traj, t_in, order)
            f = traj.pp.derivative(order) if order else traj.pp
            size = 1.0 + np.abs(f(t_all)).max()
            assert np.abs(after - before).max(initial=0.0) <= 1e-8 * size, (method, order)


@pytest.mark.slow
@property_settings
@given(vias=via_arrays(8))
def test_limited_methods_hold_limits_at_1ms(vias):
    for method in LIMITED:
        traj = time_path(vias, method)
        assert_within_limits(traj, LIMITS, dt=1e-3, jerk=(method != "toppra"))
        # the retimers merge vias within SAME_VIA (1e-6 rad) of the one before
        np.testing.assert_allclose(traj.position(traj.via_times), vias,
                                   atol=0.02 if method in NEAR_VIAS else 2e-6)
        s = traj.sample([0.0, traj.duration])
        assert np.abs(s.velocity).max() < 1e-6
        np.testing.assert_allclose(s.position, vias[[0, -1]], atol=2e-6)


@pytest.mark.parametrize("name", list(VIA_SETS))
@pytest.mark.parametrize("method", METHODS)
def test_named_via_sets(name, method):
    vias = via_set(name)
    traj = time_path(vias, method)
    m = motion_metrics(traj, LIMITS)
    assert m.max_via_deviation < (0.02 if method in NEAR_VIAS else 1e-9)
    np.testing.assert_allclose(traj.position(traj.via_times[[0, -1]]), vias[[0, -1]], atol=1e-9)
    assert m.duration > 0 and np.isfinite(m.integrated_squared_jerk)
    if method in LIMITED:
        assert m.within_limits(tol=1e-6, jerk=(method != "toppra"))
        assert_within_limits(traj, LIMITS, dt=1e-3, jerk=(method != "toppra"))
    if method == "toppra-torque":  # the servos' velocity limit and torque bind it instead
        from bob_opt.model.arm_model import default_model
        from bob_opt.physics.dynamics import ArmDynamics
        from bob_opt.timing.limits import JointLimits
        from bob_opt.timing.torque_retime import peak_load

        assert motion_metrics(traj, JointLimits.servo(MODEL)).within_limits(tol=1e-6, jerk=False)
        assert peak_load(traj, ArmDynamics(default_model())) <= 1.0 + 1e-9
    elif method != "toppra":
        assert m.max_acceleration_step < 1e-6  # C2: acceleration continuous


@pytest.mark.parametrize("name", list(VIA_SETS))
def test_toppra_is_fastest_under_the_same_limits(name):
    """TOPP-RA is time-optimal for velocity and acceleration limits along the path; the
    limit-scaled quintic on the same path cannot beat it."""
    vias = via_set(name)
    optimal = time_path(vias, "toppra").duration
    assert optimal <= time_path(vias, "quintic-scaled").duration * 1.001


def test_toppra_binds_a_limit():
    traj = time_path(via_set("transfer_20"), "toppra")
    m = motion_metrics(traj, LIMITS)
    assert max(m.velocity_ratio.max(), m.acceleration_ratio.max()) > 0.99


def test_ruckig_uses_offline_segments_only():
    traj = time_path(via_set("transfer_20"), "ruckig")
    assert traj.info["fallbacks"] == []
    assert traj.info["calculate_time_per_segment"] > 0
    m = motion_metrics(traj, LIMITS)
    assert m.jerk_ratio.max() > 0.99  # the jerk limit is what binds


def test_quintic_solver_linear_system_1000_vias():
    rng = np.random.default_rng(0)
    vias = np.cumsum(rng.normal(0, 0.1, (1000, 4)), axis=0)
    times = np.cumsum(rng.uniform(0.05, 0.3, 1000))
    traj = quintic_spline(vias, times)
    np.testing.assert_allclose(traj.position(times), vias, atol=1e-8)


def test_two_vias_is_the_rest_to_rest_quintic():
    traj = quintic_spline([[0.0] * 4, [1.0] * 4], [0.0, 2.0])
    # q(t) = 10 s^3 - 15 s^4 + 6 s^5 with s = t / 2: peak velocity 1.875 / 2
    assert traj.velocity(1.0)[0] == pytest.approx(1.875 / 2)
    assert traj.position(1.0)[0] == pytest.approx(0.5)


def test_heuristics():
    vias = np.array([[0, 0, 0, 0], [0.2, 0, 0, 0], [0.6, 0.1, 0, 0], [0.6, 0.1, 0.1, 0]], float)
    lin = allocation_weights(vias, "linear")
    np.testing.assert_allclose(lin, 1 / 3)
    vel = allocation_weights(vias, "velocity")
    np.testing.assert_allclose(vel, np.array([0.2, 0.4, 0.1]) / 0.7)
    acc = allocation_weights(vias, "acceleration", LIMITS)
    assert acc.sum() == pytest.approx(1.0) and np.all(acc > 0)
    T = total_time(vias, LIMITS)
    assert T == pytest.approx(1.875 / LIMITS.velocity.min() * 0.7)
    assert total_time(vias, LIMITS, constant=2.0) == pytest.approx(1.4)
    t = via_times(vias, "velocity", LIMITS)
    assert t[0] == 0 and t[-1] == pytest.approx(T)


def test_time_scaling_is_exact():
    traj = time_path(via_set("transfer_20"), "quintic-acceleration")
    slow = traj.time_scaled(2.0)
    assert slow.duration == pytest.approx(2 * traj.duration)
    t = np.linspace(0, traj.duration, 50)
    np.testing.assert_allclose(slow.position(2 * t), traj.position(t), atol=1e-12)
    np.testing.assert_allclose(slow.velocity(2 * t), traj.velocity(t) / 2, atol=1e-9)
    np.testing.assert_allclose(slow.jerk(2 * t), traj.jerk(t) / 8, atol=1e-6)


def test_metrics_integrated_squared_jerk_exact():
    traj = quintic_spline([[0.0] * 4, [1.0, 0, 0, 0]], [0.0, 1.0])
    # jerk = 60 - 360 t + 360 t^2 on [0, 1]; integral of jerk^2 = 720
    assert motion_metrics(traj, LIMITS).integrated_squared_jerk == pytest.approx(720.0)


def test_sample_holds_outside_range():
    traj = time_path(via_set("reach_2"), "quintic-scaled")
    s = traj.sample([-1.0, traj.duration + 1.0])
    np.testing.assert_allclose(s.position, via_set("reach_2"), atol=1e-12)
    assert np.all(s.velocity == 0) and np.all(s.jerk == 0)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("vias, field", [
    ([[0, 0, 0, 0]], "vias"),
    ([[0, 0, 0, 0], [0, np.nan, 0, 0]], "vias"),
    ([[0, 0, 0, np.inf], [0, 1, 0, 0]], "vias"),
    ([[0, 0, 0], [0, 1, 0]], "vias"),
    ([[0.1, 0, 0, 0], [0.1, 0, 0, 0]], "vias"),
])
def test_bad_vias(method, vias, field):
    with pytest.raises(InputError) as exc:
        time_path(vias, method)
    assert exc.value.field == field


@pytest.mark.parametrize("times", [[0.0, 1.0, 1.0], [0.0, 2.0, 1.0], [0.0, np.nan, 1.0], [0, 1]])
def test_bad_times(times):
    with pytest.raises(InputError) as exc:
        quintic_spline(np.zeros((3, 4)) + np.arange(3)[:, None], times)
    assert exc.value.field == "times"


@pytest.mark.parametrize("field, value", [("velocity", 0.0), ("acceleration", -1.0),
                                          ("jerk", np.nan)])
def test_bad_limits(field, value):
    kwargs = {"velocity": np.ones(4), "acceleration": np.ones(4), "jerk": np.ones(4)}
    kwargs[field] = np.full(4, value)
    with pytest.raises(InputError) as exc:
        JointLimits(**kwargs)
    assert exc.value.field == f"limits.{field}"


def test_toppra_jerk_is_never_longer_than_ruckig_and_says_which_it_took():
    from bob_opt.timing.jerk_filter import RUCKIG_GAIN

    rng = np.random.default_rng(5)
    took = set()
    for k in range(12):  # sparse via sequences: random configurations and random walks
        n = int(rng.integers(2, 7))
        lo, hi = default_model().lower, default_model().upper
        vias = (rng.uniform(0.6 * lo, 0.6 * hi, (n, 4)) if k % 2 else
                np.clip(np.cumsum(rng.normal(0.0, 0.15, (n, 4)), axis=0), 0.9 * lo, 0.9 * hi))
        jerk_limited, ruckig = time_path(vias, "toppra-jerk"), time_path(vias, "ruckig")
        assert jerk_limited.duration <= ruckig.duration * (1 + RUCKIG_GAIN)
        took.add(jerk_limited.info["from"])
        if jerk_limited.info["from"] == "ruckig":
            assert jerk_limited.duration == ruckig.duration
            np.testing.assert_array_equal(jerk_limited.pp.c, ruckig.pp.c)
        t = np.arange(0.0, jerk_limited.duration, 1e-3)
        for order, limit in ((1, LIMITS.velocity), (2, LIMITS.acceleration), (3, LIMITS.jerk)):
            assert np.all(np.abs(jerk_limited.pp.derivative(order)(t)) <= limit * (1 + 1e-9))
        np.testing.assert_allclose(jerk_limited.position(jerk_limited.via_times),
                                   jerk_limited.vias, atol=1e-9)
        np.testing.assert_allclose(jerk_limited.vias[[0, -1]], vias[[0, -1]], atol=1e-12)
    assert "ruckig" in took and len(took) >= 2  # Ruckig wins some, the others some


def test_unknown_method():
    with pytest.raises(InputError, match="quintic-linear"):
        time_path(via_set("reach_2"), "bang-bang")


@pytest.mark.slow
def test_toppra_jerk_is_jerk_limited_and_shorter_than_ruckig_on_dense_paths():
    from bob_opt.timing.jerk_filter import averaged, box_filtered, jerk_filter

    for name in ("transfer_20", "drawing_200", "grid_path_40"):
        vias = via_set(name)
        optimal, jerk_limited = time_path(vias, "toppra"), time_path(vias, "toppra-jerk")
        # the shortest of the third-order TOPP, the average and Ruckig (which loses on
        # these dense paths)
        exact, average = time_path(vias, "topp3"), averaged(vias, LIMITS)
        ruckig = time_path(vias, "ruckig")
        assert ruckig.duration > min(exact.duration, average.duration)
        assert jerk_limited.duration == min(exact.duration, average.duration)
        assert jerk_limited.info["from"] == ("topp3" if exact.duration < average.duration
                                             else "toppra")
        # the speed-cap search never loses against the plain pass, which is TOPP-RA + tau
        plain = jerk_filter(optimal, LIMITS)
        assert plain.duration == pytest.approx(optimal.duration + plain.info["window"], abs=1e-9)
        assert average.duration <= plain.duration + 1e-9
        assert average.info["window"] > 0.0
        for traj in (exact, average):
            t = np.arange(0.0, traj.duration, 2e-5)  # far finer than the 1 ms check
            for order, limit in ((1, LIMITS.velocity), (2, LIMITS.acceleration), (3, LIMITS.jerk)):
                assert np.all(np.abs(traj.pp.derivative(order)(t)) <= limit * (1 + 1e-9))
            # TOPP-RA's acceleration steps (unbounded jerk) are gone
            assert motion_metrics(traj, LIMITS).max_acceleration_step < 1e-6
            # and the jerk limit costs time: neither beats TOPP-RA on its own path
            assert traj.duration > optimal.duration
        assert motion_metrics(optimal, LIMITS).max_acceleration_step > 0.5
        assert jerk_limited.duration < time_path(vias, "ruckig").duration
    # the average of a straight joint-space line stays on it, exactly
    line = np.linspace([0.0, -0.5, 0.3, 0.2], [1.0, 0.2, -0.4, 0.9], 6)
    pp = box_filtered(time_path(line, "toppra").pp, 0.15)
    q = pp(np.linspace(0.0, pp.x[-1], 400))
    direction = (line[-1] - line[0]) / np.linalg.norm(line[-1] - line[0])
    off = (q - line[0]) - np.outer((q - line[0]) @ direction, direction)
    assert np.abs(off).max() < 1e-9


@pytest.mark.parametrize("joint", [0, 3])
def test_topp3_meets_the_one_joint_time_optimum(joint):
    """One joint moving alone is a 1-DOF problem whose jerk-limited time optimum Ruckig
    computes exactly (offline, no waypoints): the third-order TOPP is within 0.3 % of it
    (the 0.1 % margin and the grid), and never below it."""
    import ruckig

    for distance in (0.02, 0.1, 0.3, 0.8, 1.5, 3.0):  # from no cruise to a long one
        start = np.array([0.0, -0.3, 0.2, 0.4])
        end = start.copy()
        end[joint] += distance
        traj = time_path(np.stack([start, end]), "topp3")
        inp = ruckig.InputParameter(1)
        inp.current_position, inp.target_position = [0.0], [distance]
        inp.max_velocity = [LIMITS.velocity[joint]]
        inp.max_acceleration = [LIMITS.acceleration[joint]]
        inp.max_jerk = [LIMITS.jerk[joint]]
        out = ruckig.Trajectory(1)
        assert ruckig.Ruckig(1).calculate(inp, out) == ruckig.Result.Working
        assert out.duration * (1 - 1e-9) <= traj.duration <= out.duration * 1.003, distance
        # the other joints stay exactly where they are
        q = traj.position(np.linspace(0.0, traj.duration, 200))
        others = [k for k in range(4) if k != joint]
        assert np.abs(q[:, others] - start[others]).max() < 1e-12


def test_topp3_on_a_larger_solver_gives_what_its_own_size_gives(monkeypatch):
    """A path's program solved by a solver of more intervals, the extra ones held at rest
    after the end, is the same program: the same trajectory as from a solver of exactly
    its size, to IPOPT's tolerance, in as many iterations."""
    from bob_opt.timing import topp3

    cases = [via_set("transfer_20"), np.array([[0.0, -0.3, 0.2, 0.4], [0.5, 0.1, -0.2, 0.9]])]
    padded = [time_path(v, "topp3") for v in cases]
    intervals = [traj.info["gridpoints"] - 1 for traj in padded]
    assert all(topp3._size(m) > m for m in intervals)  # both were padded
    assert topp3._size(57) == topp3._size(62)  # and one solver serves both sizes
    monkeypatch.setattr(topp3, "_size", lambda m: m)
    exact = [time_path(v, "topp3") for v in cases]
    for a, b in zip(padded, exact):
        assert a.info["iterations"] == b.info["iterations"]
        assert abs(a.duration - b.duration) <= 1e-9 * b.duration
        t = np.linspace(0.0, b.duration, 200)
        np.testing.assert_allclose(a.position(t), b.position(t), atol=1e-9)


def test_topp3_falls_back_to_a_minimum_jerk_time_law_when_it_finds_no_optimum(monkeypatch):
    """IPOPT stopped after one iteration from every start: the minimum-jerk time law along
    the path, exact and within the limits but slower; toppra-jerk keeps the average."""
    from bob_opt.timing import topp3

    monkeypatch.setattr(topp3, "_IPOPT", {**topp3._IPOPT, "ipopt.max_iter": 1})
    topp3._solver.cache_clear()
    try:
        vias = via_set("transfer_20")
        traj = time_path(vias, "topp3")
        assert "Maximum_Iterations_Exceeded" in traj.info["fallback"]
        t = np.arange(0.0, traj.duration, 2e-5)
        for order, limit in ((1, LIMITS.velocity), (2, LIMITS.acceleration), (3, LIMITS.jerk)):
            assert np.all(np.abs(traj.pp.derivative(order)(t)) <= limit * (1 + 1e-9))
        np.testing.assert_allclose(traj.position(traj.via_times), vias, atol=1e-9)
        assert np.abs(traj.velocity([0.0, traj.duration])).max() < 1e-9
        assert motion_metrics(traj, LIMITS).max_acceleration_step < 1e-6
        jerk_limited = time_path(vias, "toppra-jerk")
        assert jerk_limited.info["from"] == "toppra"
        assert jerk_limited.duration < traj.duration
    finally:
        monkeypatch.undo()
        topp3._solver.cache_clear()
    # a path that turns back on itself through vias 1e-6 rad apart, where IPOPT finds no
    # optimum from any start: timed all the same, exactly through the vias
    out_and_back = np.cumsum([[-0.5, 1e-6, 1e-6, 1e-6]] + [[1e-6] * 4] * 5
                             + [[0.5, 1e-6, 1e-6, 1e-6]], axis=0)
    traj = time_path(out_and_back, "topp3")
    assert_within_limits(traj, LIMITS, dt=1e-3, jerk=True)
    np.testing.assert_allclose(traj.position(traj.via_times), out_and_back, atol=2e-6)


def test_close_vias_merge_into_the_last_kept_one_however_many_follow():
    """Vias 1e-6 rad apart, one after another, count as one; none ends up more than 1e-6
    from its twin (merging each into its predecessor let the error grow along the chain)."""
    from bob_opt.timing.quintic import SAME_VIA, distinct_vias

    chain = np.cumsum([[-1e-6] * 4] * 6 + [[-0.5, -1e-6, -1e-6, -1e-6], [-1e-6] * 4], axis=0)
    kept, twin = distinct_vias(chain)
    assert np.abs(kept[twin] - chain).max() <= SAME_VIA + 1e-15
    for method in ("toppra", "ruckig", "topp3"):
        traj = time_path(chain, method)
        assert np.abs(traj.position(traj.via_times) - chain).max() <= SAME_VIA + 1e-12, method


@pytest.mark.parametrize("name", ["reach_2", "grid_path_40"])
@pytest.mark.parametrize("method", ["quintic-scaled", "toppra", "ruckig"])
def test_one_time_gives_what_a_vector_of_times_gives_bit_for_bit(name, method):
    """The control loop evaluates the plan one time at a time (Trajectory._scalar): it
    must give exactly the vectorised (scipy) values, derivatives, breakpoints, the ends
    and beyond them included -- the executed record depends on it."""
    traj = time_path(via_set(name), method)
    rng = np.random.default_rng(3)
    t = np.concatenate([rng.uniform(-0.2, traj.duration + 0.2, 400), traj.pp.x,
                        [0.0, traj.duration, -0.0]])
    for f in (traj.position, traj.velocity, traj.acceleration, traj.jerk):
        many = f(t)
        one = np.array([f(float(x)) for x in t])
        np.testing.assert_array_equal(one, many)
    assert traj.position(np.float64(0.5)).shape == (4,) and traj.velocity(1).shape == (4,)
    assert np.isnan(traj.velocity(float("nan"))).all()
