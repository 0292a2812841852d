"""The emulated arm's physics (MuJoCo, on the model generated from the arm model file)
checked against our own kinematics and first principles, and control-table access."""

import numpy as np
import pytest

from bob_opt.emulator.physics import ArmPhysics
from bob_opt.emulator.servo import Servo
from bob_opt.hardware import control_table as ct
from bob_opt.hardware import protocol as p
from bob_opt.kinematics.forward import frames
from bob_opt.model.arm_model import default_model

G = 9.81


def _com_in_base(model, q):
    """Each link's centre of mass [m] from our FK and the model file's inertials."""
    F, F0 = frames(q, model.tool("standard"), model), frames(np.zeros(4), model.tool("standard"), model)
    out = {}
    for m in model.masses:
        R = F[m.frame][:3, :3] @ F0[m.frame][:3, :3].T  # the link's turn since q = 0
        out[m.frame] = F[m.frame][:3, 3] + R @ np.asarray(m.com)
    return out


def test_link_inertials_and_tip_follow_our_kinematics():
    model = default_model()
    physics = ArmPhysics(model, np.zeros(5))
    rng = np.random.default_rng(4)
    for q in rng.uniform(model.lower, model.upper, size=(50, 4)):
        physics.set_joints(q)
        for frame, com in _com_in_base(model, q).items():
            np.testing.assert_allclose(physics.data.body(frame).xipos, com, atol=1e-12)
        tip = frames(q, model.tool("standard"), model)["standard_tip"][:3, 3]
        np.testing.assert_allclose(physics.data.site("tip").xpos, tip, atol=1e-12)


def test_gravity_torque_is_minus_the_gradient_of_the_potential():
    """MuJoCo's gravity torque (its bias force at rest) against the potential energy of
    the model file's masses placed by our FK; the tool's fingers (2 g) are left out of
    the potential, so the tolerance is their weight's torque."""
    model = default_model()
    physics = ArmPhysics(model, np.zeros(5))
    masses = {m.frame: m.mass for m in model.masses}

    def potential(q):
        return G * sum(masses[f] * c[2] for f, c in _com_in_base(model, q).items())

    rng = np.random.default_rng(3)
    finger = 2 * model.gripper.finger_mass * G * 0.4  # [N m] at most, 0.4 m from any joint
    for q in rng.uniform(model.lower, model.upper, size=(30, 4)):
        physics.set_joints(q)
        h = 1e-6
        grad = np.array([(potential(q + h * e) - potential(q - h * e)) / (2 * h) for e in np.eye(4)])
        np.testing.assert_allclose(physics.data.qfrc_bias[physics.joint_dofs], grad, atol=finger)


def test_gravity_pulls_a_level_arm_down():
    physics = ArmPhysics(default_model(), np.zeros(5))
    physics.set_joints(np.zeros(4))
    tau = physics.data.qfrc_bias[physics.joint_dofs]
    # stretched out level (q = 0), joints 2-4 all carry mass beyond them; the base none
    assert abs(tau[0]) < 1e-12
    assert np.all(np.abs(tau[1:]) > 0.05)
    assert abs(tau[1]) > abs(tau[2]) > abs(tau[3])


def test_torque_off_arm_rests_on_its_gears_and_stops_at_its_limits():
    model = default_model()
    physics = ArmPhysics(model, np.zeros(5))
    off = np.zeros(5, dtype=bool)
    for _ in range(500):
        physics.step(0.001, np.zeros(5), off)
    np.testing.assert_allclose(physics.q[:4], 0.0, atol=1e-4)  # the 353.5:1 train holds it
    for _ in range(1500):  # full PWM on joint 1 until its limit stops it
        physics.step(0.001, [1.0, 0.0, 0.0, 0.0, 0.0], np.ones(5, dtype=bool))
    assert physics.q[0] == pytest.approx(model.upper[0], abs=0.01)
    assert abs(physics.v[0]) < 0.01


def test_motor_torque_follows_the_speed_torque_line():
    model = default_model()
    physics = ArmPhysics(model, np.zeros(5), gravity=False, friction=False)
    on = np.ones(5, dtype=bool)
    physics.step(0.001, [1.0, 0.0, 0.0, 0.0, 0.0], on)
    assert physics.motor_torque[0] == pytest.approx(model.servo.stall_torque, rel=0.01)  # at rest: stall
    for _ in range(500):  # 0.5 s: its time constant is 14 ms
        physics.step(0.001, [0.5, 0.0, 0.0, 0.0, 0.0], on)
    # half PWM, no load: it settles at half the no-load speed, with no torque left
    assert physics.v[0] == pytest.approx(0.5 * model.servo.no_load_speed, rel=0.02)
    assert abs(physics.motor_torque[0]) < 0.02 * model.servo.stall_torque


def test_servo_register_access_matches_the_table_bytes():
    s = Servo(12, default_model().servo)
    rng = np.random.default_rng(0)
    for item in ct.ITEMS:
        lo, hi = (-(2 ** (8 * item.size - 1)), 2 ** (8 * item.size - 1)) if item.signed else (0, 2 ** (8 * item.size))
        value = int(rng.integers(lo, hi))
        s.set(item.name, value)
        raw = bytes(s.table[item.address:item.address + item.size])
        assert raw == p.le(value, item.size)
        assert s.get(item.name) == p.from_le(raw, item.signed) == value


def test_the_firmware_reads_its_registers_where_the_table_has_them():
    """The firmware step reads its registers in two blocks and writes the present values
    in one: each field of those blocks is the control table's item, bytes and sign."""
    from bob_opt.emulator import servo as firmware

    s = Servo(12, default_model().servo)
    rng = np.random.default_rng(1)
    for start, block, names in ((firmware._EEPROM_START, firmware._EEPROM_BLOCK, firmware._EEPROM_NAMES),
                                (firmware._RAM_START, firmware._RAM_BLOCK, firmware._RAM_NAMES)):
        for _ in range(20):
            for name in names:
                item = ct.BY_NAME[name]
                lo, hi = ((-(2 ** (8 * item.size - 1)), 2 ** (8 * item.size - 1)) if item.signed
                          else (0, 2 ** (8 * item.size)))
                s.set(name, int(rng.integers(lo, hi)))
            assert block.unpack_from(s.table, start) == tuple(s.get(n) for n in names)
    s.show_present(True, -300, -12, -45, 70_000)
    assert [s.get(n) for n in ("moving", "present_pwm", "present_current", "present_velocity",
                               "present_position")] == [1, -300, -12, -45, 70_000]


def test_a_write_that_covers_half_an_item_checks_the_whole_item():
    """Servo.write stages only the items the write touches: a write into the middle of
    Goal Velocity is checked against Velocity Limit as the whole value it makes."""
    s = Servo(12, default_model().servo)
    s.set("velocity_limit", 200)
    s.set("goal_velocity", 0)
    assert s.write(105, b"\x01") == p.ERR_DATA_LIMIT  # 256 > 200: refused, nothing written
    assert s.get("goal_velocity") == 0
    assert s.write(104, b"\xc8") == 0 and s.get("goal_velocity") == 200
    assert s.write(64, b"\x01") == 0 and s.torque_on
    assert s.write(63, b"\x00\x01") == p.ERR_ACCESS  # an EEPROM item, with torque on
    assert s.write(64, b"\x00\x01") == 0 and not s.torque_on and s.get("led") == 1
