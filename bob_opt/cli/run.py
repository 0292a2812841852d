"""``bob run``: task file -> plan -> timed -> verified -> run on the arm -> report."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import sys
from pathlib import Path

from bob_opt import _precompile
from bob_opt.cli.common import add_velocity_gains, velocity_gains
from bob_opt.errors import EXIT_EXECUTION, EXIT_INTERRUPTED, EXIT_OUT_OF_TOLERANCE, BobError, InputError
from bob_opt.hardware.control_table import DEFAULT_BAUD


def add_parser(sub) -> None:
    """The subcommand's arguments, on ``sub`` (the ``bob`` parser's subparsers)."""
    from bob_opt.control.modes import CONTROLLERS, MONITOR_MARGIN

    run = sub.add_parser("run", help="plan, verify, execute and report a task file (tasks/*.toml)")
    run.add_argument("task", type=Path, help="the task file (TOML), e.g. tasks/pick_and_place.toml")
    run.add_argument("--timing", default=None, help="quintic-linear | quintic-velocity | "
                     "quintic-acceleration | toppra | toppra-torque | toppra-jerk | topp3 | ruckig "
                     "(default: the file's, else toppra)")
    run.add_argument("--torque-margin", type=float, default=None, metavar="SHARE",
                     help="with --timing toppra-torque: the share of the servos' speed-torque "
                     "line the timing may use, in (0, 1] (default 0.7)")
    run.add_argument("--port", default=None, help="serial device of the real arm "
                     "(default: the emulated arm)")
    run.add_argument("--baud", type=int, default=DEFAULT_BAUD,
                     help=f"bus rate [bit/s] with --port (default {DEFAULT_BAUD})")
    run.add_argument("--realtime", action="store_true", help="run the emulated arm against "
                     "the wall clock instead of its simulated clock (to measure the loop)")
    run.add_argument("--plan-only", action="store_true", help="plan and verify, do not move")
    run.add_argument("--plant", type=int, default=None, metavar="SEED",
                     help="run on an emulated arm whose masses, friction, motors and encoders "
                     "are drawn around the arm model's from SEED (an integer >= 0; the plan and "
                     "the controller keep the model; the drawn values go into report.json)")
    run.add_argument("--backlash", type=float, default=None, metavar="DEG",
                     help="with --plant: give its gears play too, drawn per joint up to DEG "
                     "degrees (e.g. 0.3)")
    run.add_argument("--configure", action="store_true", help="real arm: write Velocity Limit, "
                     "Drive Mode and Homing Offset where they do not match the arm model "
                     "(default: refuse to start)")
    run.add_argument("--model", type=Path, default=None, metavar="FILE",
                     help="plan, time and control with this arm model file (e.g. bob identify's "
                     "identified.toml; default: the package's). The emulated arm stays the "
                     "package's model (with --plant, perturbed)")
    add_velocity_gains(run, "write the joints' Velocity P and I Gain at start-up (factory 100 "
                       "1920, left as they are by default); 300 3840 holds heavier arms "
                       "(bob bench robustness --velocity-gains)")
    run.add_argument("--out", type=Path, default=Path("out"), help="output directory")
    run.add_argument("--plots", action=argparse.BooleanOptionalAction, default=None,
                     help="write the PNG plots (default: yes, but not with --plan-only)")
    run.add_argument("--replay", action=argparse.BooleanOptionalAction, default=None,
                     help="write replay.html, the run in 3-D (default: yes, but not with "
                     "--plan-only)")
    run.add_argument("--controller", default="velocity-pid", choices=CONTROLLERS,
                     help="velocity-pid (velocity mode, the default) or computed-torque (current "
                     "mode: inverse dynamics with gravity and friction, PID on the error)")
    run.add_argument("--margin", type=float, default=MONITOR_MARGIN * 1000,
                     help=f"stop the arm when its measured clearance falls under this [mm] "
                     f"(default {MONITOR_MARGIN * 1000:g}; it is also the room to brake)")


def main(args: argparse.Namespace) -> int:
    """task file -> scene and steps -> plan -> timed plan -> verified plan -> run -> report.

    The flight recorder (:mod:`bob_opt.report.record`) holds the record from the first
    moment: report.json says ``running`` and the stage until the run ends, however it
    ends, and its final status agrees with the exit code."""
    from bob_opt.control.stop import held_signals, last_signal
    from bob_opt.report.record import FlightRecorder

    def progress(text: str) -> None:
        print(f"bob: {text}", file=sys.stderr, flush=True)

    if args.baud <= 0:
        raise InputError("--baud", f"must be > 0, got {args.baud}")
    if not 0.0 <= args.margin <= 50.0:
        raise InputError("--margin", f"must be within 0..50 mm, got {args.margin}")
    recorder = FlightRecorder(args.out, args.task)  # before anything moves: --out writable
    try:
        return _run_recorded(args, recorder, progress)
    except KeyboardInterrupt:
        why = f"interrupted ({last_signal()}) while {recorder.stage_name}"
        if recorder.stage_name != "writing":
            why += "; nothing moved" if recorder.stage_name != "moving" else ""
        with held_signals():
            _finish_failure(recorder, args.task, "interrupted", why)
        print(f"bob: {why}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BobError as exc:
        status = "rejected" if exc.exit_code in (2, 3) else "fault"
        with held_signals():
            _finish_failure(recorder, args.task, status, exc)
        raise
    except Exception as exc:  # a bug: its traceback follows, and the record still ends
        with held_signals():
            _finish_failure(recorder, args.task, "fault",
                            f"internal error while {recorder.stage_name}: "
                            f"{type(exc).__name__}: {exc}")
        raise
    finally:
        _precompile.stop()
        recorder.close()


def _run_recorded(args: argparse.Namespace, recorder, progress) -> int:
    from bob_opt.control.stop import held_signals
    from bob_opt.tasks.task import load_task
    from bob_opt.timing.methods import RUN_TIMINGS

    if args.timing is not None and args.timing not in RUN_TIMINGS:
        raise InputError("--timing", f"unknown timing method {args.timing!r}; expected one of "
                                     f"{', '.join(RUN_TIMINGS)}")
    if args.torque_margin is not None:
        from bob_opt.timing.methods import check_torque_margin

        check_torque_margin(args.torque_margin, "--torque-margin")
    if args.plant is not None and (args.port is not None or args.plant < 0):
        raise InputError("--plant", "a plant seed is an integer >= 0" if args.plant < 0 else
                         "a plant is the emulated arm's: not with --port")
    plant = args.plant
    if args.backlash is not None:
        from bob_opt.emulator.plant import check_backlash, draw
        from bob_opt.model.arm_model import default_model

        if args.plant is None:
            raise InputError("--backlash", "gear play is a perturbed plant's: give --plant SEED too")
        plant = draw(args.plant, default_model(), backlash=check_backlash(args.backlash, "--backlash"))
    gains = velocity_gains(args.velocity_gains)
    model = None
    if args.model is not None:
        from bob_opt.model.arm_model import load_arm_model

        model = load_arm_model(args.model)
    with contextlib.ExitStack() as stack:
        start_q, bus = None, None
        # once the file is valid, a first run on this machine compiles its kernels in a
        # second process while this one builds the scene and plans
        groups = ["bounds"] if args.plan_only else ["bounds", "motion", "monitor"]
        task = load_task(args.task, model, validated=lambda: _precompile.start(groups))
        if args.port is not None and not args.plan_only:
            # The real arm: opened once for the run, planned from where it stands.
            from bob_opt.control.run import joint_mode
            from bob_opt.hardware.bus import BusConfig, DynamixelBus

            recorder.stage("start-up")
            bus = DynamixelBus(BusConfig(args.port, baud=args.baud, configure=args.configure,
                                         joint_mode=joint_mode(args.controller),
                                         velocity_gains=gains), task.scene.model)
            stack.callback(bus.close)
            with held_signals():  # start-up runs to its end (torque on), then a signal acts
                # (said inside: a Ctrl-C after the line waits for the start-up's end)
                progress(f"opening {args.port} at {args.baud} bit/s")
                bus.open()
            start_q = bus.read_state().q
        recorder.stage("planning")
        progress(f"planning {task.kind} from {args.task}")
        plan = task.plan(start_q)
        timing = args.timing or task.timing
        if timing == "toppra-torque" and args.controller == "velocity-pid" and not args.plan_only:
            progress("note: toppra-torque's accelerations are more than the velocity PID tracks "
                     "(bob bench robustness: it faults or leaves the tolerance on every shipped "
                     "task, at any margin down to 0.3); --controller computed-torque runs them")
        recorder.stage("timing")
        progress(f"planned {len(plan.phases)} phases in {plan.planning_time:.2f} s; timing with {timing}")
        timed = plan.time(timing, torque_margin=args.torque_margin)
        recorder.stage("verifying")
        progress("verifying limits and swept collisions of the timed trajectories")
        verified = timed.verify()
        if args.plan_only:
            from bob_opt.control.run import Run

            run = Run(verified, [], [], "planned", False)
        else:
            from bob_opt.control.run import RunConfig, execute_plan

            recorder.stage("start-up" if bus is None else "moving")
            settings = RunConfig(baud=args.baud, realtime=args.realtime, configure=args.configure,
                                 margin=args.margin / 1000.0, controller=args.controller,
                                 plant=plant, velocity_gains=gains)
            run = execute_plan(verified, args.port, settings, progress=progress, bus=bus,
                               sink=recorder)
            if bus is not None:
                bus.close()  # the real arm at rest, its stop read back, before the writing
                if bus.last_stop is not None:
                    run = dataclasses.replace(run, stop=bus.last_stop.as_dict())
    from bob_opt.report.writer import report as write_report

    recorder.stage("writing")
    stopped = run.outcome == "interrupted"  # asked to stop: the record, not the pictures
    plots, replay = ((not args.plan_only if asked is None else asked) and not stopped
                     for asked in (args.plots, args.replay))
    progress(f"writing the report into {args.out}")
    report = write_report(run, args.out, plots=plots, replay=replay, recorder=recorder,
                          progress=progress)
    line = (f"{plan.kind}: {len(plan.phases)} phases, {report['duration_s']:.1f} s of motion "
            f"({timed.method}), min clearance {report['min_clearance_m'] * 1000:.1f} mm")
    if "tracking_rms_deg" in report:
        line += (f", loop {report.get('loop_rate_hz') or 0:.0f} Hz, tracking RMS "
                 f"{max(report['tracking_rms_deg']):.2f} deg")
        factor = report["wall_clock"]["realtime_factor"]
        if run.clock == "simulated" and factor:
            line += f"; {run.motion_time:.1f} s simulated in {run.wall_time:.1f} s ({factor:.1f}x real time)"
    print(f"{line}; wrote the report into {args.out}")
    if run.stop is not None and not run.stop["verified"]:
        print(f"bob: warning: the stop's read-back did not confirm rest: Goal Velocity "
              f"{run.stop['goal_velocity']} ({run.stop['writes']} of 2 zero writes went out)",
              file=sys.stderr)
    where = f" (phase {run.fault_phase[0]}: {run.fault_phase[1]})" if run.fault_phase else ""
    if report["status"] == "interrupted":
        print(f"bob: {run.faults[0]}", file=sys.stderr)
        return EXIT_INTERRUPTED
    if report["status"] == "fault":
        print(f"bob: error: {run.faults[0]}{where}", file=sys.stderr)
        return EXIT_EXECUTION
    if report["status"] == "out_of_tolerance":
        print(f"bob: error: out of tolerance: {report['out_of_tolerance'][0]}", file=sys.stderr)
        return EXIT_OUT_OF_TOLERANCE
    return 0


def _finish_failure(recorder, task: Path, status: str, error) -> None:
    """The final report.json of a run that ended early: the stage it ended in, what
    ended it, and what was executed (the streamed executed.csv)."""
    from bob_opt.errors import RecordError

    faults = [*recorder.pending.get("faults", []), str(error)]
    try:
        recorder.finish({"task": str(task), **recorder.pending, "status": status,
                         "executed": recorder.streamed, "stage": recorder.stage_name,
                         "faults": faults})
    except RecordError:
        pass  # the disk refused even that: the exit code and stderr carry it
