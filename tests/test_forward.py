import math

import numpy as np
import pytest

from bob_opt import forward_kinematics, frames
from bob_opt.errors import InputError, UnknownToolError


def test_home_pose():
    T = forward_kinematics(np.zeros(4))
    np.testing.assert_allclose(T[:3, 3], [0.274, 0.0, 0.205], atol=1e-12)
    np.testing.assert_allclose(T[:3, :3], np.eye(3), atol=1e-12)


def test_wrist_down_pose():
    T = forward_kinematics([0, 0, 0, math.pi / 2])
    np.testing.assert_allclose(T[:3, 3], [0.148, 0.0, 0.079], atol=1e-12)
    np.testing.assert_allclose(T[:3, 0], [0, 0, -1], atol=1e-12)  # tool axis straight down


def test_joint_signs():
    # joint 1 positive about +z: the tip swings towards +y
    assert forward_kinematics([0.3, 0, 0, 0])[1, 3] > 0
    # joints 2-4 positive pitch forward/down: the tip goes down
    for j in (1, 2, 3):
        q = np.zeros(4)
        q[j] = 0.2
        assert forward_kinematics(q)[2, 3] < 0.205


def test_pitch_is_tool_axis_below_horizontal(rng):
    q = rng.uniform(-1, 1, size=(200, 4))
    T = forward_kinematics(q)
    axis = T[:, :3, 0]
    below = np.arctan2(-axis[:, 2], np.hypot(axis[:, 0], axis[:, 1]))
    phi = q[:, 1] + q[:, 2] + q[:, 3]
    wrapped = np.angle(np.exp(1j * phi))
    ok = np.abs(wrapped) < math.pi / 2  # elsewhere the axis points back over the base
    np.testing.assert_allclose(below[ok], wrapped[ok], atol=1e-12)


def test_batched_shapes(rng):
    q = rng.uniform(-1, 1, size=(5, 3, 4))
    T = forward_kinematics(q, tool="offset")
    assert T.shape == (5, 3, 4, 4)
    np.testing.assert_allclose(T[2, 1], forward_kinematics(q[2, 1], tool="offset"))
    fr = frames(q)
    assert fr.transforms.shape[:2] == (5, 3)
    assert fr.names[0] == "base" and fr.names[-1] == "standard_tip"
    np.testing.assert_allclose(fr.tip, forward_kinematics(q), atol=1e-15)


def test_offset_tool_tip():
    T = forward_kinematics(np.zeros(4), tool="offset")
    np.testing.assert_allclose(T[:3, 3], [0.148 + 0.100, 0, 0.205 - 0.020], atol=1e-12)


@pytest.mark.parametrize("bad", [[0, 0, 0], [0, 0, np.nan, 0], [0, np.inf, 0, 0], "abc"])
def test_bad_q(bad):
    with pytest.raises(InputError, match="q"):
        forward_kinematics(bad)


def test_unknown_tool():
    with pytest.raises(UnknownToolError, match="known tools: standard"):
        forward_kinematics(np.zeros(4), tool="laser")
