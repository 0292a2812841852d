"""``bob identify``: the excitation keeps to the limits and clear of the table, the
bus reads the current, and identification on a known emulated plant recovers it
(simulated time)."""

from dataclasses import replace

import numpy as np
import pytest

from bob_opt.collision.motion import MotionChecker
from bob_opt.collision.world import CollisionWorld
from bob_opt.emulator.plant import as_model, draw
from bob_opt.errors import InputError
from bob_opt.model.arm_model import default_model
from bob_opt.physics.identify import Regressor
from bob_opt.scene.library import pick_and_place_scene
from bob_opt.sysid.excitation import design

from test_bench import _bob


@pytest.fixture(scope="module")
def model():
    return default_model()


@pytest.fixture(scope="module")
def excitation(model):
    return design(model, seed=0, candidates=6)


def test_the_excitation_keeps_to_the_limits_and_starts_and_ends_at_rest(model, excitation):
    q, qd, qdd = excitation.sample(np.linspace(0.0, excitation.duration, 4001))
    assert np.all(q >= model.lower) and np.all(q <= model.upper)
    assert np.all(np.abs(qd) <= 0.9 * model.timing_velocity + 1e-9)
    assert np.all(np.abs(qdd) <= 0.9 * model.acceleration_limit + 1e-9)
    # each joint uses a good part of what it may: the excitation is not timid
    assert np.all(np.abs(qd).max(axis=0) >= 0.3 * model.timing_velocity)
    for k in (0, -1):
        assert np.allclose(q[k], excitation.q0, atol=1e-12)
        assert np.allclose(qd[k], 0.0, atol=1e-12) and np.allclose(qdd[k], 0.0, atol=1e-9)
    world = CollisionWorld(model, obstacles=pick_and_place_scene(()))
    assert MotionChecker(world, margin=0.009).path_free(q[::5])
    # the executor's trajectory is the series
    traj = excitation.trajectory()
    t = np.linspace(0.0, excitation.duration, 999)
    assert np.abs(traj.position(t) - excitation.sample(t)[0]).max() < 1e-9
    assert np.isfinite(excitation.condition) and excitation.condition < 30


def test_an_excitation_holding_a_payload_keeps_it_clear(model, excitation):
    """With a 40 mm cube held at the tip the default excitation would bring it within
    the clearance; the design then picks one that keeps the cube clear too."""
    from bob_opt.collision import geometry
    from bob_opt.collision.bodies import Attachment

    cube = Attachment("payload", geometry.box([0.04] * 3))
    world = CollisionWorld(model, obstacles=pick_and_place_scene(()), attached=cube)
    t = np.linspace(0.0, excitation.period, 401)
    assert not MotionChecker(world, margin=0.01).path_free(excitation.sample(t)[0])
    held = design(model, seed=0, candidates=6, held=0.04)
    assert MotionChecker(world, margin=0.009).path_free(held.sample(t)[0])


def test_the_excitation_is_seeded_and_refuses_a_colliding_centre(model, excitation):
    again = design(model, seed=0, candidates=6)
    assert np.array_equal(again.a, excitation.a) and np.array_equal(again.b, excitation.b)
    with pytest.raises(InputError, match="excitation centre"):
        design(model, q0=(0.0, 1.4, 1.2, 1.0), candidates=1)  # the tip in the table


def test_identify_refuses_bad_arguments_in_one_line(tmp_path):
    code, out, err = _bob("identify", "--plant", "-1", "--out", tmp_path)
    assert code == 2 and "--plant" in err and "Traceback" not in err
    code, out, err = _bob("identify", "--plant", "2", "--port", "/dev/null", "--out", tmp_path)
    assert code == 2 and "not with --port" in err
    for mass in ("0", "0.8"):  # none, and past the arm's rated 0.5 kg
        code, out, err = _bob("identify", "--payload", mass, "--out", tmp_path)
        assert code == 2 and "--payload" in err and "0.5" in err and "Traceback" not in err
    code, out, err = _bob("identify", "--payload-size", "0.03", "--out", tmp_path)
    assert code == 2 and "--payload-size" in err and "only with --payload" in err
    code, out, err = _bob("identify", "--velocity-gains", "300", "20000", "--out", tmp_path)
    assert code == 2 and "--velocity-gains" in err
    code, out, err = _bob("identify", "--out", "/proc/no/such/folder")
    assert code == 2 and "--out" in err and "Traceback" not in err
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    code, out, err = _bob("identify", "--out", blocker / "sub")
    assert code == 2 and "--out" in err
    code, out, err = _bob("run", "tasks/buzz_wire.toml", "--plan-only", "--model",
                          tmp_path / "missing.toml")
    assert code != 0 and "missing.toml" in err and "Traceback" not in err


@pytest.mark.slow
def test_identification_on_a_known_plant_recovers_it_and_its_model_file_runs(model, tmp_path):
    """A perturbed plant whose servos have the model's torque constant (what it cannot
    tell from the dynamics): the fit finds the plant, not the model file."""
    from bob_opt.sysid.experiment import identify, write

    plant = replace(draw(7, model), torque_scale=(1.0,) * 5)
    result = identify(model, plant=plant, candidates=6)
    found = result.found
    assert result.record.current is not None and not result.record.stale.any()
    truth = Regressor(as_model(plant, model)).nominal
    expected, nominal = found.basis.of(truth), found.basis.of(Regressor(model).nominal)
    seen = found.well_identified()
    assert seen.sum() >= 15
    assert np.all(np.abs(found.base[seen] - expected[seen]) <= 0.1 * np.abs(expected[seen]))
    # the fit is nearer the plant than the model file is, parameter by parameter
    assert (np.abs(found.base - expected)[seen] < np.abs(nominal - expected)[seen]).mean() > 0.7
    for j in range(1, 5):
        for kind in ("viscous", "coulomb"):
            k = found.names.index(f"joint{j}.{kind}")
            assert abs(found.pi[k] - truth[k]) <= 0.2 * truth[k], (j, kind)
    model_path, figures_path = write(result, tmp_path, "emulated")
    code, out, err = _bob("run", "tasks/buzz_wire.toml", "--model", model_path, "--plant", "7",
                          "--controller", "computed-torque", "--out", tmp_path / "run",
                          "--no-plots", "--no-replay")
    assert code == 0, err
    import json

    report = json.loads((tmp_path / "run" / "report.json").read_text())
    assert report["status"] == "ok" and report["model"] == str(model_path)


@pytest.mark.slow
def test_a_known_payload_finds_each_servos_torque_constant_whole(model):
    """A plant with its servos' own torque constants, identified with a second run
    holding a known 100 g at the tip (with the stiffer velocity gains the payload needs):
    each constant is found itself, not only their ratios, and the parameters without the
    common factor the plain fit leaves in them."""
    from bob_opt.sysid.experiment import identify

    plant = draw(7, model)
    kt = np.array(plant.torque_scale[:4])
    assert abs(kt.mean() - 1.0) > 0.005  # a common factor the plain fit cannot see
    result = identify(model, plant=plant, candidates=6, payload=0.1, velocity_gains=(300, 3840))
    assert result.payload == 0.1 and result.loaded_record is not None
    assert not result.loaded_record.stale.any()
    found = result.found
    assert np.abs(found.torque_scale[1:] / kt[1:] - 1).max() < 0.015  # joints 2-4
    assert abs(found.torque_scale[0] / kt[0] - 1) < 0.05  # joint 1 sees the least torque
    assert abs(found.torque_scale.mean() / kt.mean() - 1) < 0.01


def test_the_real_arms_approach_to_the_excitation_is_checked_before_it_moves(model):
    from bob_opt.sysid.experiment import check_approach

    check_approach(model, model.rest_pose, (0.0, -0.35, 0.25, 0.35))  # folded to forward: clear
    low = (0.0, 0.443, -0.351, 1.479)  # the tip 45 mm above the table, pointing down
    check_approach(model, low, (0.0, -0.35, 0.25, 0.35))
    check_approach(model, low, (0.0, -0.35, 0.25, 0.35), held=0.06)  # 15 mm under it: clear
    with pytest.raises(InputError, match="nothing moved"):  # 5 mm under an 80 mm cube
        check_approach(model, low, (0.0, -0.35, 0.25, 0.35), held=0.08)
    with pytest.raises(InputError, match="nothing moved"):
        check_approach(model, (0.0, 1.4, 1.2, 1.0), (0.0, -0.35, 0.25, 0.35))  # from the table
