import math

import numpy as np
import pytest

from bob_opt import forward_kinematics, frames, inverse_kinematics, solve_closed_form
from bob_opt.errors import InputError, UnreachableError
from bob_opt.kinematics.planar import planar_arm


def _pitch_error(q, phi):
    return np.abs(np.angle(np.exp(1j * (q[..., 1:].sum(axis=-1) - phi))))


def test_round_trip_1000_targets_per_tool(tool_targets):
    tool, p, phi, _ = tool_targets
    q = inverse_kinematics(p, phi, tool=tool)
    T = forward_kinematics(q, tool=tool)
    assert np.abs(T[:, :3, 3] - p).max() < 1e-9
    assert _pitch_error(q, phi).max() < 1e-9


def test_recovers_the_configuration(tool_targets):
    tool, p, phi, q_true = tool_targets
    q = inverse_kinematics(p, phi, tool=tool)
    assert np.abs(q - q_true).max() < 1e-9


def test_home_and_figure_pose():
    np.testing.assert_allclose(inverse_kinematics([0.274, 0, 0.205], 0.0), np.zeros(4), atol=1e-12)
    np.testing.assert_allclose(inverse_kinematics([0.148, 0, 0.079], math.pi / 2),
                               [0, 0, 0, math.pi / 2], atol=1e-12)


def test_both_elbow_branches_reach_the_target(rng, model):
    q = rng.uniform(model.lower, model.upper, size=(800, 4))
    p = forward_kinematics(q)[:, :3, 3]
    # Keep tips in front of the z axis in the arm's plane: the closed form (like the
    # BOB report's) takes q1 = atan2(y, x) and does not reach back over the base.
    front = p[:, 0] * np.cos(q[:, 0]) + p[:, 1] * np.sin(q[:, 0]) > 1e-3
    q, p = q[front], p[front]
    assert len(q) > 300
    phi = q[:, 1:].sum(axis=1)
    up = solve_closed_form(p, phi, elbow="up")
    down = solve_closed_form(p, phi, elbow="down")
    assert np.all(up.in_reach) and np.all(down.in_reach)
    for sol in (up, down):
        T = forward_kinematics(sol.q)
        assert np.abs(T[:, :3, 3] - p).max() < 1e-9
        assert _pitch_error(sol.q, phi).max() < 1e-9
    # The branches differ (away from the fully stretched arm) and each input lies on one.
    assert np.all(np.abs(up.q[:, 2] - down.q[:, 2]) > 1e-6)
    on_one = np.minimum(np.abs(up.q - q).max(axis=1), np.abs(down.q - q).max(axis=1))
    assert on_one.max() < 1e-9
    # Elbow up is the branch with the elbow above the shoulder-wrist line.
    def elbow_side(qs):
        fr = frames(qs)
        radial = np.stack([np.cos(qs[:, 0]), np.sin(qs[:, 0])], axis=1)
        def planar(name):
            o = fr[name][:, :3, 3]
            return np.stack([(o[:, :2] * radial).sum(axis=1), o[:, 2]], axis=1)
        shoulder, elbow, wrist = planar("link2"), planar("link3"), planar("link4")
        a, b = wrist - shoulder, elbow - shoulder
        return a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]

    assert np.all(elbow_side(up.q) >= -1e-12) and np.all(elbow_side(down.q) <= 1e-12)


def test_just_outside_reach_raises_with_distance(model):
    arm = planar_arm(model)
    outer = arm.wrist_reach[1]
    # Pitch 0, standard tool: wrist 0.126 m behind the tip, on the shoulder's height.
    for extra in (1e-6, 1e-3, 0.05):
        tip = [outer + 0.126 + extra, 0.0, arm.shoulder_height]
        with pytest.raises(UnreachableError) as exc:
            inverse_kinematics(tip, 0.0)
        assert exc.value.reason == "out_of_reach"
        assert exc.value.distance == pytest.approx(extra, abs=1e-9)
        assert "outside the reachable shell" in str(exc.value)
    # Just inside the shell the wrist is reached (here only with joint 3 past its limit:
    # the stretched arm needs q3 = -1.39 rad, so the limit check names joint 3).
    tip = [outer + 0.126 - 1e-6, 0.0, arm.shoulder_height]
    sol = solve_closed_form(tip, 0.0)
    assert sol.in_reach and sol.reach_excess == 0.0
    np.testing.assert_allclose(forward_kinematics(sol.q)[:3, 3], tip, atol=1e-9)
    with pytest.raises(UnreachableError) as exc:
        inverse_kinematics(tip, 0.0)
    assert exc.value.reason == "joint_limit" and exc.value.joint == 3


def test_joint_limit_is_named():
    # Straight behind the base: joint 1 would need pi, beyond its 0.9 pi limit.
    with pytest.raises(UnreachableError) as exc:
        inverse_kinematics([-0.2, 0.001, 0.1], 0.0)
    assert exc.value.reason == "joint_limit" and exc.value.joint == 1
    assert exc.value.excess == pytest.approx(math.pi - 0.9 * math.pi - 0.005, abs=1e-3)
    assert "joint 1" in str(exc.value)


def test_batched_failure_reports_count():
    with pytest.raises(UnreachableError, match="1 of 3 targets fail"):
        inverse_kinematics([[0.2, 0, 0.1], [0.9, 0, 0.1], [0.25, 0, 0.1]], 0.3)


@pytest.mark.parametrize(
    "position, pitch, field",
    [([0.2, 0.0], 0.0, "position"), ([0.2, np.nan, 0.1], 0.0, "position"),
     ([0.2, 0.0, 0.1], np.inf, "pitch"), ([[0.2, 0, 0.1]] * 2, [0.0, 0.1, 0.2], "pitch")],
)
def test_bad_input_names_argument(position, pitch, field):
    with pytest.raises(InputError) as exc:
        inverse_kinematics(position, pitch)
    assert exc.value.field == field


def test_bad_elbow():
    with pytest.raises(InputError, match="elbow"):
        inverse_kinematics([0.2, 0, 0.1], 0.0, elbow="sideways")
