"""The emulated arm's physics and control-table access, checked against first principles."""

import numpy as np
import pytest

from bob_opt.hardware import control_table as ct
from bob_opt.hardware import protocol as p
from bob_opt.emulator.servo import Servo
from bob_opt.emulator.physics import G, ArmPhysics
from bob_opt.model.arm_model import default_model


@pytest.mark.parametrize("held", [0.0, 0.05])
def test_gravity_is_minus_the_gradient_of_the_fk_potential(held):
    physics = ArmPhysics(default_model(), [0.0, 0.0, 0.0, 0.0, 0.0])
    physics.held_mass = held
    masses = np.array([m.mass for m in default_model().masses])

    def potential(q):
        z_links, z_tip = physics.heights(q)
        return G * (masses @ z_links + held * z_tip)

    rng = np.random.default_rng(3)
    for q in rng.uniform(-2.5, 2.5, size=(50, 4)):
        h = 1e-6
        grad = np.array([(potential(q + h * e) - potential(q - h * e)) / (2 * h) for e in np.eye(4)])
        np.testing.assert_allclose(physics.gravity_torque(q), -grad, atol=1e-7)


def test_gravity_pulls_a_level_arm_down():
    physics = ArmPhysics(default_model(), [0.0, 0.0, 0.0, 0.0, 0.0])
    tau = np.array(physics.gravity_torque(np.zeros(4)))
    # stretched out level (q = 0), joints 2-4 all carry mass beyond them; the base none
    assert tau[0] == 0.0
    assert np.all(np.abs(tau[1:]) > 0.05)
    assert abs(tau[1]) > abs(tau[2]) > abs(tau[3])


def test_torque_off_arm_rests_on_its_gears_and_stops_at_its_limits():
    model = default_model()
    physics = ArmPhysics(model, [0.0, 0.0, 0.0, 0.0, 0.0])
    off = np.zeros(5, dtype=bool)
    for _ in range(500):
        physics.step(0.001, np.zeros(5), off)
    np.testing.assert_array_equal(physics.q[:4], 0.0)  # the 353.5:1 train holds it
    physics.q[:] = [0.0, 0.0, 0.0, 0.0, 0.0]
    physics.v[:] = [0.0, 50.0, 0.0, 0.0, 0.0]
    for _ in range(200):
        physics.step(0.001, np.ones(5), np.ones(5, dtype=bool))
    assert physics.q[1] == pytest.approx(model.upper[1])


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
