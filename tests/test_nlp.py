import numpy as np
import pytest

from bob_opt import forward_kinematics, solve_ik
from bob_opt.errors import InputError, UnknownToolError
from bob_opt.kinematics.planar import planar_arm


def test_nlp_agrees_with_closed_form(tool_targets, rng):
    """1000 targets per tool, warm-started near the closed form's branch."""
    tool, p, phi, q_true = tool_targets
    worst = 0.0
    for i in range(len(p)):
        q0 = q_true[i] + rng.normal(0.0, 0.05, 4)
        res = solve_ik(p[i], phi[i], tool=tool, q0=q0)
        assert res.success, (i, res)
        worst = max(worst, float(np.abs(res.q - q_true[i]).max()))
    assert worst < 1e-6


def test_nlp_cold_reaches_every_target(tool_targets):
    tool, p, phi, _ = tool_targets
    for i in range(0, len(p), 5):
        res = solve_ik(p[i], phi[i], tool=tool)
        assert res.success, (i, res)
        T = forward_kinematics(res.q, tool=tool)
        assert np.abs(T[:3, 3] - p[i]).max() < 1e-8


def test_free_pitch_stays_near_posture(rng):
    q_true = np.array([0.2, 0.3, -0.2, 0.6])
    p = forward_kinematics(q_true)[:3, 3]
    q0 = q_true + np.array([0.0, 0.05, -0.05, 0.3])
    res = solve_ik(p, None, q0=q0)
    assert res.success
    np.testing.assert_allclose(forward_kinematics(res.q)[:3, 3], p, atol=1e-9)
    # With the pitch free the solver trades pitch for closeness to q0.
    assert np.linalg.norm(res.q - q0) < np.linalg.norm(q_true - q0)


def test_outside_reach_fails_cleanly(model):
    arm = planar_arm(model)
    for extra in (1e-3, 0.05, 0.3):
        tip = np.array([arm.wrist_reach[1] + 0.126 + extra, 0.0, arm.shoulder_height])
        res = solve_ik(tip, 0.0)
        assert not res.success
        assert np.all(np.isfinite(res.q))
        # No configuration gets closer than the shell; the joint limits (the stretched arm
        # is past joint 3's) keep the least-squares optimum a little further off.
        assert extra - 1e-9 <= res.residual < extra + 0.05
        assert np.all(res.q >= model.lower - 1e-9) and np.all(res.q <= model.upper + 1e-9)


def test_result_fields():
    res = solve_ik([0.274, 0.0, 0.205], 0.0)
    assert res.success and res.residual < 1e-12 and res.solve_time > 0
    np.testing.assert_allclose(res.q, 0.0, atol=1e-10)


@pytest.mark.parametrize("kwargs, field", [
    ({"position": [0.2, 0.0]}, "position"),
    ({"position": [0.2, np.nan, 0.1]}, "position"),
    ({"position": [0.2, 0.0, 0.1], "pitch": np.nan}, "pitch"),
    ({"position": [0.2, 0.0, 0.1], "q0": [0, 0, 0]}, "q0"),
])
def test_bad_input(kwargs, field):
    with pytest.raises(InputError) as exc:
        solve_ik(**{"pitch": 0.0, **kwargs})
    assert exc.value.field == field


def test_unknown_tool():
    with pytest.raises(UnknownToolError):
        solve_ik([0.2, 0, 0.1], 0.0, tool="spoon")
