"""The feedforward velocity PID executor (the BOB report's section 2.5), with monitoring.

Per joint, at the loop's own rate:

    v_cmd = v_ff(t + lead) + Kp e + Ki integral(e) + Kd de/dt,   e = q_des(t) - q_measured

(the lead, 20 ms by default, makes up for the servo's own velocity-loop lag)
with the integral clamped (anti-windup) and v_cmd clamped to the velocity limit. One
cycle is one sync read and one sync write; the gripper is commanded by position, only
when its goal changes. While the bus holds the last good state in for failed reads
(at most its hold window), only the feedforward is commanded and the integral is frozen.

Monitoring, as ros2_control's joint trajectory controller and MoveIt's execution
manager do it:

* start-state tolerance: refuse to start (no motion commanded) when the arm is more than
  ``start_tolerance`` from the trajectory's first point;
* path tolerance: stop and raise :class:`TrackingError` when any |e| exceeds it;
* goal tolerance: after the end, |e| must fall below it within ``settle_time``;
* execution time limit: 1.1 x duration + 0.5 s;
* a cycle longer than the Bus Watchdog is a fault: the servos have stopped by themselves;
* a ``monitor`` (the phase's clearance, :mod:`.monitor`) may stop the motion;
* a :class:`~bob_opt.control.stop.StopRequest` (Ctrl-C) stops it between transactions.

Time is the bus's clock (``bus.clock``): the wall clock on a real port, the emulated
arm's simulated clock on the emulator. Cycles longer than :data:`OVERRUN` are counted.

Every cycle is recorded (t, q_des, q, v_ff, v_cmd, e) for the report. Any error stops
the arm (all goal velocities 0) before it propagates.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Protocol

import numpy as np

from bob_opt.control.laws import ComputedTorqueLaw, ControlLaw, PositionStream, VelocityPID
from bob_opt.control.stop import StopRequest
from bob_opt.errors import Interrupted, TrackingError
from bob_opt.hardware.interface import Bus
from bob_opt.timing.trajectory import Trajectory

#: A control cycle longer than this [s] is an overrun (counted, reported).
OVERRUN = 0.005


@dataclass(frozen=True)
class PIDGains:
    """Per-joint gains: Kp [1/s], Ki [1/s^2], Kd [-], integral clamp [rad s]."""

    kp: tuple[float, ...] = (30.0, 30.0, 30.0, 30.0)
    ki: tuple[float, ...] = (100.0, 100.0, 100.0, 100.0)
    kd: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
    integral_limit: tuple[float, ...] = (0.02, 0.02, 0.02, 0.02)


@dataclass(frozen=True)
class ExecutorConfig:
    """Executor settings. Angles [rad], times [s].

    Attributes:
        gains: PID gains.
        feedforward: Add the trajectory's velocity (off for a feedback-only baseline).
        start_tolerance, path_tolerance, goal_tolerance, settle_time: see the module doc.
        time_factor, time_margin: the execution time limit is factor x duration + margin.
        lead: The feedforward velocity is taken this far [s] ahead on the trajectory, to
            make up for the servo's own velocity loop, which answers a change of goal
            velocity in about 20 ms (on the emulated arm this cut the reference move's
            RMS error from 0.26 to 0.06 deg). The error term uses the present time.
    """

    gains: PIDGains = field(default_factory=PIDGains)
    feedforward: bool = True
    start_tolerance: float = 0.05
    path_tolerance: float = 0.15
    goal_tolerance: float = 0.02
    settle_time: float = 0.4
    time_factor: float = 1.1
    time_margin: float = 0.5
    lead: float = 0.02


@dataclass
class ExecutionRecord:
    """Every control cycle of one execution; arrays have one row per cycle.

    ``t`` [s] is the trajectory's time of each cycle; ``start`` the bus clock's time at
    the trajectory's t = 0, so ``start + t`` is on the bus clock. ``v`` [rad/s] is each
    cycle's Present Velocity, ``current`` [A] its Present Current where the bus reads
    it (:attr:`bob_opt.hardware.config.BusConfig.read_current`), else None; on a stale
    cycle both are the last good read's."""

    t: np.ndarray
    q_des: np.ndarray
    q: np.ndarray
    v_ff: np.ndarray
    v_cmd: np.ndarray
    e: np.ndarray
    stale: np.ndarray
    gripper: np.ndarray
    duration: float
    start: float = 0.0
    v: np.ndarray | None = None
    current: np.ndarray | None = None

    @property
    def overruns(self) -> int:
        """Control cycles longer than :data:`OVERRUN`."""
        return int((np.diff(self.t) > OVERRUN).sum()) if len(self.t) > 1 else 0

    @property
    def loop_rate(self) -> float:
        """Mean control-loop rate [Hz]."""
        return float((len(self.t) - 1) / (self.t[-1] - self.t[0])) if len(self.t) > 1 else 0.0

    def tracking(self, until: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Per-joint RMS and max |e| [rad] while the trajectory runs (t <= duration)."""
        end = self.duration if until is None else until
        mask = self.t <= end
        e = self.e[mask] if mask.any() else self.e
        return np.sqrt((e**2).mean(axis=0)), np.abs(e).max(axis=0)


class CycleSink(Protocol):
    """Where each control cycle goes as it happens (the flight recorder,
    :class:`bob_opt.report.record.FlightRecorder`): ``start(t0)`` once the trajectory's
    clock starts at bus time ``t0``, then ``cycle(row)`` per cycle, row as recorded
    (t, q_des, q, v_ff, v_cmd, e, stale, gripper), and ``flush()`` once the trajectory
    has ended, so that what it buffered is written while its phase is still the one
    that failed. Any may raise (a full disk): the arm is stopped as for any fault."""

    def start(self, t0: float) -> None: ...

    def cycle(self, row: tuple) -> None: ...

    def flush(self) -> None: ...


class _Recorder:
    def __init__(self, sink: CycleSink | None = None) -> None:
        self.rows: list[tuple] = []
        self.measured: list[tuple] = []
        self.sink = sink

    def started(self, t0: float) -> None:
        if self.sink is not None:
            self.sink.start(t0)

    def add(self, *row) -> None:
        self.rows.append(row)
        if self.sink is not None:
            self.sink.cycle(row)

    def finished(self) -> None:
        if self.sink is not None:
            self.sink.flush()

    def build(self, duration: float, n: int, start: float) -> ExecutionRecord:
        if not self.rows:
            empty = np.zeros((0, n))
            return ExecutionRecord(np.zeros(0), empty, empty, empty, empty, empty,
                                   np.zeros(0, bool), np.zeros(0), duration, start)
        cols = list(zip(*self.rows))
        v = current = None
        if len(self.measured) == len(self.rows):
            v = _rows([m[0] for m in self.measured])
            if all(m[1] is not None for m in self.measured):
                current = _rows([m[1] for m in self.measured])
        return ExecutionRecord(np.array(cols[0]), _rows(cols[1]), _rows(cols[2]),
                               _rows(cols[3]), _rows(cols[4]), _rows(cols[5]),
                               np.array(cols[6], dtype=bool), np.array(cols[7]), duration,
                               start, v, current)


def _rows(values) -> np.ndarray:
    """One array of the cycles' per-joint arrays (np.array's result, many times sooner)."""
    return np.stack(values) if isinstance(values[0], np.ndarray) else np.array(values)


def execute(bus: Bus, traj: Trajectory, config: ExecutorConfig | None = None,
            gripper: Callable[[float], float] | None = None,
            position_mode: bool = False, stop: StopRequest | None = None,
            monitor: Callable[[float, np.ndarray], None] | None = None,
            computed_torque=None, sink: CycleSink | None = None,
            law: ControlLaw | None = None) -> ExecutionRecord:
    """Run ``traj`` on ``bus`` (a :class:`~bob_opt.hardware.interface.Bus`: a
    :class:`~bob_opt.hardware.bus.DynamixelBus`).

    Args:
        gripper: Gripper goal position [rad] as a function of time [s], or None.
        position_mode: Baseline: stream q_des as goal positions instead (the joints must
            be in position mode); the PID is unused.
        stop: Checked every cycle; when it is requested the arm is stopped and
            :class:`Interrupted` raised.
        monitor: Called every cycle with (t [s], measured q [rad]) once the state is
            fresh; raises (e.g. :class:`CollisionRisk`) to stop the motion.
        computed_torque: A :class:`~bob_opt.control.computed_torque.ComputedTorque`:
            command Goal Current from it instead of the velocity PID (the joints must be
            in current mode); the record's ``v_cmd`` is then the torque [N m]. Monitored
            the same way; the stop holds the arm weightless (``bus.hold_currents``).
        sink: Each cycle, as it is recorded (:class:`CycleSink`): the run's record on
            disk while the arm moves.
        law: The control law (:mod:`bob_opt.control.laws`); None: from ``computed_torque``
            and ``position_mode``, else the velocity PID of ``config.gains``.

    Raises:
        TrackingError: start, path, goal or time tolerance broken, or the host stalled
            longer than the Bus Watchdog (the servos stopped by themselves).
        BusError, HardwareError: from the bus. Interrupted: ``stop`` was requested.

    Every way out of the motion -- these errors, KeyboardInterrupt, anything else --
    goes through ``bus.stop()`` (all goal velocities 0, read back), and the exception
    carries the record up to the last cycle as ``record``. A computed-torque phase that
    ends well leaves the arm held weightless at its end, for the next phase; the caller
    stops the bus when the run is over.
    """
    cfg = config or ExecutorConfig()
    if law is None:
        law = (ComputedTorqueLaw(computed_torque) if computed_torque is not None else
               PositionStream() if position_mode else
               VelocityPID(cfg.gains, bus.model.velocity_limit))
    n = traj.n_joints
    duration = traj.duration
    time_limit = cfg.time_factor * duration + cfg.time_margin
    rec = _Recorder(sink)
    clock = bus.clock
    t0 = clock.now()
    try:
        state = bus.read_state()
        start_err = traj.position(0.0) - state.q
        worst = int(np.argmax(np.abs(start_err)))
        if abs(start_err[worst]) > cfg.start_tolerance:
            raise TrackingError(
                f"refusing to start: joint {worst + 1} is {start_err[worst]:+.3f} rad from the "
                f"trajectory's first point (start tolerance {cfg.start_tolerance} rad)",
                "start", worst + 1, float(start_err[worst]))
        law.begin(bus, traj, start_err)
        bus.arm_watchdog()  # every servo armed and read back before streaming
        t0 = clock.now()
        rec.started(t0)
        t_prev = 0.0
        while True:
            if stop is not None and stop.requested:
                raise Interrupted(f"interrupted ({stop.reason}) at t = {t_prev:.3f} s; the arm "
                                  f"was commanded to rest")
            # every cycle, the first included: after a host stall longer than the Bus
            # Watchdog the servos' registers say whether they still obey (WatchdogTripped)
            state = bus.read_state()
            t = state.t - t0
            dt = max(t - t_prev, 1e-4)
            q_des = traj.position(t)
            v_ff = traj.velocity(t + cfg.lead) if cfg.feedforward else np.zeros(n)
            e = q_des - state.q
            size = np.abs(e)
            worst = int(size.argmax())
            # (a stale state is the last good one standing in: its error says nothing
            # new, and the bus names the lost replies once the hold window is over)
            if abs(e[worst]) > cfg.path_tolerance and not state.stale:
                raise TrackingError(
                    f"joint {worst + 1} left the path tolerance at t = {t:.3f} s: error "
                    f"{e[worst]:+.3f} rad (tolerance {cfg.path_tolerance} rad)",
                    "path", worst + 1, float(e[worst]))
            if monitor is not None and not state.stale:
                monitor(t, state.q)
            v_cmd = law.command(bus, traj, t, dt, state, q_des, v_ff, e)
            g_pos = np.nan
            if gripper is not None:
                g_pos = float(gripper(t))
                bus.write_gripper(g_pos)
            rec.add(t, q_des, state.q, v_ff, v_cmd, e, state.stale, g_pos)
            rec.measured.append((state.v, state.current))
            t_prev = t
            if t >= duration:
                if size[worst] <= cfg.goal_tolerance:
                    break
                if t > duration + cfg.settle_time:
                    raise TrackingError(
                        f"joint {worst + 1} did not settle within {cfg.settle_time} s of the "
                        f"end: error {e[worst]:+.4f} rad (goal tolerance {cfg.goal_tolerance} rad)",
                        "goal", worst + 1, float(e[worst]))
            if t > time_limit:
                raise TrackingError(f"execution exceeded its time limit of {time_limit:.2f} s",
                                    "time")
        rec.finished()
    except BaseException as exc:
        try:
            setattr(exc, "record", rec.build(duration, n, t0))  # KeyboardInterrupt's too
        except AttributeError:  # an exception type that takes no attributes
            pass
        try:
            bus.stop()
        except KeyboardInterrupt:
            pass  # a second interrupt, during the stop: the stop went on; raise the first
        raise
    law.end(bus, traj)  # (computed torque: held weightless where it should be, for the next phase)
    return rec.build(duration, n, t0)
