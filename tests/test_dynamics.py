"""Inverse dynamics from the one arm model, and torque-limited time-optimal timing."""

import numpy as np
import pytest

from bob_opt.kinematics.forward import frames
from bob_opt.model.arm_model import default_model
from bob_opt.physics.dynamics import ArmDynamics
from bob_opt.timing.plan import moves
from bob_opt.timing.torque_retime import peak_load, toppra_torque_retime
from bob_opt.verify.checks import verify_trajectory

G = 9.81


def test_inverse_dynamics_matches_the_emulated_arm_and_our_kinematics():
    """The gravity torques of the model file's masses (placed by our FK) and the
    emulator's MuJoCo model agree; a payload on the tip adds m g times its lever arm."""
    from bob_opt.emulator.physics import ArmPhysics

    model = default_model()
    dyn = ArmDynamics(model)
    physics = ArmPhysics(model, np.zeros(5))
    rng = np.random.default_rng(2)
    zero = np.zeros(4)
    for q in rng.uniform(model.lower, model.upper, size=(20, 4)):
        physics.set_joints(q)
        np.testing.assert_allclose(dyn.rigid(q, zero, zero), physics.data.qfrc_bias[physics.joint_dofs], atol=1e-12)
    heavy = ArmDynamics(model, payload=0.1)
    for q in rng.uniform(model.lower, model.upper, size=(20, 4)):
        F = frames(q, model.tool("standard"), model)
        tip = F["standard_tip"][:3, 3]
        extra = heavy.rigid(q, zero, zero) - dyn.rigid(q, zero, zero)
        for j, frame in ((2, "link2"), (3, "link3"), (4, "link4")):
            axis, origin = F[frame][:3, 2], F[frame][:3, 3]
            # torque of the weight -m g z about the joint axis through its origin
            expected = -np.cross(tip - origin, [0.0, 0.0, -0.1 * G]) @ axis
            assert extra[j - 1] == pytest.approx(expected, abs=1e-9)


def test_available_torque_follows_the_speed_torque_line():
    dyn = ArmDynamics(default_model(), margin=0.7)
    assert dyn.available(0.0) == pytest.approx([0.7 * 4.1] * 4)  # per joint
    assert dyn.available(dyn.no_load / 2) == pytest.approx([0.35 * 4.1] * 4)
    assert np.all(dyn.available(-2 * dyn.no_load) == 0.0)
    # a servo whose torque constant is 10 % low gives 10 % less
    from dataclasses import replace

    model = default_model()
    weak = replace(model, joints=(replace(model.joints[0], torque_scale=0.9),) + model.joints[1:])
    assert ArmDynamics(weak, margin=0.7).available(0.0) == pytest.approx([0.63 * 4.1] + [0.7 * 4.1] * 3)


@pytest.fixture(scope="module")
def shipped_plans(shipped):
    return {name: shipped.plan(name) for name in shipped.TASKS}


def test_toppra_torque_is_within_the_torque_and_well_under_the_capped_timing(shipped_plans):
    from bob_opt.physics.dynamics import for_phase

    fast = capped = 0.0
    for name, plan in shipped_plans.items():
        torque, toppra = plan.time("toppra-torque"), plan.time("toppra")
        verified = torque.verify()  # checks every sample's torque at 1 ms
        for phase, tr, check in zip(plan.phases, torque.trajectories, verified.checks):
            if moves(phase):
                assert check.peak_load <= 1.0 + 1e-6, (name, phase.name)
                assert peak_load(tr, for_phase(plan.model, plan.tool, phase)) <= 1.0 + 1e-6
        fast += sum(tr.duration for ph, tr in zip(plan.phases, torque.trajectories) if moves(ph))
        capped += sum(tr.duration for ph, tr in zip(plan.phases, toppra.trajectories) if moves(ph))
    assert fast <= 0.6 * capped


def test_a_held_cube_slows_the_torque_limited_timing():
    model = default_model()
    vias = np.array([[0.0, -1.0, 0.3, 0.7], [0.2, 0.3, -0.2, 0.4], [0.5, 0.6, -0.5, 0.2]])
    light = toppra_torque_retime(vias, ArmDynamics(model))
    heavy = toppra_torque_retime(vias, ArmDynamics(model, payload=0.5))
    assert heavy.duration > light.duration
    assert peak_load(heavy, ArmDynamics(model, payload=0.5)) <= 1.0 + 1e-6
    assert peak_load(heavy, ArmDynamics(model)) < 1.0  # the light arm has torque to spare


def test_verification_rejects_a_trajectory_over_the_servo_torque(shipped_plans):
    from bob_opt.physics.dynamics import for_phase
    from bob_opt.timing.limits import JointLimits

    plan = shipped_plans["square"]
    phase = next(ph for ph in plan.phases if moves(ph))
    dyn = for_phase(plan.model, plan.tool, phase)
    traj = toppra_torque_retime(phase.vias, dyn)
    faster = traj.time_scaled(0.8)  # 1.56x the accelerations: over the torque somewhere
    check = verify_trajectory(faster, plan.model, JointLimits.servo(plan.model), None, dynamics=dyn)
    assert not check.ok and check.peak_load > 1.0
    assert any("N m" in p and "its servo has" in p for p in check.problems)


def test_a_torque_margin_times_to_that_share_of_the_line_and_is_verified_there(shipped_plans):
    """``plan.time("toppra-torque", torque_margin=m)``: a smaller margin is slower, its
    peak load at the default margin stays under m / 0.7 of the line; verification checks
    the plan at the margin it was timed to."""
    from bob_opt.errors import InputError
    from bob_opt.physics.dynamics import DEFAULT_MARGIN, for_phase

    plan = shipped_plans["square"]
    default, gentle, bold = (plan.time("toppra-torque", torque_margin=m) for m in (None, 0.4, 0.95))
    assert gentle.duration > default.duration > bold.duration
    assert default.torque_margin is None and gentle.torque_margin == 0.4
    for phase, tr in zip(plan.phases, gentle.trajectories):
        if moves(phase):
            assert peak_load(tr, for_phase(plan.model, plan.tool, phase)) <= 0.4 / DEFAULT_MARGIN + 1e-6
    bold.verify()  # over the default margin, within its own
    loads = [c.peak_load for c in bold.verify().checks if c.peak_load is not None]
    assert max(loads) > 0.9  # checked against 0.95 of the line, and it uses it
    for method, margin, text in (("toppra", 0.5, "only toppra-torque"),
                                 ("toppra-torque", 1.5, r"must be in \(0, 1\]")):
        with pytest.raises(InputError, match=text):
            plan.time(method, torque_margin=margin)
