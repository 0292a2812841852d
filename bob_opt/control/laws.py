"""The control laws the executor runs, one class per law behind one protocol.

:func:`bob_opt.control.executor.execute` owns the cycle (read, check, monitor, record,
stop); a :class:`ControlLaw` says what to command each cycle:

* :class:`VelocityPID` -- the feedforward velocity PID (velocity mode; the default);
* :class:`PositionStream` -- the baseline: q_des streamed as goal positions (position mode);
* :class:`ComputedTorqueLaw` -- Goal Current from :class:`~bob_opt.control.
  computed_torque.ComputedTorque` (current mode).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

import numpy as np

if TYPE_CHECKING:
    from bob_opt.control.computed_torque import ComputedTorque
    from bob_opt.control.executor import PIDGains
    from bob_opt.hardware.config import BusState
    from bob_opt.hardware.interface import Bus
    from bob_opt.timing.trajectory import Trajectory


class ControlLaw(Protocol):
    """What the executor commands each cycle of one trajectory."""

    def begin(self, bus: Bus, traj: Trajectory, error: np.ndarray) -> None:
        """Before the first cycle: the start's tracking error ``error`` [rad]."""

    def command(self, bus: Bus, traj: Trajectory, t: float, dt: float,
                state: BusState, q_des: np.ndarray, v_ff: np.ndarray,
                error: np.ndarray) -> np.ndarray:
        """Write this cycle's command for time ``t`` [s] (``dt`` since the last) from
        ``state``; returns what the record keeps as ``v_cmd`` (rad/s, or N m)."""
        ...

    def end(self, bus: Bus, traj: Trajectory) -> None:
        """After a trajectory that ended well: leave the arm as the next phase needs it."""


def _clip(x: np.ndarray, lo, hi) -> np.ndarray:
    """np.clip's values (NaN stays NaN) at a fifth of its per-call cost, every cycle."""
    return np.minimum(np.maximum(x, lo), hi)


class VelocityPID:
    """v_cmd = v_ff + Kp e + Ki ∫e + Kd ė, the integral clamped and v_cmd within the
    servos' velocity limit; on a stale state (the bus holding the last good one in) the
    feedforward alone, the integral frozen."""

    def __init__(self, gains: PIDGains, velocity_limit: np.ndarray) -> None:
        self.kp, self.ki, self.kd = (np.asarray(x, dtype=float) for x in (gains.kp, gains.ki, gains.kd))
        self.i_lim = np.asarray(gains.integral_limit, dtype=float)
        self.v_lim = velocity_limit
        self.integral = np.zeros(len(self.kp))
        self.e_prev = np.zeros(len(self.kp))
        self._kp, self._ki, self._kd, self._i_lim = (
            x.tolist() for x in (self.kp, self.ki, self.kd, self.i_lim))
        self._v_lim = np.broadcast_to(np.asarray(velocity_limit, dtype=float),
                                      self.kp.shape).tolist()

    def begin(self, bus: Bus, traj: Trajectory, error: np.ndarray) -> None:
        self.integral = np.zeros(traj.n_joints)
        self.e_prev = error

    def command(self, bus: Bus, traj: Trajectory, t: float, dt: float,
                state: BusState, q_des: np.ndarray, v_ff: np.ndarray,
                error: np.ndarray) -> np.ndarray:
        if state.stale:
            # Feedback on held-in data would only wind up: follow the plan open-loop.
            v_cmd = _clip(v_ff, -self.v_lim, self.v_lim)
        else:
            # numpy's elementwise arithmetic and clip, term by term in the same order, in
            # Python floats: the same values, without numpy's per-call costs (4 joints)
            integral, v = [], []
            for ff, e, e0, i, kp, ki, kd, i_lim, v_lim in zip(
                    v_ff.tolist(), error.tolist(), self.e_prev.tolist(), self.integral.tolist(),
                    self._kp, self._ki, self._kd, self._i_lim, self._v_lim):
                i = min(max(i + e * dt, -i_lim), i_lim)
                integral.append(i)
                v.append(min(max(ff + kp * e + ki * i + kd * (e - e0) / dt, -v_lim), v_lim))
            self.integral, v_cmd = np.array(integral), np.array(v)
        bus.write_velocities(v_cmd)
        self.e_prev = error
        return v_cmd

    def end(self, bus: Bus, traj: Trajectory) -> None:
        bus.stop()


class PositionStream:
    """The baseline: q_des streamed as Goal Position (the joints in position mode); the
    record's ``v_cmd`` is the feedforward."""

    def begin(self, bus: Bus, traj: Trajectory, error: np.ndarray) -> None:
        pass

    def command(self, bus: Bus, traj: Trajectory, t: float, dt: float,
                state: BusState, q_des: np.ndarray, v_ff: np.ndarray,
                error: np.ndarray) -> np.ndarray:
        bus.write_positions(q_des)
        return v_ff

    def end(self, bus: Bus, traj: Trajectory) -> None:
        bus.stop()


class ComputedTorqueLaw:
    """Goal Current from ``controller`` (the joints in current mode); the record's
    ``v_cmd`` is the torque [N m]. The stop holds the arm weightless, and so does a
    phase that ends well (at its end, for the next phase)."""

    def __init__(self, controller: ComputedTorque) -> None:
        self.controller = controller

    def begin(self, bus: Bus, traj: Trajectory, error: np.ndarray) -> None:
        bus.hold_currents = self.controller.hold

    def command(self, bus: Bus, traj: Trajectory, t: float, dt: float,
                state: BusState, q_des: np.ndarray, v_ff: np.ndarray,
                error: np.ndarray) -> np.ndarray:
        # On a stale state the feedback would act on old data: feedforward only.
        q_m, v_m = (q_des, traj.velocity(t)) if state.stale else (state.q, state.v)
        torque = self.controller.torque(q_m, v_m, q_des, traj.velocity(t), traj.acceleration(t),
                                        None if state.stale else t)
        bus.write_currents(self.controller.currents(torque))
        return torque

    def end(self, bus: Bus, traj: Trajectory) -> None:
        bus.write_currents(self.controller.hold(traj.position(traj.duration)))
