"""The executor against the Bus protocol alone: a bus in memory (a joint that moves at
the commanded velocity, a clock that steps 2 ms per read) drives each control law, so
the loop needs nothing of DynamixelBus beyond the protocol. Exact: no process, no clock
but its own."""

from __future__ import annotations

from typing import Callable

import numpy as np
import pytest

from bob_opt.control.computed_torque import ComputedTorque
from bob_opt.control.executor import ExecutorConfig, execute
from bob_opt.control.laws import ComputedTorqueLaw, PositionStream, VelocityPID
from bob_opt.errors import TrackingError
from bob_opt.hardware.config import BusState, StopReport
from bob_opt.hardware.interface import Bus
from bob_opt.model.arm_model import default_model
from bob_opt.physics.dynamics import ArmDynamics
from bob_opt.timing import time_path
from bob_opt.timing.trajectory import hold

MODEL = default_model()
DT = 0.002


class StepClock:
    simulated = True

    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        return self.t

    def sleep(self, seconds: float) -> None:
        self.t += seconds


class MemoryBus:
    """Joints that follow Goal Velocity exactly (or Goal Position at once); currents are
    only recorded. What was commanded, in order, is kept."""

    def __init__(self, q0) -> None:
        self.model, self.clock = MODEL, StepClock()
        self.hold_currents: Callable[[np.ndarray], np.ndarray] | None = None
        self.q, self.v = np.array(q0, dtype=float), np.zeros(4)
        self.commands: list[tuple[str, np.ndarray]] = []
        self.stops = 0

    def read_state(self) -> BusState:
        self.q = self.q + self.v * DT
        self.clock.t += DT
        return BusState(self.q.copy(), self.v.copy(), self.clock.t, False)

    def write_velocities(self, v) -> None:
        self.v = np.asarray(v, dtype=float).copy()
        self.commands.append(("velocity", self.v))

    def write_positions(self, q) -> None:
        self.q, self.v = np.asarray(q, dtype=float).copy(), np.zeros(4)
        self.commands.append(("position", self.q))

    def write_currents(self, amps) -> None:
        self.commands.append(("current", np.asarray(amps, dtype=float)))

    def write_gripper(self, position: float) -> None:
        self.commands.append(("gripper", np.array([position])))

    def read_gripper(self) -> tuple[float, float]:
        return 0.0, 0.0

    def arm_watchdog(self) -> None:
        pass

    def stop(self) -> StopReport:
        self.v, self.stops = np.zeros(4), self.stops + 1
        return StopReport(2, {j.servo_id: 0 for j in MODEL.joints})


TRAJ = time_path(np.array([[0.0, -0.5, 0.3, 0.2], [0.4, -0.2, 0.1, 0.5]]), "toppra")


def _bus() -> Bus:
    return MemoryBus(TRAJ.position(0.0))  # (mypy checks it against the protocol: test_api)


def test_the_velocity_pid_tracks_a_perfect_joint_and_stops_it():
    bus = _bus()
    rec = execute(bus, TRAJ, ExecutorConfig())
    assert bus.stops == 1 and {kind for kind, _ in bus.commands} == {"velocity"}
    assert np.abs(rec.e).max() < 0.01  # the feedforward's lead only
    assert np.abs(bus.q - TRAJ.position(TRAJ.duration)).max() <= ExecutorConfig().goal_tolerance


def test_position_streaming_sends_the_trajectory_itself():
    bus = _bus()
    rec = execute(bus, TRAJ, law=PositionStream())
    sent = np.array([c for kind, c in bus.commands if kind == "position"])
    np.testing.assert_allclose(sent, rec.q_des)
    assert bus.stops == 1


def test_computed_torque_holds_the_arm_weightless_at_the_end_instead_of_stopping():
    bus = MemoryBus(TRAJ.position(0.0))
    controller = ComputedTorque(ArmDynamics(MODEL))
    with pytest.raises(TrackingError) as exc:  # currents do not move this bus: the path breaks
        execute(bus, TRAJ, law=ComputedTorqueLaw(controller))
    assert exc.value.kind == "path" and bus.stops == 1 and bus.hold_currents is not None
    still = hold(TRAJ.position(0.0), 0.2)  # standing still: a weightless hold does it
    bus = MemoryBus(still.position(0.0))
    execute(bus, still, law=ComputedTorqueLaw(controller))
    kind, last = bus.commands[-1]
    assert kind == "current" and bus.stops == 0
    np.testing.assert_allclose(last, controller.hold(still.position(still.duration)))


def test_the_pid_law_keeps_its_own_state_between_cycles():
    law = VelocityPID(ExecutorConfig().gains, MODEL.velocity_limit)
    bus = _bus()
    execute(bus, TRAJ, law=law)
    assert np.abs(law.integral).max() > 0.0  # it integrated the lag
