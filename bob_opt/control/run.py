"""Executing a verified plan: every phase on the arm, with a record for every outcome.

The arm is the emulated one (started for the run, in simulated time unless real time is
asked for) or a real one, given as an open :class:`~bob_opt.hardware.bus.DynamixelBus`
or a port. Whatever happens -- a fault, a collision risk, Ctrl-C -- the arm is commanded
to rest, the phase that failed keeps its record up to its last cycle, and the result
says which phase it was.
"""

from __future__ import annotations

import contextlib
import gc
import time
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Callable

import numpy as np

from bob_opt.control.modes import MONITOR_MARGIN, joint_mode
from bob_opt.errors import BobError, ExecutionError, InputError, Interrupted, TrackingError
from bob_opt.hardware import control_table as ct
from bob_opt.physics.mjcf import JAW_TRAVEL

if TYPE_CHECKING:  # the stages before's values, for their types
    from bob_opt.planning.plan import Plan
    from bob_opt.verify.plan import VerifiedPlan

#: A grasp whose fingers end closer than this [m] closed on nothing.
EMPTY_GRASP = 0.002

#: [m] A grasp holds its object when the fingers stop this close to its width (a grasp
#: closes to 2 mm under the width: an empty one ends there).
GRASP_WIDTH_TOLERANCE = 0.0015
#: [m] The pen gripper's jaws hold something when they stop this far short of their end
#: stops (a pen stops them after its play, 0.5 mm; nothing, at the stops).
JAW_MARGIN = 0.001
#: The share of the gripper's Current Limit a grip draws, at least (an empty grasp draws
#: next to nothing once the fingers stop).
GRIP_CURRENT = 0.5
#: [s] on the emulated arm's clock after the last phase, before the physics is read.
SETTLE = 0.5


@dataclass(frozen=True, eq=False)
class Run:
    """What happened on the arm, for the verified plan it ran.

    Attributes:
        records: One ExecutionRecord per executed phase, the failed one included (up to
            its last control cycle).
        faults: The fault's message, if any.
        outcome: How the motion ended: ``"ok"``, ``"fault"`` or ``"interrupted"``
            (``"planned"``: not run). The run's status as judged is the report's
            (:attr:`bob_opt.api.Run.status`).
        fault_phase: (1-based index, name) of the phase that failed, or None.
        clock: ``"simulated"`` (the emulated arm's clock), ``"real"`` or ``""`` (not run).
        motion_time: Bus-clock seconds from the first phase's start to the last's end.
        wall_time: Wall-clock seconds the same took.
        grasps: Per grasp: phase name, finger opening [m] and gripper current [A].
        monitors: Per executed phase: the least measured clearance [m] and the largest
            tip deviation [m] the monitor saw.
        observed: On the emulated arm, the physics at the end of each executed phase:
            ``[(phase index, {object: pose 4x4})]``; ``physics`` at the end of the run,
            once things have settled (objects, where the pen touched the board, the
            buzzer loop against the wire). None on a real arm.
        stage: Where the run ended: ``"start-up"`` (before the first phase began: the
            port, the servos' settings, the start pose), ``"moving"`` (in a phase) or
            ``"done"``; ``""`` when not run.
        stop: The last stop's read-back (:class:`~bob_opt.hardware.config.StopReport`
            as a dict: zero writes sent, each joint's Goal Velocity read back, whether
            all read 0), or None if no stop was sent.
        plant: On the emulated arm, the physics it ran on where that was not the arm
            model's (:meth:`bob_opt.emulator.plant.Plant.to_dict`), else None.
        fault_kind: The fault's kind, for counting faults: the error's class, with a
            :class:`~bob_opt.errors.TrackingError`'s kind (``"TrackingError:goal"``), or
            ``"interrupted"``; None without a fault.
    """

    verified: VerifiedPlan | None
    records: list
    faults: list[str]
    outcome: str
    executed: bool
    clock: str = ""
    motion_time: float = 0.0
    wall_time: float = 0.0
    fault_phase: tuple[int, str] | None = None
    grasps: list | None = None
    monitors: list | None = None
    observed: list | None = None
    physics: dict | None = None
    stage: str = ""
    stop: dict | None = None
    plant: dict | None = None
    fault_kind: str | None = None

    @property
    def realtime_factor(self) -> float | None:
        """Bus-clock seconds per wall-clock second (1 on a real port)."""
        return self.motion_time / self.wall_time if self.wall_time > 0 else None

    @property
    def plan(self) -> Plan | None:
        return self.verified.plan if self.verified is not None else None


def gripper_schedule(phase, traj) -> Callable[[float], float]:
    """The gripper servo goal [rad] over the phase: constant, or (buzzer) per via."""
    from bob_opt.timing.plan import via_schedule

    servo = phase.servo
    if servo is None:
        goal = float(phase.gripper)
        return lambda t: goal
    return via_schedule(traj, servo)


def _monitor(phase, traj, check, margin: float):
    from bob_opt.control.monitor import ClearanceMonitor
    from bob_opt.timing.plan import via_schedule

    planned = check.swept.min_clearance if check is not None and check.swept is not None else np.inf
    # (without a schedule, the world's own loop angle stands, as in verification)
    loop = via_schedule(traj, phase.loop) if phase.loop is not None and phase.kind != "hold" else None
    return ClearanceMonitor(phase.world, traj, planned, margin=margin, loop=loop)


#: How a long stage reports progress: a callable taking one line, True (a line on
#: stderr, "bob_opt: ..."), or False (silent).
Progress = Callable[[str], None] | bool


def progress_callback(progress: Progress) -> Callable[[str], None]:
    """``progress`` as a callable (see :data:`Progress`)."""
    if callable(progress):
        return progress
    if progress:
        import sys

        return lambda text: print(f"bob_opt: {text}", file=sys.stderr, flush=True)
    return lambda text: None


@dataclass(frozen=True)
class RunConfig:
    """How a verified plan runs on the arm: the one home of a run's settings
    (:func:`execute_plan`; the API's ``verified.execute(**settings)`` and ``bob run``'s
    options make one).

    Attributes:
        baud: The bus rate [bit/s].
        realtime: The emulated arm against the wall clock instead of its simulated clock.
        configure: Write servo settings that do not match the model (real arm).
        margin: The clearance monitor's margin [m].
        controller: ``"velocity-pid"`` (the joints in velocity mode) or
            ``"computed-torque"`` (current mode; :mod:`bob_opt.control.computed_torque`
            with each phase's dynamics, the held object included). An open ``bus`` must
            already be in the matching mode.
        plant: The emulated arm's physics where it is not the arm model
            (:mod:`bob_opt.emulator.plant`): a seed to draw one, a ``Plant``, or None.
            The plan and the controller keep the model. Not with a port or a bus.
        velocity_gains: The joints' Velocity P and I Gain to write at start-up
            (:attr:`bob_opt.hardware.config.BusConfig.velocity_gains`; not with a bus).
    """

    baud: int = ct.DEFAULT_BAUD
    realtime: bool = False
    configure: bool = False
    margin: float = MONITOR_MARGIN
    controller: str = "velocity-pid"
    plant: object = None
    velocity_gains: tuple[int, int] | None = None

    def __post_init__(self) -> None:
        joint_mode(self.controller)  # a known controller, or its InputError
        if not (isinstance(self.baud, int) and self.baud > 0):
            raise InputError("baud", f"must be a positive integer [bit/s], got {self.baud!r}")
        if not 0.0 <= self.margin <= 0.05:
            raise InputError("margin", f"must be within 0..0.05 m, got {self.margin!r}")

    @classmethod
    def of(cls, settings: dict) -> RunConfig:
        """From keyword settings, an unknown one an :class:`InputError` naming it."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(settings) - known)
        if unknown:
            raise InputError(unknown[0], f"not a run setting; the settings are "
                                         f"{', '.join(sorted(known))}")
        return cls(**settings)


def execute_plan(verified, port: str | None = None, config: RunConfig | None = None, *,
                 progress: Progress = True, emulator_config=None, bus=None, stop=None,
                 sink=None) -> Run:
    """Run the phases of ``verified`` (a :class:`~bob_opt.verify.plan.VerifiedPlan`) on
    ``bus`` (an open bus, left open), else on the real arm at ``port``, else on the
    emulated arm (started here; in simulated time unless ``config.realtime``), as
    ``config`` says (:class:`RunConfig`; default: its defaults). SIGINT and SIGTERM stop
    the arm and end the run ``interrupted``.

    Raises:
        BobError: at start-up, before any phase began (a port that cannot be opened, a
            servo missing or wrongly set, a hardware error latched, the arm away from
            the plan's start): nothing has moved. A fault from then on is the returned
            run's ``status``, with its record.

    Args:
        progress: Each step of the run as a line of text (opening the port, each phase
            as it starts): a callable, True (the default: on stderr) or False.
        emulator_config: The emulated arm's own configuration, instead of one made from
            the plan and ``config``.
        stop: A :class:`~bob_opt.control.stop.StopRequest` the caller's signal handlers
            set; None: SIGINT and SIGTERM are handled here while the arm moves.
        sink: The run's record as it happens (the flight recorder): ``phase(index,
            name)`` at each phase's start, ``event(kind, **fields)`` for the fault and the
            stop, and each cycle (:class:`~bob_opt.control.executor.CycleSink`).
    """
    # What exists now (the plan, the worlds, the modules: some 200 000 objects) lives
    # through the run: frozen, the collector's full passes skip it, which would otherwise
    # stall the loop for 60-80 ms once or twice a run (a real arm's missed cycles).
    gc.freeze()
    try:
        return _execute_plan(verified, port, config, progress=progress,
                             emulator_config=emulator_config, bus=bus, stop=stop, sink=sink)
    finally:
        gc.unfreeze()


def _execute_plan(verified, port, config, *, progress, emulator_config, bus, stop,
                  sink) -> Run:
    from bob_opt.control.stop import stop_on_signals
    from bob_opt.hardware.bus import BusConfig, DynamixelBus

    cfg = config or RunConfig()
    progress = progress_callback(progress)
    mode = joint_mode(cfg.controller)
    plan = verified.plan
    model = plan.model
    plant_dict = None
    if cfg.plant is not None:
        from bob_opt.emulator.plant import plant_for

        if port is not None or bus is not None or emulator_config is not None:
            raise InputError("plant", "a plant is the emulated arm's: not with a port, a bus "
                             "or an emulator_config")
        drawn = plant_for(cfg.plant, model)
        plant_dict = None if drawn is None or drawn.is_nominal else drawn.to_dict()
    emu = None
    own_bus = bus is None
    trace = _Trace()
    faults: list[str] = []
    physics = None
    status = "ok"
    fault_kind: str | None = None
    clock_kind = "real"
    start_error: BobError | None = None
    event = getattr(sink, "event", lambda kind, **fields: None)
    # Every phase's monitor, before the bus is open: the first one built compiles their
    # kernels on a machine whose numba cache is cold, which while the servos' Bus
    # Watchdog is armed would trip it.
    monitors = [_monitor(ph, traj, check, cfg.margin) for ph, traj, check
                in zip(plan.phases, verified.timed.trajectories, verified.checks)]
    with contextlib.nullcontext(stop) if stop is not None else stop_on_signals() as stop:
        try:
            if bus is None:
                if port is None:
                    from bob_opt.emulator import EmulatorConfig
                    from bob_opt.emulator.process import EmulatorProcess

                    emulated = emulator_config or EmulatorConfig(
                        baud=cfg.baud, q0=tuple(plan.phases[0].vias[0]), realtime=cfg.realtime,
                        scene=plan.scene.spec(), plant=plant_dict)
                    emu = EmulatorProcess(emulated)
                    clock_kind = "real" if emulated.realtime else "simulated"
                    bus = DynamixelBus(BusConfig(emu.port, baud=cfg.baud, latency=0.003,
                                                 velocity_gains=cfg.velocity_gains,
                                                 joint_mode=mode), model, clock=emu.clock)
                else:
                    bus = DynamixelBus(BusConfig(port, baud=cfg.baud, configure=cfg.configure,
                                                 velocity_gains=cfg.velocity_gains,
                                                 joint_mode=mode), model)
                progress(f"opening {bus.config.port} at {cfg.baud} bit/s ({clock_kind} time)")
                bus.open()
            elif bus.clock.simulated:
                clock_kind = "simulated"
            _check_start(bus, plan, mode)
            _run_phases(bus, verified, trace, stop, monitors, mode, sink, emu, progress)
            if mode == ct.MODE_CURRENT:
                bus.stop()  # from the weightless hold to rest, in velocity mode
            trace.stage = "done"
        except Interrupted as exc:
            if bus is not None and bus.is_open and bus.joint_mode == ct.MODE_CURRENT:
                bus.stop()  # between phases: still held weightless
            faults.append(str(exc))
            status, fault_kind = "interrupted", "interrupted"
        except KeyboardInterrupt:  # outside the loop: no handler was installed yet, or any more
            if bus is not None and bus.is_open:
                bus.stop()
            faults.append("interrupted (KeyboardInterrupt); the arm was commanded to rest")
            status, fault_kind = "interrupted", "interrupted"
        except BobError as exc:
            if not isinstance(exc, ExecutionError) and bus is not None and bus.is_open:
                bus.stop()
            faults.append(str(exc))
            status = "fault"
            fault_kind = type(exc).__name__ + (f":{exc.kind}" if isinstance(exc, TrackingError) else "")
            if trace.stage == "start-up":
                start_error = exc  # nothing moved: raised, once the emulator is closed
        finally:
            if faults:
                event("fault", status=status, stage=trace.stage, phase=trace.fault_phase,
                      message=faults[0])
            last_stop = bus.last_stop if bus is not None else None
            if emu is not None and emu.alive:
                try:  # let what was let go come to rest, then look (unless asked to stop)
                    if bus is not None and bus.is_open and status != "interrupted":
                        bus.clock.sleep(SETTLE)
                    physics = emu.command("physics")
                except (BobError, RuntimeError, OSError, EOFError):
                    physics = None
            if own_bus and bus is not None:
                bus.close()
                last_stop = bus.last_stop or last_stop
            if emu is not None:
                emu.close()
    stop_report = last_stop.as_dict() if last_stop is not None else None
    if stop_report is not None:
        event("stop", **stop_report)
    if start_error is not None:
        raise start_error
    return Run(verified, trace.records, faults, status, True, clock_kind, trace.motion_time,
               trace.wall_time, trace.fault_phase, trace.grasps, trace.monitors,
               trace.observed if emu is not None else None, physics, trace.stage, stop_report,
               plant_dict, fault_kind)


@dataclass
class _Trace:
    """What a run has done so far, filled in as it goes and read however it ends."""

    records: list = field(default_factory=list)
    grasps: list = field(default_factory=list)
    monitors: list = field(default_factory=list)
    observed: list = field(default_factory=list)
    fault_phase: tuple[int, str] | None = None
    stage: str = "start-up"
    motion_time: float = 0.0
    wall_time: float = 0.0


def _check_start(bus, plan, mode: int) -> None:
    """Before anything moves: the arm where the plan starts, held weightless in current
    mode, the gripper at the first phase's goal."""
    state = bus.read_state()
    err = np.abs(state.q - plan.phases[0].vias[0]).max()
    if err > 0.05:
        raise ExecutionError(f"the arm is {err:.3f} rad from the planned start; re-plan "
                             f"from its current position")
    if mode == ct.MODE_CURRENT:  # hold it weightless from the first cycle on
        bus.hold_currents = _controller(plan, plan.phases[0]).hold
        bus.write_currents(bus.hold_currents(state.q))
    bus.write_gripper(plan.phases[0].gripper)


def _run_phases(bus, verified, trace: _Trace, stop, monitors: list, mode: int, sink, emu,
                progress: Callable[[str], None]) -> None:
    """Each phase in turn (the executor with the phase's monitor, its grasp check), into
    ``trace``; a fault is raised with what it did recorded."""
    from bob_opt.control import execute

    plan = verified.plan
    clock = bus.clock
    t_begin, wall_begin = clock.now(), time.perf_counter()
    trajectories = verified.timed.trajectories
    for k, (ph, traj, monitor) in enumerate(zip(plan.phases, trajectories, monitors)):
        if stop.requested:
            raise Interrupted(f"interrupted ({stop.reason}) before {ph.name!r}; the arm "
                              f"was commanded to rest")
        progress(f"[{k + 1}/{len(plan.phases)}] {ph.name} ({traj.duration:.2f} s)")
        trace.stage = "moving"
        if sink is not None:
            sink.phase(k, ph.name)
        try:
            rec = execute(bus, traj, gripper=gripper_schedule(ph, traj), stop=stop,
                          monitor=monitor, computed_torque=(_controller(plan, ph) if
                                                            mode == ct.MODE_CURRENT else None),
                          sink=sink)
        except ExecutionError as exc:
            trace.fault_phase = (k + 1, ph.name)
            if exc.record is not None:
                trace.records.append(exc.record)
            raise
        finally:
            trace.monitors.append({"phase": ph.name, "min_clearance_m": monitor.min_clearance,
                                   "max_tip_deviation_m": monitor.max_tip_deviation})
            trace.motion_time = clock.now() - t_begin
            trace.wall_time = time.perf_counter() - wall_begin
        trace.records.append(rec)
        if emu is not None:  # what a camera would see at the phase's end
            trace.observed.append((k, emu.command("physics")["objects"]))
        if ph.event and ph.event[0] == "grasp":
            try:
                trace.grasps.append(check_grasp(bus, ph))
            except ExecutionError:
                trace.fault_phase = (k + 1, ph.name)
                raise


def _controller(plan, phase):
    from bob_opt.control.computed_torque import ComputedTorque
    from bob_opt.physics.dynamics import for_phase

    return ComputedTorque(for_phase(plan.model, plan.tool, phase))


def check_grasp(bus, phase) -> dict:
    """After a grasp: the fingers' opening and the gripper's current, read from the
    servo (so it works the same on a real arm). Holding the object means the fingers
    stopped on it -- the opening within :data:`GRASP_WIDTH_TOLERANCE` of its width --
    and the servo pushes: at least :data:`GRIP_CURRENT` of its Current Limit. Anything
    else is a :class:`GraspError` naming the object, raised before the lift."""
    from bob_opt.errors import GraspError

    position, current = bus.read_gripper()
    gripper = bus.model.gripper
    opening = gripper.opening_for_position(position)
    _, width, _ = phase.event
    name = phase.held.name if phase.held is not None else "the object"
    least = GRIP_CURRENT * gripper.current_limit
    if "finger_left" in getattr(phase.world, "body_names", ()):  # fingers: they stop on it
        why = ("closed on nothing" if opening < EMPTY_GRASP else
               f"is not on {name}" if abs(opening - width) > GRASP_WIDTH_TOLERANCE else
               f"does not grip {name}" if abs(current) < least else None)
        seen = f"the fingers are {opening * 1000:.1f} mm apart for {name}'s {width * 1000:.1f} mm"
    else:  # the pen gripper's jaws, of short travel: short of their end stops
        travel = gripper.rack * abs(gripper.open_position - position)
        why = ("closed its jaws on nothing" if travel > JAW_TRAVEL - JAW_MARGIN else
               f"does not grip {name}" if abs(current) < least else None)
        seen = (f"the jaws closed {travel * 1000:.1f} mm of their {JAW_TRAVEL * 1000:.0f} mm on "
                f"{name}'s {width * 1000:.1f} mm")
    if why is not None:
        bus.stop()
        raise GraspError(f"{phase.name}: the gripper {why}: {seen}, drawing {abs(current):.2f} A "
                         f"(a grip draws at least {least:.2f} A); stopped the arm before the lift",
                         opening, current)
    return {"phase": phase.name, "object": name, "opening_m": opening, "current_a": current,
            "width_m": width}
