"""A plant that is not the model: drawn plants, what they change in the emulated arm's
physics, and that the nominal plant changes nothing."""

import math

import numpy as np
import pytest

from bob_opt.emulator import EmulatorConfig
from bob_opt.emulator.arm import EmulatedArm
from bob_opt.emulator.physics import ArmPhysics
from bob_opt.emulator.plant import RANGES, Plant, draw, plant_for
from bob_opt.errors import InputError
from bob_opt.model.arm_model import default_model
from bob_opt.physics.mjcf import JOINTS

MODEL = default_model()

Q0 = np.array([0.0, -1.0, 0.3, 0.7, 0.0])


def test_a_seed_draws_one_plant_within_its_ranges():
    model = default_model()
    a, b, c = draw(7, model), draw(7, model), draw(8, model)
    assert a == b and a != c
    assert a.seed == 7 and len(a.link_mass) == len(model.masses) == len(a.com_shift)
    assert all(abs(f - 1) <= RANGES["link_mass"][0] for f in a.link_mass)
    assert all(abs(x) <= RANGES["com_shift"][0] for s in a.com_shift for x in s)
    assert all(0.5 <= f <= 2.0 for f in a.viscous + a.coulomb)
    assert all(1.0 <= f <= 2.0 for f in a.stiction)
    assert all(abs(f - 1) <= RANGES["torque_constant"][0] for f in a.torque_scale)
    assert not a.is_nominal and Plant.nominal().is_nominal
    assert Plant.from_dict(a.to_dict()) == a  # report.json's values make the same plant


def test_bad_plants_are_refused_in_the_users_terms():
    model = default_model()
    with pytest.raises(InputError, match="seed"):
        draw(-1, model)
    with pytest.raises(InputError, match="torque_scale"):
        Plant(torque_scale=(1.0, 1.0, 0.0, 1.0, 1.0))
    with pytest.raises(InputError, match="stiction"):
        Plant(stiction=(0.5, 1.0, 1.0, 1.0))
    with pytest.raises(InputError, match="unknown keys"):
        Plant.from_dict({"payloads": 1.2})
    assert plant_for(None, model) is None and plant_for(3, model) == draw(3, model)


def test_the_nominal_plant_is_the_model_exactly():
    model = default_model()
    runs = []
    for plant in (None, Plant.nominal().to_dict()):
        arm = EmulatedArm(EmulatorConfig(q0=tuple(Q0[:4]), plant=plant), model)
        servo = arm.servos[11]
        servo.set("operating_mode", 1)  # velocity mode, joint 1 driven
        servo.set("torque_enable", 1)
        servo.set("goal_velocity", 40)
        for _ in range(200):
            arm.step_physics()
        runs.append((arm.physics.q.tolist(), arm.physics.v.tolist(),
                     [arm.servos[i].get("present_position") for i in arm.ids]))
    assert runs[0] == runs[1]


def test_a_plant_changes_the_compiled_physics_as_drawn():
    model = default_model()
    plant = draw(5, model)
    nominal = ArmPhysics(model, Q0)
    perturbed = ArmPhysics(model, Q0, plant=plant)
    for mass, f, shift in zip(model.masses, plant.link_mass, plant.com_shift):
        b = nominal.mj.body(mass.frame).id
        assert perturbed.mj.body_mass[b] == pytest.approx(f * nominal.mj.body_mass[b], rel=1e-12)
        np.testing.assert_allclose(perturbed.mj.body_inertia[b], f * nominal.mj.body_inertia[b])
        np.testing.assert_allclose(perturbed.mj.body_ipos[b] - nominal.mj.body_ipos[b], shift,
                                   atol=1e-15)
    for k, name in enumerate(JOINTS):
        d = int(nominal.mj.joint(name).dofadr[0])
        assert perturbed.mj.dof_armature[d] == pytest.approx(plant.armature[k] * nominal.mj.dof_armature[d])
        assert perturbed.mj.dof_damping[d] == pytest.approx(plant.viscous[k] * nominal.mj.dof_damping[d])
        static = nominal.mj.dof_frictionloss[d] * plant.coulomb[k] * plant.stiction[k]
        assert perturbed.mj.dof_frictionloss[d] == pytest.approx(static)
    # the start pose is kept (the model's constants recomputed before it is set)
    np.testing.assert_allclose(perturbed.q[:4], Q0[:4], atol=1e-12)


def test_the_payload_factor_scales_every_free_object():
    model = default_model()
    scene = {"tool": "standard", "obstacles": [], "objects": [{
        "name": "cube_A", "kind": "cube", "mass": 0.02, "pose": np.eye(4).tolist(),
        "primitives": [["box", [-0.0125] * 3, [0.0125] * 3, 0.0]]}]}
    scene["objects"][0]["pose"][2][3] = 0.3
    nominal = ArmPhysics(model, Q0, scene)
    heavy = ArmPhysics(model, Q0, scene, plant=Plant(payload=1.3))
    b = nominal.mj.body("cube_A").id
    assert heavy.mj.body_mass[b] == pytest.approx(1.3 * nominal.mj.body_mass[b])
    assert nominal.mj.body_mass[b] == pytest.approx(0.02)


def test_a_servo_with_a_stronger_motor_gives_more_torque_for_the_same_pwm():
    model = default_model()
    on = np.ones(5, dtype=bool)
    scale = (1.2, 0.9, 1.0, 1.0, 1.0)
    nominal = ArmPhysics(model, Q0, gravity=False, friction=False)
    strong = ArmPhysics(model, Q0, gravity=False, friction=False, plant=Plant(torque_scale=scale))
    for physics in (nominal, strong):
        physics.step(0.001, [0.5, 0.5, 0.0, 0.0, 0.0], on)
    for k in (0, 1):
        assert strong.motor_torque[k] == pytest.approx(scale[k] * nominal.motor_torque[k], rel=1e-12)


def test_the_emulated_servo_gives_its_current_and_its_true_torque_for_it():
    """The servo's current loop gives the current asked for and reads it back; a motor
    stronger than the model says turns it into more torque."""
    model = default_model()
    plant = Plant(torque_scale=(1.25, 1.0, 1.0, 1.0, 1.0))
    arm = EmulatedArm(EmulatorConfig(q0=tuple(Q0[:4]), gravity=False, friction=False, plant=plant.to_dict()),
                      model)
    s = arm.servos[11]
    s.set("operating_mode", 0)  # current control
    s.set("torque_enable", 1)
    s.set("goal_current", 300)
    arm.step_physics()
    tau = arm.physics.motor_torque[0]
    amps = 300 * model.servo.current_unit_ma / 1000.0
    shown = s.get("present_current")
    assert shown == 300
    assert tau == pytest.approx(1.25 * model.servo.torque_constant * amps, rel=1e-3)


def test_stiction_falls_to_coulomb_friction_with_speed():
    """At rest the joint's dry friction is the static one; moving well above the Stribeck
    speed, an assisting force takes it down to Coulomb's."""
    model = default_model()
    plant = Plant(stiction=(1.8, 1.0, 1.0, 1.0), stribeck_speed=0.05)
    physics = ArmPhysics(model, Q0, gravity=False, plant=plant)
    d = int(physics.mj.joint(JOINTS[0]).dofadr[0])
    coulomb = model.servo.coulomb_friction
    assert physics.mj.dof_frictionloss[d] == pytest.approx(1.8 * coulomb)
    on = np.ones(5, dtype=bool)
    for v, share in ((0.5, 1.0 - math.exp(-100.0)), (0.05, 1.0 - math.exp(-1.0))):
        physics.set_joints(Q0[:4], [v, 0.0, 0.0, 0.0])
        physics.step(0.001, np.zeros(5), on)
        assert physics.data.qfrc_applied[d] == pytest.approx(0.8 * coulomb * share, rel=1e-9)


def test_encoder_noise_is_seeded_and_only_in_what_the_host_reads():
    model = default_model()
    plant = Plant(seed=3, encoder_noise=2.0)
    seen = []
    for _ in range(2):
        arm = EmulatedArm(EmulatorConfig(q0=tuple(Q0[:4]), plant=plant.to_dict()), model)
        ticks = []
        for _ in range(50):
            arm.step_physics()
            ticks.append([arm.servos[i].get("present_position") for i in arm.ids[:4]])
        true = model.servo.ticks_from_rad(arm.physics.q[:4])
        seen.append(ticks)
    assert seen[0] == seen[1]  # the same seed, the same noise
    spread = np.asarray(seen[0]) - np.asarray(seen[0]).mean(axis=0)
    assert 0.5 < spread.std() < 4.0  # about its 2-tick deviation, the arm itself at rest
    assert np.abs(np.asarray(seen[0][-1]) - true).max() <= 12


@pytest.mark.slow
def test_a_run_on_a_drawn_plant_reports_it_and_repeats_exactly(tmp_path):
    """`bob run --plant SEED`: the plant drawn from the seed is in report.json, the plan
    is the model's, and the same seed gives the same run, cycle for cycle; with
    ``--backlash`` the same plant with play in its gears."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    outs = []
    for name, extra in (("a", ["--plant", "11"]), ("b", ["--plant", "11"]), ("nominal", []),
                        ("play", ["--plant", "11", "--backlash", "0.3"])):
        out = tmp_path / name
        res = subprocess.run([sys.executable, "-m", "bob_opt.cli", "run", root / "tasks" / "buzz_wire.toml",
                              "--out", out, "--no-plots", "--no-replay", *extra],
                             capture_output=True, text=True, cwd=root, timeout=600)
        assert res.returncode in (0, 3), res.stderr
        outs.append(out)
    reports = [json.loads((o / "report.json").read_text()) for o in outs]
    assert reports[0]["plant"] == draw(11, default_model()).to_dict()
    assert reports[2]["plant"] is None
    assert (outs[0] / "executed.csv").read_bytes() == (outs[1] / "executed.csv").read_bytes()
    assert (outs[0] / "trajectory.csv").read_bytes() == (outs[2] / "trajectory.csv").read_bytes()
    assert (outs[0] / "executed.csv").read_bytes() != (outs[2] / "executed.csv").read_bytes()
    # the same plant with play in its gears: the play in report.json, and another run
    assert reports[3]["plant"] == draw(11, default_model(), backlash=0.3).to_dict()
    assert any(reports[3]["plant"]["backlash"]) and not any(reports[0]["plant"]["backlash"])
    assert (outs[3] / "executed.csv").read_bytes() != (outs[0] / "executed.csv").read_bytes()


def test_velocity_gains_are_written_to_the_joints_at_start_up_and_checked():
    from bob_opt.emulator.process import EmulatorProcess
    from bob_opt.hardware.bus import BusConfig, DynamixelBus
    from bob_opt.hardware.settings import A

    with pytest.raises(InputError, match="velocity gains"):
        BusConfig("/dev/null", velocity_gains=(300, 20000))
    for gains, expected in ((None, (100, 1920)), ((300, 3840), (300, 3840))):
        with EmulatorProcess(EmulatorConfig()) as emu:
            bus = DynamixelBus(BusConfig(emu.port, latency=0.003, velocity_gains=gains), MODEL,
                               clock=emu.clock).open()
            try:
                for i in bus.ids:
                    raw = bus.read_registers(i, A["velocity_i_gain"], 4, "velocity gains")
                    i_gain, p_gain = int.from_bytes(raw[:2], "little"), int.from_bytes(raw[2:], "little")
                    # the gripper keeps its own: it runs in current-based position mode
                    assert (p_gain, i_gain) == (expected if i != bus.gripper_id else (100, 1920))
            finally:
                bus.close()


@pytest.mark.slow
def test_stiffer_velocity_loops_hold_a_heavier_plant_to_the_square(tmp_path):
    """Plant 5 (joint 2's armature x1.32): with the servos' factory velocity gains the
    velocity PID lets the square's tip stray past its 2 mm; with 300 / 3840 it holds."""
    import bob_opt

    verified = bob_opt.load_task("tasks/square.toml").plan().time("toppra").verify()
    factory = verified.execute(plant=5, progress=False).report(progress=False)
    stiff = verified.execute(plant=5, progress=False, velocity_gains=(300, 3840)).report(progress=False)
    assert factory["status"] == "out_of_tolerance"
    assert stiff["status"] == "ok"
    assert (stiff["task_figures"]["tip_path_max_deviation_mm"]
            < factory["task_figures"]["tip_path_max_deviation_mm"] - 0.5)


def test_backlash_is_drawn_on_top_of_the_seeds_plant_and_checked():
    """``draw(seed, backlash=DEG)`` is the seed's plant with each joint's play drawn in
    [0, DEG] degrees from a stream of its own; bad plays are refused in the user's terms."""
    import dataclasses

    from bob_opt.emulator.plant import check_backlash

    model = default_model()
    plain, played = draw(4, model), draw(4, model, backlash=0.3)
    assert plain.backlash == (0.0,) * 4 and not played.is_nominal
    assert dataclasses.replace(played, backlash=(0.0,) * 4) == plain
    assert all(0.0 <= b <= math.radians(0.3) for b in played.backlash) and any(played.backlash)
    assert played == draw(4, model, backlash=0.3) and played != draw(5, model, backlash=0.3)
    assert Plant.from_dict(played.to_dict()) == played
    assert not Plant(backlash=(0.001, 0.0, 0.0, 0.0)).is_nominal
    with pytest.raises(InputError, match="plant.backlash"):
        Plant(backlash=(0.001, 0.0, 0.0))
    with pytest.raises(InputError, match="plant.backlash"):
        Plant(backlash=(-0.001, 0.0, 0.0, 0.0))
    for bad in (-0.1, float("nan"), 5.0, True):
        with pytest.raises(InputError, match="--backlash"):
            check_backlash(bad, "--backlash")


def test_an_arm_without_play_compiles_as_before_and_play_adds_a_rotor_per_joint():
    from bob_opt.physics.mjcf import ROTORS, build_mjcf

    model = default_model()
    plain = build_mjcf(model)
    assert build_mjcf(model, backlash=(0.0,) * 4) == plain and "rotor" not in plain
    played = build_mjcf(model, backlash=(0.0, 0.004, 0.0, 0.002))
    assert [r in played for r in ROTORS] == [False, True, False, True]
    physics = ArmPhysics(model, Q0, plant=Plant(backlash=(0.0, 0.004, 0.0, 0.002)))
    # the armature and the gear friction sit on the motor side; the start pose mid-play
    j2, r2 = physics.mj.joint("joint2"), physics.mj.joint("rotor2")
    nominal = ArmPhysics(model, Q0)
    d = int(nominal.mj.joint("joint2").dofadr[0])
    assert physics.mj.dof_armature[int(r2.dofadr[0])] == nominal.mj.dof_armature[d]
    assert physics.mj.dof_frictionloss[int(r2.dofadr[0])] == nominal.mj.dof_frictionloss[d]
    assert physics.mj.dof_armature[int(j2.dofadr[0])] == 0.0
    assert physics.data.qpos[int(r2.qposadr[0])] == physics.data.qpos[int(j2.qposadr[0])] == Q0[1]


def test_gear_backlash_is_free_play_between_the_motor_and_the_link():
    """With play on joint 1 (no gravity, no friction: only the motor moves it), a push
    turns the rotor across the play before the link follows; link minus rotor stays
    within half the play (to the stops' give; the light link, kicked by the stop,
    runs a little ahead); after a reversal the link coasts on at
    its speed while the rotor crosses back, then is braked. The motor's back-EMF is the
    rotor's speed; the encoder, on the output shaft, reads the link."""
    model = default_model()
    play = 0.02
    physics = ArmPhysics(model, Q0, gravity=False, friction=False,
                         plant=Plant(backlash=(play, 0.0, 0.0, 0.0)))
    qr, dr = int(physics.mj.joint("rotor1").qposadr[0]), int(physics.mj.joint("rotor1").dofadr[0])
    on = np.ones(5, dtype=bool)
    link0 = float(physics.q[0])
    gap, link, rotor_v, link_v = [], [], [], []
    for k in range(400):
        u = 0.05 if k < 200 else -0.05
        v_rotor = float(physics.data.qvel[dr])
        physics.step(0.001, [u, 0.0, 0.0, 0.0, 0.0], on)
        stall = physics.stall[0]
        assert physics.motor_torque[0] == pytest.approx(stall * (u - v_rotor / physics.no_load_speed))
        gap.append(float(physics.q[0] - physics.data.qpos[qr]))
        link.append(float(physics.q[0]))
        rotor_v.append(float(physics.data.qvel[dr]))
        link_v.append(float(physics.v[0]))
    gap, link = np.array(gap), np.array(link)
    assert np.abs(gap).max() <= play / 2 * 1.05
    first = int(np.argmax(np.abs(link - link0) > 1e-6))  # the link starts to turn ...
    assert first > 3 and gap[first] < -0.45 * play  # ... once the rotor has crossed the play
    assert -0.53 * play < gap[199] < -0.4 * play  # driven: the rotor leads, at the stop
    assert link[199] > link0 + 0.01
    turned = 200 + int(np.argmax(np.array(rotor_v[200:]) < 0.0))  # the rotor turns back ...
    contact = 200 + int(np.argmax(gap[200:] > 0.45 * play))  # ... and crosses the play
    assert turned < contact < 399
    coast = link_v[turned:contact - 2]
    assert len(coast) > 3 and max(coast) - min(coast) < 0.02 * max(coast)  # the link coasts
    assert link_v[-1] < link_v[contact - 3]  # then is braked by the motor
