import math

import numpy as np
import pytest

from bob_opt.errors import ModelError, UnknownToolError
from bob_opt.model.arm_model import DEFAULT_MODEL_PATH, load_arm_model


def test_default_model_contents(model):
    assert [j.servo_id for j in model.joints] == [11, 12, 13, 14]
    assert model.gripper.servo_id == 15
    assert set(model.tool_names) == {"standard", "offset", "pen", "buzzer"}
    assert model.tool("standard").L4 == pytest.approx(0.126)
    np.testing.assert_allclose(model.lower, np.array([-0.9, -0.57, -0.3, -0.57]) * math.pi)
    np.testing.assert_allclose(model.upper, np.array([0.9, 0.5, 0.44, 0.65]) * math.pi)
    assert np.all(model.velocity_limit == 4.8)


def test_servo_units(model):
    s = model.servo
    assert s.ticks_from_rad(0.0) == 2048
    assert s.rad_from_ticks(0) == pytest.approx(-math.pi)
    assert s.ticks_from_rad(math.pi / 2) == 3072
    assert s.rad_s_from_velocity_units(1) == pytest.approx(0.229 * 2 * math.pi / 60)
    assert s.velocity_units_from_rad_s(s.rad_s_from_velocity_units(200)) == 200


def test_unknown_tool_lists_known(model):
    with pytest.raises(UnknownToolError) as exc:
        model.tool("hammer")
    assert "hammer" in str(exc.value) and "standard" in str(exc.value)


def test_missing_model_file(tmp_path):
    with pytest.raises(ModelError, match="not found"):
        load_arm_model(tmp_path / "nope.toml")


def test_corrupt_model_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[servo\nmodel_number = ")
    with pytest.raises(ModelError, match="not valid TOML"):
        load_arm_model(bad)


def test_bad_model_field_is_named(tmp_path):
    text = DEFAULT_MODEL_PATH.read_text().replace("velocity_limit = 4.8", "velocity_limit = -1", 1)
    path = tmp_path / "m.toml"
    path.write_text(text)
    with pytest.raises(ModelError, match=r"joints\[0\]\.velocity_limit"):
        load_arm_model(path)


def test_model_edit_changes_kinematics(tmp_path):
    """The chain is read from the data: editing the forearm length moves the tip."""
    from bob_opt.kinematics.forward import forward_kinematics

    text = DEFAULT_MODEL_PATH.read_text().replace("a = 0.124", "a = 0.150", 1)
    path = tmp_path / "m.toml"
    path.write_text(text)
    longer = load_arm_model(path)
    tip = forward_kinematics(np.zeros(4), model=longer)[:3, 3]
    np.testing.assert_allclose(tip, [0.300, 0.0, 0.205], atol=1e-12)


@pytest.mark.parametrize("edit, key, says", [
    (("trajectory_velocity = 3.6", "trajectory_velocty = 3.6"), r"joints\[0\]\.trajectory_velocty",
     "unknown key"),
    (("stall_torque = 4.1", "stall_torque = 4.1\nstall_torq = 4.0"), r"servo\.stall_torq", "unknown key"),
    (("rack = ", "rakc = "), r"gripper\.rack", "missing required key"),
    (("zero_tick = 2048", 'zero_tick = "2048"'), r"servo\.zero_tick", "expected an integer"),
    (('name = "OpenMANIPULATOR-X"', 'name = "OpenMANIPULATOR-X"\nlenght = 1'), r"lenght", "unknown key"),
])
def test_a_misspelt_or_mistyped_model_key_is_an_error_naming_file_and_key(tmp_path, edit, key, says):
    """The arm model file is read with the task files' checker: a typo does not load
    silently (a misspelt trajectory_velocity used to time joint 1 to 4.8 rad/s)."""
    text = DEFAULT_MODEL_PATH.read_text()
    assert edit[0] in text
    path = tmp_path / "m.toml"
    path.write_text(text.replace(edit[0], edit[1], 1))
    with pytest.raises(ModelError, match=key) as exc:
        load_arm_model(path)
    message = str(exc.value)
    assert says in message and str(path) in message and "\n" not in message


def test_a_written_model_file_loads_as_the_same_model(tmp_path):
    from dataclasses import replace

    from bob_opt.model.writing import model_toml

    model = load_arm_model()
    path = tmp_path / "again.toml"
    path.write_text(model_toml(model, "written by a test"))
    assert replace(load_arm_model(path), source=model.source) == model
    assert path.read_text().startswith("# written by a test\n")
    # the rated payload is optional, and a mass when given
    assert model.rated_payload == 0.5
    text = path.read_text()
    path.write_text(text.replace("rated_payload = 0.5\n", ""))
    assert load_arm_model(path).rated_payload is None
    path.write_text(text.replace("rated_payload = 0.5", "rated_payload = -1"))
    with pytest.raises(ModelError, match="rated_payload"):
        load_arm_model(path)


def test_per_joint_friction_and_armature_reach_the_physics(tmp_path):
    from dataclasses import replace

    from bob_opt.model.writing import model_toml
    from bob_opt.physics.dynamics import ArmDynamics

    model = load_arm_model()
    j2 = replace(model.joints[1], armature=0.03, viscous_friction=0.1, coulomb_friction=0.2)
    path = tmp_path / "identified.toml"
    path.write_text(model_toml(replace(model, joints=(model.joints[0], j2) + model.joints[2:])))
    edited = load_arm_model(path)
    assert edited.joint_armature.tolist() == [0.012, 0.03, 0.012, 0.012]
    assert edited.joint_viscous[1] == 0.1 and edited.joint_coulomb[1] == 0.2
    q, qd, qdd = np.zeros(4), np.array([0.0, 1.0, 0.0, 0.0]), np.array([0.0, 2.0, 0.0, 0.0])
    extra = ArmDynamics(edited).torque(q, qd, qdd) - ArmDynamics(model).torque(q, qd, qdd)
    # joint 2 alone: (0.03 - 0.012) * 2 + (0.1 - 0.02) * 1 + (0.2 - 0.05)
    assert np.allclose(extra, [0.0, 0.036 + 0.08 + 0.15, 0.0, 0.0], atol=1e-12)
    with pytest.raises(ModelError, match="armature"):
        bad = path.read_text().replace("armature = 0.03", "armature = -1.0")
        path.write_text(bad)
        load_arm_model(path)


def test_a_joints_torque_constant_factor_reaches_the_current_commands(tmp_path):
    from dataclasses import replace

    from bob_opt.control.computed_torque import ComputedTorque
    from bob_opt.model.writing import model_toml
    from bob_opt.physics.dynamics import ArmDynamics

    model = load_arm_model()
    j3 = replace(model.joints[2], torque_scale=0.9)
    path = tmp_path / "identified.toml"
    path.write_text(model_toml(replace(model, joints=model.joints[:2] + (j3, model.joints[3]))))
    edited = load_arm_model(path)
    kt = model.servo.torque_constant
    assert edited.joint_torque_constant.tolist() == [kt, kt, kt * 0.9, kt]
    assert model.joint_torque_constant.tolist() == [kt] * 4
    tau = np.array([0.1, 0.2, 0.3, 0.4])
    assert np.allclose(ComputedTorque(ArmDynamics(edited)).currents(tau),
                       tau / np.array([kt, kt, 0.9 * kt, kt]), rtol=0, atol=1e-15)
    with pytest.raises(ModelError, match="torque_scale"):
        path.write_text(path.read_text().replace("torque_scale = 0.9", "torque_scale = 0.0"))
        load_arm_model(path)
