"""Identification of the dynamic parameters: the regressor is the dynamics the rest of
the stack uses, the base parameters are a true reparametrisation, and a fit on a
perturbed plant's torques recovers that plant."""

import numpy as np
import pytest

from bob_opt.emulator.plant import as_model, draw
from bob_opt.model.arm_model import default_model
from bob_opt.physics.dynamics import ArmDynamics
from bob_opt.physics.identify import (LINKS, Regressor, base_parameters, body_inertial, fit,
                                      from_pseudo_inertia, inertial_vector, pseudo_inertia)

NOISE = 0.005  # [N m] on the torque samples: about one Present Current unit


@pytest.fixture(scope="module")
def regressor():
    return Regressor(default_model())


def _samples(model, n, seed):
    rng = np.random.default_rng(seed)
    return (rng.uniform(model.lower, model.upper, (n, 4)), rng.uniform(-2.5, 2.5, (n, 4)),
            rng.uniform(-15.0, 15.0, (n, 4)))


def _plant_parameters(regressor, plant):
    """The parameters of a drawn plant, from its documented perturbation: each link's
    mass and principal inertia scaled, its centre shifted in the body frame; each
    joint's armature and friction scaled (Coulomb's in motion)."""
    pi = regressor.nominal.copy()
    for k, (f, shift) in enumerate(zip(plant.link_mass, plant.com_shift)):
        m, c, diag, quat = body_inertial(pi[10 * k: 10 * k + 10])
        import mujoco

        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, quat)
        pi[10 * k: 10 * k + 10] = inertial_vector(m * f, c + np.asarray(shift), R.reshape(3, 3), diag * f)
    n = regressor.n_inertial
    for j in range(4):
        pi[n + 3 * j] *= plant.armature[j]
        pi[n + 3 * j + 1] *= plant.viscous[j]
        pi[n + 3 * j + 2] *= plant.coulomb[j]
    return pi


@pytest.mark.parametrize("seed", [0, 1])
def test_a_fit_finds_each_servos_torque_constant_up_to_their_common_factor(regressor, seed):
    """The torque measured as current times the model's torque constant, on servos whose
    constants differ: the fit finds each one's factor, their mean taken as 1, and the
    parameters off by that common factor alone (which current cannot see); a fit that
    takes the measured torque as it is does worse."""
    model = regressor.model
    truth = _plant_parameters(regressor, draw(seed, model))
    kt = np.array([0.92, 1.08, 1.03, 0.94]) if seed == 0 else np.array([1.09, 0.91, 0.95, 1.06])
    rng = np.random.default_rng(200 + seed)
    q, qd, qdd = _samples(model, 1500, seed=20 + seed)
    tau = regressor.torque(truth, q, qd, qdd) / kt + rng.normal(0.0, NOISE, q.shape)
    found = fit(regressor, q, qd, qdd, tau)
    common = kt.mean()
    assert np.allclose(found.torque_scale, kt / common, rtol=0, atol=0.01)
    assert found.torque_scale.mean() == pytest.approx(1.0, abs=1e-9)
    expected = found.basis.of(truth) / common
    seen = found.well_identified()
    assert seen.sum() >= 18
    rel = np.abs(found.base[seen] - expected[seen]) / np.abs(expected[seen])
    assert np.all(rel <= 0.1)
    plain = fit(regressor, q, qd, qdd, tau, torque_scales=False)
    assert np.all(plain.torque_scale == 1.0)
    rel_plain = np.abs(plain.base[seen] - expected[seen]) / np.abs(expected[seen])
    assert np.median(rel_plain) > 2 * np.median(rel)
    # and the residual is the noise's; the plain fit's is larger
    assert np.all(found.rms < 1.2 * NOISE) and plain.rms.mean() > 1.2 * found.rms.mean()


@pytest.mark.parametrize("seed", [0, 1])
def test_a_known_payload_gives_the_torque_constants_whole(regressor, seed):
    """A second run holding a known 100 g at the tip: its torque is known in newton
    metres, so the fit finds each servo's constant itself, their common factor too, and
    the parameters the plant's (not off by that factor)."""
    model = regressor.model
    truth = _plant_parameters(regressor, draw(seed, model))
    # constants 6 % high or low on average: a common factor the plain fit cannot see
    kt = np.array([0.98, 1.10, 1.07, 1.09]) if seed == 0 else np.array([0.90, 0.97, 0.93, 0.96])
    loaded = Regressor(model, payload=0.1)
    rng = np.random.default_rng(300 + seed)
    runs = []
    for k, reg in enumerate((regressor, loaded)):
        q, qd, qdd = _samples(model, 1500, seed=40 + 2 * seed + k)
        tau = reg.torque(truth, q, qd, qdd) / kt + rng.normal(0.0, NOISE, q.shape)
        runs.append((q, qd, qdd, tau))
    # the payload is in the loaded run's torque, and in nothing the fit estimates
    q, qd, qdd, _ = runs[1]
    held = loaded.torque(truth, q, qd, qdd) - regressor.torque(truth, q, qd, qdd)
    assert np.abs(held[:, 1]).max() > 0.1
    found = fit(regressor, *runs[0], loaded=(loaded, runs[1]))
    # (the noise in the measured torque, which the scales multiply, biases joint 1's,
    # whose torques are the smallest, by about 1.5 %)
    assert np.allclose(found.torque_scale, kt, rtol=0, atol=0.02)
    expected = found.basis.of(truth)
    seen = found.well_identified()
    rel = np.abs(found.base[seen] - expected[seen]) / np.abs(expected[seen])
    assert seen.sum() >= 18 and np.all(rel <= 0.1)
    # without the payload's run, the same data leave the common factor in every parameter
    alone = fit(regressor, *runs[0])
    assert alone.torque_scale.mean() == pytest.approx(1.0, abs=1e-9)
    assert np.abs(alone.torque_scale - kt).min() > 0.04
    rel_alone = np.abs(alone.base[seen] - expected[seen]) / np.abs(expected[seen])
    assert np.median(rel_alone) > 3 * np.median(rel)
    with pytest.raises(ValueError, match="another arm model or tool"):
        fit(regressor, *runs[0], loaded=(Regressor(model, tool="pen", payload=0.1), runs[1]))


def test_the_regressor_is_the_stacks_inverse_dynamics(regressor):
    model = regressor.model
    q, qd, qdd = _samples(model, 200, seed=0)
    Y, rest = regressor.matrix(q, qd, qdd)
    reference = ArmDynamics(model).torque(q, qd, qdd)
    assert np.abs(Y @ regressor.nominal + rest - reference).max() < 1e-12
    # and linear in the parameters: another physical arm's torque is Y pi + rest too
    other = _plant_parameters(regressor, draw(3, model))
    # (the plant as a model file says the same)
    # (to the MJCF's 9 digits)
    assert np.allclose(Regressor(as_model(draw(3, model), model)).nominal, other, rtol=1e-7, atol=1e-12)
    assert np.abs(regressor.torque(other, q, qd, qdd) - (Y @ other + rest)).max() < 1e-10


def test_the_pseudo_inertia_and_its_parameters_are_one_description(regressor):
    for k in range(len(LINKS)):
        pi = regressor.nominal[10 * k: 10 * k + 10]
        assert np.allclose(from_pseudo_inertia(pseudo_inertia(pi)), pi, rtol=1e-12, atol=1e-18)


def test_base_parameters_carry_all_the_regressor_sees(regressor):
    q, qd, qdd = _samples(regressor.model, 300, seed=1)
    Y, _ = regressor.matrix(q, qd, qdd)
    A = Y.reshape(-1, Y.shape[-1])
    basis = base_parameters(A, regressor.names)
    assert len(basis.names) == 32  # of 52: joint 1 turns about the vertical, 2-4 are parallel
    assert np.linalg.matrix_rank(A[:, basis.independent]) == len(basis.names)
    # joint 1's link inertia about its axis and its armature act only as their sum
    sums = [d for d in basis.describe(regressor.names) if "joint1.armature" in d]
    assert sums and all("link1.Izz" in d for d in sums)
    assert not any(name.startswith("link1.") for name in basis.names if name != "link1.Izz")
    for seed in range(3):
        pi = _plant_parameters(regressor, draw(seed, regressor.model))
        assert np.allclose(A[:, basis.independent] @ basis.of(pi), A @ pi, rtol=0, atol=1e-9)


@pytest.mark.parametrize("seed", [0, 1])
def test_a_fit_recovers_a_perturbed_plant(regressor, seed):
    model = regressor.model
    truth = _plant_parameters(regressor, draw(seed, model))
    rng = np.random.default_rng(100 + seed)
    q, qd, qdd = _samples(model, 1500, seed=10 + seed)
    tau = regressor.torque(truth, q, qd, qdd) + rng.normal(0.0, NOISE, q.shape)
    found = fit(regressor, q, qd, qdd, tau)
    expected = found.basis.of(truth)
    seen = found.well_identified()
    assert seen.sum() >= 18
    assert np.all(np.abs(found.base[seen] - expected[seen]) <= 0.1 * np.abs(expected[seen]))
    for j in range(1, 5):
        for kind in ("viscous", "coulomb"):
            k = found.names.index(f"joint{j}.{kind}")
            assert abs(found.pi[k] - truth[k]) <= 0.2 * truth[k], (j, kind)
    # physically consistent: every link a real body
    for k in range(len(LINKS)):
        assert np.linalg.eigvalsh(pseudo_inertia(found.pi[10 * k: 10 * k + 10])).min() > 0
    # on motions it was not fitted on, the identified arm predicts the plant's torque to
    # the noise, and the model file's does not
    qv, qdv, qddv = _samples(model, 300, seed=50 + seed)
    plant_tau = regressor.torque(truth, qv, qdv, qddv)
    identified = np.sqrt(np.mean((regressor.torque(found.pi, qv, qdv, qddv) - plant_tau) ** 2))
    nominal = np.sqrt(np.mean((regressor.torque(regressor.nominal, qv, qdv, qddv) - plant_tau) ** 2))
    assert identified < NOISE and nominal > 4 * identified
    assert np.all(found.rms < 1.2 * NOISE)
