"""The ``bob`` command line. Every BobError becomes one line on stderr and its exit code."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import logging
import os
import sys
from pathlib import Path
from typing import Sequence

from bob_opt import __version__
from bob_opt.hardware.control_table import DEFAULT_BAUD
from bob_opt.errors import (EXIT_EXECUTION, EXIT_INTERRUPTED, EXIT_OUT_OF_TOLERANCE, BobError,
                            InputError)

log = logging.getLogger("bob_opt")


def _parser() -> argparse.ArgumentParser:
    from bob_opt.control.modes import CONTROLLERS
    from bob_opt.emulator.config import add_fault_options

    parser = argparse.ArgumentParser(prog="bob", description="bob_opt motion stack for the "
                                     "OpenMANIPULATOR-X")
    parser.add_argument("-v", "--verbose", action="store_true", help="log details")
    parser.add_argument("--version", action="version", version=f"bob_opt {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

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
    run.add_argument("--configure", action="store_true", help="real arm: write Velocity Limit, "
                     "Drive Mode and Homing Offset where they do not match the arm model "
                     "(default: refuse to start)")
    run.add_argument("--model", type=Path, default=None, metavar="FILE",
                     help="plan, time and control with this arm model file (e.g. bob identify's "
                     "identified.toml; default: the package's). The emulated arm stays the "
                     "package's model (with --plant, perturbed)")
    run.add_argument("--velocity-gains", type=int, nargs=2, default=None, metavar=("P", "I"),
                     help="write the joints' Velocity P and I Gain at start-up (factory 100 "
                     "1920, left as they are by default); 300 3840 holds heavier arms "
                     "(bob bench robustness --velocity-gains)")
    run.add_argument("--out", type=Path, default=Path("out"), help="output directory")
    run.add_argument("--plots", action=argparse.BooleanOptionalAction, default=None,
                     help="write the PNG plots (default: yes, but not with --plan-only)")
    run.add_argument("--replay", action=argparse.BooleanOptionalAction, default=None,
                     help="write replay.html, the run in 3-D (default: yes, but not with "
                     "--plan-only)")

    teach = sub.add_parser("teach", help="hold the arm weightless (current mode) and record "
                           "waypoints by hand: Enter records one, q and Enter (or Ctrl-C) ends")
    teach.add_argument("--port", default=None, help="serial device of the real arm (default: "
                       "the emulated arm, in real time)")
    teach.add_argument("--baud", type=int, default=DEFAULT_BAUD,
                       help=f"bus rate [bit/s] with --port (default {DEFAULT_BAUD})")
    teach.add_argument("--tool", default="standard", help="the tool on the arm (default standard)")
    teach.add_argument("--model", type=Path, default=None, metavar="FILE",
                       help="the arm model that holds it weightless (e.g. bob identify's "
                       "identified.toml; default: the package's)")
    teach.add_argument("--out", type=Path, default=Path("out/taught.toml"),
                       help="the task-file fragment to write")

    view = sub.add_parser("view", help="show a run (its output directory) or a task's plan in 3-D "
                          "on a local viser server, until Ctrl-C")
    view.add_argument("what", type=Path, help="a run's output directory, or a task file")
    view.add_argument("--plan-only", action="store_true",
                      help="with a task file: plan it and show the plan (the default for a task)")
    view.add_argument("--port", type=int, default=8080, help="local port (default 8080)")
    studio = sub.add_parser("studio", help="plan as you drag: a gizmo on the tip target in a "
                            "task's scene, replanned on each release; keep moves and save them "
                            "as a task file (until Ctrl-C)")
    studio.add_argument("task", type=Path, help="a task file: its scene and start")
    studio.add_argument("--port", type=int, default=8080, help="local port (default 8080)")
    run.add_argument("--controller", default="velocity-pid", choices=CONTROLLERS,
                     help="velocity-pid (velocity mode, the default) or computed-torque (current "
                     "mode: inverse dynamics with gravity and friction, PID on the error)")
    run.add_argument("--margin", type=float, default=1.0, help="stop the arm when its measured "
                     "clearance falls under this [mm] (default 1; it is also the room to brake)")

    ident = sub.add_parser("identify", help="identify the arm's dynamics: run an excitation "
                           "(velocity PID), fit the links' inertials and the joints' armature "
                           "and friction to the measured current, write an arm model file")
    ident.add_argument("--port", default=None, help="serial device of the real arm (default: "
                       "the emulated arm, simulated time)")
    ident.add_argument("--plant", type=int, default=None, metavar="SEED",
                       help="identify an emulated arm perturbed from SEED (as bob run --plant)")
    ident.add_argument("--model", type=Path, default=None, metavar="FILE",
                       help="the arm model to start from (default: the package's)")
    ident.add_argument("--seed", type=int, default=0, help="seed of the excitation's design "
                       "(default 0)")
    ident.add_argument("--period", type=float, default=10.0,
                       help="the excitation's period [s] (default 10)")
    ident.add_argument("--periods", type=int, default=2, help="periods run (default 2)")
    ident.add_argument("--out", type=Path, default=Path("out/identify"),
                       help="output folder: identified.toml and identify.json (default "
                       "out/identify)")

    plot = sub.add_parser("plot", help="draw the arm")
    plot_sub = plot.add_subparsers(dest="what", required=True)
    arm = plot_sub.add_parser("arm", help="the arm and every frame, like the BOB report's Figure 2")
    arm.add_argument("--q", type=float, nargs=4, default=[0.0, 0.0, 0.0, 0.0],
                     metavar=("Q1", "Q2", "Q3", "Q4"), help="joint angles [rad]")
    arm.add_argument("--tool", default="standard", help="the tool on the arm (default standard)")
    arm.add_argument("--out", type=Path, default=Path("out/arm.png"), help="the picture (PNG)")

    emu = sub.add_parser("emulator", help="serve the emulated arm on a pseudo-terminal "
                         "(real time), with faults to inject")
    add_fault_options(emu)

    meshes = sub.add_parser("meshes", help="regenerate the STL files in meshes/")
    meshes.add_argument("--out", type=Path, default=None, help="folder (default: meshes/)")
    meshes.add_argument("--check", action="store_true",
                        help="only report files that differ from a fresh generation")

    export = sub.add_parser("export", help="write the arm model for other tools: MuJoCo (MJCF) "
                            "or URDF (RViz, MoveIt, pinocchio)")
    export.add_argument("format", choices=("mjcf", "urdf"), help="MuJoCo MJCF or URDF")
    export.add_argument("--tool", default="standard", help="the tool on the arm (default standard)")
    export.add_argument("--task", type=Path, default=None,
                        help="mjcf: with this task file's scene and tool (default: the bare table)")
    export.add_argument("--out", type=Path, default=Path("out/model"), help="output directory")

    bench = sub.add_parser("bench", help="benchmarks that print measured figures")
    bench_sub = bench.add_subparsers(dest="what", required=True)
    ik = bench_sub.add_parser("ik", help="closed-form and NLP IK")
    ik.add_argument("--tool", default="standard", help="the tool on the arm (default standard)")
    ik.add_argument("--n", type=int, default=1000, help="NLP targets")
    ik.add_argument("--seed", type=int, default=0, help="random seed of the cases (default 0)")
    bstudio = bench_sub.add_parser("studio", help="bob studio's replanning latency: plan, time "
                                   "and check per target")
    bstudio.add_argument("--moves", type=int, default=20, help="random targets (default 20)")
    bstudio.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    coll = bench_sub.add_parser("collision", help="collision queries on the pick-and-place scene")
    coll.add_argument("--n", type=int, default=2000, help="configurations")
    bus = bench_sub.add_parser("bus", help="loop rate and tracking on the emulated arm")
    bus.add_argument("--seconds", type=float, default=5.0, help="per loop-rate figure")
    dyn = bench_sub.add_parser("dynamics", help="toppra-torque against the capped timings; "
                               "velocity PID against computed torque on the emulated arm")
    dyn.add_argument("--no-tasks", action="store_true", help="skip tracking the shipped tasks' phases")
    dyn.add_argument("--random", type=int, default=100, help="random pick-and-place layouts timed")
    dyn.add_argument("--seed", type=int, default=0, help="random seed of the cases (default 0)")
    dyn.add_argument("--out", type=Path, default=Path("out/bench_dynamics"),
                     help="output folder (default out/bench_dynamics); its cases.jsonl keeps "
                     "every finished case, and a rerun computes only the missing ones")
    from bob_opt.bench.sweep import add_options

    add_options(dyn)
    sim = bench_sub.add_parser("sim", help="the emulated arm's MuJoCo step and each shipped "
                               "task's real-time factor")
    sim.add_argument("--steps", type=int, default=5000, help="MuJoCo steps per step-time figure")
    plan = bench_sub.add_parser("plan", help="the planner against OMPL, typical and fair")
    plan.add_argument("--layouts", type=int, default=50, help="random holder layouts")
    plan.add_argument("--seed", type=int, default=0, help="random seed of the cases (default 0)")
    plan.add_argument("--generator", choices=("report", "hard", "both"), default="both",
                      help="scene generator: the report's layouts, the harder one, or both "
                           "(default both)")
    plan.add_argument("--budget", type=float, default=1.0,
                      help="wall time [s] each OMPL planner gets per move (default 1)")
    plan.add_argument("--scaling", action="store_true",
                      help="instead: the same moves in nested scenes of 2, 8, 32 and 128 boxes")
    plan.add_argument("--moves", type=int, default=30,
                      help="moves of the --scaling table (default 30)")
    rec = bench_sub.add_parser("record", help="how soon SIGINT/SIGTERM ends bob run at each "
                               "stage, and what a SIGKILL costs the record (wall clock)")
    rec.add_argument("--tries", type=int, default=10, help="runs per stage, and kills")
    start = bench_sub.add_parser("startup", help="how fast bob answers: import, --help, a "
                                 "broken task's error, --plan-only and a full run, warm and "
                                 "cold (wall clock)")
    start.add_argument("--task", type=Path, default=Path("tasks/pick_and_place.toml"),
                       help="the task file to time (default tasks/pick_and_place.toml)")
    start.add_argument("--repeat", type=int, default=5, help="processes per quick figure")
    start.add_argument("--runs", type=int, default=3, help="processes per run figure")
    idb = bench_sub.add_parser("identify", help="bob identify on perturbed emulated arms: "
                               "the fit against each plant, and computed torque with the "
                               "nominal, identified and true dynamics (simulated time)")
    idb.add_argument("--plants", type=int, default=20, help="perturbed plants (default 20)")
    idb.add_argument("--seed", type=int, default=0, help="the first plant's seed (default 0)")
    idb.add_argument("--same-torque-constants", action="store_true",
                     help="plants whose servos keep the model's torque constant")
    idb.add_argument("--out", type=Path, default=Path("out/bench_identify"),
                     help="output folder (default out/bench_identify); its cases.jsonl keeps "
                     "every finished case, and a rerun computes only the missing ones")
    add_options(idb)
    rob = bench_sub.add_parser("robustness", help="the shipped tasks x controllers x timings on "
                               "perturbed emulated arms (bob run --plant), simulated time")
    rob.add_argument("--plants", type=int, default=5, help="perturbed plants (default 5)")
    rob.add_argument("--seed", type=int, default=0, help="the first plant's seed (default 0)")
    add_options(rob)
    rob.add_argument("--tasks", nargs="+", default=None, metavar="TASK",
                     help="shipped tasks to run (default: all four)")
    rob.add_argument("--timings", nargs="+", default=None, metavar="METHOD",
                     help="timing methods (default: toppra toppra-torque toppra-jerk)")
    rob.add_argument("--controllers", nargs="+", default=None, metavar="CONTROLLER",
                     help="controllers (default: velocity-pid computed-torque)")
    rob.add_argument("--model", type=Path, default=None, metavar="FILE",
                     help="plan and control with this arm model file (e.g. bob identify's); "
                     "the plants are still drawn around the package's")
    rob.add_argument("--velocity-gains", type=int, nargs=2, default=None, metavar=("P", "I"),
                     help="the joints' Velocity P and I Gain in every run (default: the servos')")
    rob.add_argument("--torque-margins", nargs="+", type=float, default=None, metavar="SHARE",
                     help="toppra-torque at each of these margins, in (0, 1] (default: 0.7)")
    rob.add_argument("--out", type=Path, default=Path("out/bench_robustness"),
                     help="output folder (default out/bench_robustness); its cases.jsonl "
                     "keeps every finished case, and a rerun computes only the missing ones")
    timing = bench_sub.add_parser("timing", help="timing methods across whole tasks")
    timing.add_argument("--random", type=int, default=100, help="random pick-and-place layouts")
    add_options(timing)
    timing.add_argument("--seed", type=int, default=0, help="random seed of the cases (default 0)")
    timing.add_argument("--out", type=Path, default=Path("out/bench_timing"),
                        help="output folder (default out/bench_timing)")
    timing.add_argument("--execute", action="store_true",
                        help="also run the shipped tasks on the emulated arm (simulated time)")
    timing.add_argument("--repeat", type=int, default=15, help="repetitions per component figure")
    timing.add_argument("--sequences", type=int, default=30,
                        help="sparse via sequences of the jerk-limited table (default 30)")
    timing.add_argument("--bless", action="store_true",
                        help="rewrite the golden baselines tests/golden/{timing,tasks,executed}.json "
                        "instead of benchmarking")
    return parser


def _cmd_run(args: argparse.Namespace) -> int:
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
    finally:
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
    gains = _velocity_gains(args.velocity_gains)
    model = None
    if args.model is not None:
        from bob_opt.model.arm_model import load_arm_model

        model = load_arm_model(args.model)
    with contextlib.ExitStack() as stack:
        start_q, bus = None, None
        task = load_task(args.task, model)
        if args.port is not None and not args.plan_only:
            # The real arm: opened once for the run, planned from where it stands.
            from bob_opt.control.run import joint_mode
            from bob_opt.hardware.bus import BusConfig, DynamixelBus

            recorder.stage("start-up")
            bus = DynamixelBus(BusConfig(args.port, baud=args.baud, configure=args.configure,
                                         joint_mode=joint_mode(args.controller),
                                         velocity_gains=gains), task.scene.model)
            stack.callback(bus.close)
            progress(f"opening {args.port} at {args.baud} bit/s")
            with held_signals():  # start-up runs to its end (torque on), then a signal acts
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
            from bob_opt.control.run import execute_plan

            recorder.stage("start-up" if bus is None else "moving")
            run = execute_plan(verified, args.port, args.baud, progress=progress,
                               realtime=args.realtime, bus=bus, margin=args.margin / 1000.0,
                               controller=args.controller, sink=recorder, plant=args.plant,
                               velocity_gains=gains)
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


def _velocity_gains(given) -> tuple[int, int] | None:
    """``--velocity-gains P I`` checked: two register values in 0..16383, or None."""
    if given is None:
        return None
    p, i = given
    if not all(0 <= g <= 16383 for g in (p, i)):
        raise InputError("--velocity-gains", f"expected Velocity P and I Gain in 0..16383, got {p} {i}")
    return int(p), int(i)


def _cmd_identify(args: argparse.Namespace) -> int:
    """Design, run, fit and write (:mod:`bob_opt.sysid.experiment`)."""
    from bob_opt.model.arm_model import load_arm_model
    from bob_opt.sysid.experiment import identify, write

    if args.plant is not None and (args.port is not None or args.plant < 0):
        raise InputError("--plant", "a plant seed is an integer >= 0" if args.plant < 0 else
                         "a plant is the emulated arm's: not with --port")
    if not args.period > 0 or args.periods < 1:
        raise InputError("--period" if not args.period > 0 else "--periods",
                         "must be > 0 s" if not args.period > 0 else "must be >= 1")
    model = load_arm_model(args.model)
    try:  # before anything moves: --out writable
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError("--out", f"cannot make {args.out}: {exc.strerror}") from None
    if not os.access(args.out, os.W_OK):
        raise InputError("--out", f"{args.out} is not writable")

    def progress(text: str) -> None:
        print(f"bob: {text}", file=sys.stderr, flush=True)

    result = identify(model, plant=args.plant, port=args.port, seed=args.seed, progress=progress,
                      period=args.period, periods=args.periods)
    try:
        model_path, figures_path = write(result, args.out, args.port or "emulated")
    except OSError as exc:  # the arm is at rest by now; the fit is lost with the files
        raise InputError("--out", f"cannot write into {args.out}: {exc.strerror}") from None
    f = result.found
    print(f"identified {len(f.base)} base parameters ({int(f.well_identified().sum())} within 2 % "
          f"standard deviation) from {f.samples} samples; RMS residual "
          f"{', '.join(f'{r * 1000:.1f}' for r in f.rms)} mN m; wrote {model_path} and "
          f"{figures_path} (use it with bob run --model {model_path})")
    return 0


def _cmd_plot(args: argparse.Namespace) -> int:
    from bob_opt.model.arm_model import default_model
    from bob_opt.report.arm_plot import plot_arm

    out = plot_arm(args.q, args.out, tool=args.tool, model=default_model())
    print(f"wrote {out}")
    return 0


def _cmd_emulator(args: argparse.Namespace) -> int:
    from bob_opt.emulator.config import config_from_options
    from bob_opt.emulator.process import serve_forever

    config = config_from_options(args)
    print("emulated OpenMANIPULATOR-X (servos 11-15, real time) on the port below; Ctrl-C "
          "stops it", file=sys.stderr)
    try:
        serve_forever(config, announce=lambda path: print(path, flush=True))
    except KeyboardInterrupt:
        pass
    return 0


def _cmd_meshes(args: argparse.Namespace) -> int:
    from bob_opt.collision.meshes import MESH_DIR, stale_files, write_meshes
    from bob_opt.model.arm_model import default_model

    out, model = args.out or MESH_DIR, default_model()
    if args.check:
        stale = stale_files(out, model)
        for rel in stale:
            print(f"stale: {out / rel}")
        print(f"{len(stale)} stale mesh files in {out}")
        return 1 if stale else 0
    written = write_meshes(out, model)
    print(f"wrote {len(written)} mesh files into {out}")
    return 0


def _cmd_teach(args: argparse.Namespace) -> int:
    import select

    from bob_opt.control.teach import hold_weightless, task_fragment, waypoint
    from bob_opt.hardware import control_table as ct
    from bob_opt.hardware.bus import BusConfig, DynamixelBus
    from bob_opt.model.arm_model import load_arm_model
    from bob_opt.physics.dynamics import ArmDynamics

    model = load_arm_model(args.model)
    tool = model.tool(args.tool).name
    emu = None
    with contextlib.ExitStack() as stack:
        if args.port is None:
            from bob_opt.emulator import EmulatorConfig
            from bob_opt.emulator.process import EmulatorProcess

            emu = stack.enter_context(EmulatorProcess(EmulatorConfig(baud=args.baud, realtime=True)))
            port, clock = emu.port, emu.clock
        else:
            port, clock = args.port, None
        bus = DynamixelBus(BusConfig(port, baud=args.baud, joint_mode=ct.MODE_CURRENT), model, clock=clock)
        stack.callback(bus.close)
        bus.open()
        points: list[dict] = []
        done = []
        print("bob: the arm is weightless: move it by hand; Enter records a waypoint, q and Enter "
              "ends", file=sys.stderr, flush=True)

        def on_cycle(t, q):
            if select.select([sys.stdin], [], [], 0)[0]:
                line = sys.stdin.readline()
                if not line or line.strip().lower() == "q":
                    done.append(True)
                else:
                    points.append(waypoint(q, tool, model))
                    w = points[-1]
                    print(f"bob: waypoint {len(points)}: ({w['x']:.3f}, {w['y']:.3f}, {w['z']:.3f}) m, "
                          f"pitch {w['pitch_deg']:.1f} deg", file=sys.stderr, flush=True)

        try:
            hold_weightless(bus, ArmDynamics(model, tool), lambda t, q: bool(done), on_cycle=on_cycle)
        except KeyboardInterrupt:
            pass
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(task_fragment(points, tool))
    print(f"wrote {len(points)} waypoints into {args.out}")
    return 0


def _cmd_studio(args: argparse.Namespace) -> int:
    from bob_opt.tasks.task import load_task

    if not 1 <= args.port <= 65535:
        raise InputError("--port", f"must be a port number, got {args.port}")
    if not args.task.is_file():
        raise InputError(str(args.task), "no such task file")
    task = load_task(args.task)
    from bob_opt.studio import serve_studio

    print(f"bob: studio for {args.task} at http://127.0.0.1:{args.port} (Ctrl-C to stop)",
          file=sys.stderr, flush=True)
    import signal
    import threading

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        serve_studio(task, port=args.port)
    except OSError as exc:
        raise InputError("--port", f"cannot serve on 127.0.0.1:{args.port} ({exc})") from exc
    except KeyboardInterrupt:
        print("bob: stopped the studio", file=sys.stderr)
    return 0


def _cmd_view(args: argparse.Namespace) -> int:
    import json

    from bob_opt.report import replay
    from bob_opt.report.viewer import serve_viewer
    from bob_opt.tasks.task import load_task

    what = args.what
    if not 1 <= args.port <= 65535:
        raise InputError("--port", f"must be a port number, got {args.port}")
    if what.is_dir():
        report_path = what / "report.json"
        if not report_path.is_file():
            raise InputError(str(what), "is not a run's output directory (no report.json)")
        report = json.loads(report_path.read_text())
        task_path = Path(report.get("task") or "")
        if not task_path.is_file():
            raise InputError(str(report_path), f"its task file {str(task_path)!r} is not there to "
                             "rebuild the scene from")
        task = load_task(task_path)
        timed = task.plan().time(report.get("timing") or task.timing)
        frames = replay.frames_from_outputs(timed, what)
    elif what.is_file():
        task = load_task(what)
        timed = task.plan().time(task.timing)
        frames = replay.frames_from_run(timed, [])
        report = None
    else:
        raise InputError(str(what), "no such run directory or task file")
    print(f"bob: showing {what} at http://127.0.0.1:{args.port} (Ctrl-C to stop)", file=sys.stderr,
          flush=True)
    import signal
    import threading

    if threading.current_thread() is threading.main_thread():
        # Ctrl-C stops the viewer even when bob was started with SIGINT ignored (a
        # background job of a non-interactive shell), where Python sets no handler.
        signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        serve_viewer(timed.plan, frames, port=args.port, report=report)
    except OSError as exc:
        raise InputError("--port", f"cannot serve on 127.0.0.1:{args.port} ({exc})") from exc
    except KeyboardInterrupt:
        print("bob: stopped the viewer", file=sys.stderr)
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from bob_opt.model.arm_model import default_model

    model = default_model()
    out = args.out
    if args.format == "mjcf":
        from bob_opt.physics.mjcf import build_mjcf

        scene = None
        if args.task is not None:
            from bob_opt.tasks.task import load_task

            scene = load_task(args.task, model).scene.spec()
        elif args.tool != "standard":
            from bob_opt.scene.scene import Scene

            scene = Scene(model.tool(args.tool).name, model).spec()
        out.mkdir(parents=True, exist_ok=True)
        path = out / f"{model.name.lower().replace('-', '_')}.xml"
        path.write_text(build_mjcf(model, scene))
        print(f"wrote {path} (load it with mujoco.MjModel.from_xml_path)")
        return 0
    from bob_opt.physics.urdf import write_urdf

    path, meshes = write_urdf(model, out, args.tool)
    print(f"wrote {path} and {meshes} mesh files under {out / 'meshes'}")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    if args.what == "ik":
        from bob_opt.bench import ik_bench
        from bob_opt.model.arm_model import default_model

        default_model().tool(args.tool)
        if args.n < 1:
            raise InputError("--n", "must be >= 1")
        ik_bench.run(n_nlp=args.n, tool=args.tool, seed=args.seed)
    elif args.what == "studio":
        from bob_opt.bench import studio_bench

        if args.moves < 1:
            raise InputError("--moves", "must be >= 1")
        studio_bench.run(n=args.moves, seed=args.seed)
    elif args.what == "collision":
        from bob_opt.bench import collision_bench

        if args.n < 1:
            raise InputError("--n", "must be >= 1")
        collision_bench.run(n=args.n)
    elif args.what == "bus":
        from bob_opt.bench import bus_bench

        if not args.seconds > 0:
            raise InputError("--seconds", "must be > 0")
        bus_bench.run(seconds=args.seconds)
    elif args.what == "dynamics":
        from bob_opt.bench import dynamics_bench

        if args.random < 0:
            raise InputError("--random", f"must be >= 0, got {args.random}")
        if args.jobs < 1:
            raise InputError("--jobs", f"must be >= 1, got {args.jobs}")
        dynamics_bench.run(tasks=not args.no_tasks, n_random=args.random, seed=args.seed,
                           out=args.out, jobs=args.jobs, ray=args.ray)
    elif args.what == "sim":
        from bob_opt.bench import sim_bench

        if args.steps < 100:
            raise InputError("--steps", "must be >= 100")
        sim_bench.run(steps=args.steps)
    elif args.what == "record":
        from bob_opt.bench import record_bench

        if args.tries < 1:
            raise InputError("--tries", "must be >= 1")
        record_bench.run(tries=args.tries)
    elif args.what == "startup":
        from bob_opt.bench import startup_bench

        if args.repeat < 1 or args.runs < 1:
            raise InputError("--repeat" if args.repeat < 1 else "--runs", "must be >= 1")
        if not args.task.is_file():
            raise InputError(str(args.task), "file not found")
        startup_bench.run(args.task, repeat=args.repeat, runs=args.runs)
    elif args.what == "plan":
        from bob_opt.bench import plan_bench

        if args.layouts < 0:
            raise InputError("--layouts", "must be >= 0")
        if not args.budget > 0:
            raise InputError("--budget", f"must be > 0 s, got {args.budget}")
        if args.scaling:
            if args.moves < 1:
                raise InputError("--moves", "must be >= 1")
            plan_bench.run_scaling(seed=args.seed, n_moves=args.moves, budget=args.budget)
        else:
            gens = ("report", "hard") if args.generator == "both" else (args.generator,)
            plan_bench.run(n_layouts=args.layouts, seed=args.seed, generators=gens,
                           budget=args.budget)
    elif args.what == "identify":
        from bob_opt.bench import identify_bench

        for name, value, low in (("--plants", args.plants, 1), ("--seed", args.seed, 0),
                                 ("--jobs", args.jobs, 1)):
            if value < low:
                raise InputError(name, f"must be >= {low}")
        identify_bench.run(plants=args.plants, seed=args.seed, out=args.out, jobs=args.jobs,
                           ray=args.ray, torque_constants=not args.same_torque_constants)
    elif args.what == "robustness":
        from bob_opt.bench import robustness_bench as rb
        from bob_opt.model.arm_model import load_arm_model
        from bob_opt.timing.methods import RUN_TIMINGS, check_torque_margin

        for name, value, low in (("--plants", args.plants, 0), ("--seed", args.seed, 0),
                                 ("--jobs", args.jobs, 1)):
            if value < low:
                raise InputError(name, f"must be >= {low}")
        chosen = {}
        for name, given, known, default in (
                ("--tasks", args.tasks, rb.SHIPPED, rb.SHIPPED),
                ("--timings", args.timings, RUN_TIMINGS, rb.TIMINGS),
                ("--controllers", args.controllers, rb.CONTROLLERS, rb.CONTROLLERS)):
            bad = [v for v in given or () if v not in known]
            if bad:
                raise InputError(name, f"unknown {bad[0]!r}; expected one of {', '.join(known)}")
            chosen[name] = tuple(given) if given else default
        margins = [check_torque_margin(m, "--torque-margins") for m in args.torque_margins or ()]
        model_file = None
        if args.model is not None:
            load_arm_model(args.model)  # a bad file: its one-line error now, before any case
            model_file = str(args.model.resolve())
        rb.run(plants=args.plants, seed=args.seed, jobs=args.jobs, out=args.out,
               tasks=chosen["--tasks"], timings=chosen["--timings"],
               controllers=chosen["--controllers"], torque_margins=margins or [None], ray=args.ray,
               model=model_file, velocity_gains=_velocity_gains(args.velocity_gains))
    elif args.what == "timing":
        if args.bless:
            from bob_opt.bench.golden import write_golden

            golden = Path(__file__).resolve().parents[1] / "tests" / "golden"
            names = ("timing.json", "tasks.json", "executed.json")
            write_golden(*(golden / name for name in names))
            print(f"wrote the golden baselines {', '.join(str(golden / n) for n in names)}")
            return 0
        from bob_opt.bench import task_timing, timing_bench

        for name, value, low in (("--repeat", args.repeat, 1), ("--jobs", args.jobs, 1),
                                 ("--random", args.random, 0), ("--sequences", args.sequences, 1)):
            if value < low:
                raise InputError(name, f"must be >= {low}")
        print("component figures on fixed via sets:")
        timing_bench.run(repeat=args.repeat, sequences=args.sequences)
        print("")
        task_timing.run(n_random=args.random, jobs=args.jobs, seed=args.seed, out=args.out,
                        execute=args.execute, ray=args.ray)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    from bob_opt.control.stop import install_process_handlers, last_signal

    install_process_handlers()  # SIGTERM as SIGINT, for the life of the process
    try:
        return _main(argv)
    except KeyboardInterrupt:  # an interrupt before or after a command's own handling
        print(f"bob: interrupted ({last_signal()})", file=sys.stderr)
        return EXIT_INTERRUPTED


def _main(argv: Sequence[str] | None) -> int:
    args = _parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    from bob_opt.control.stop import last_signal

    handlers = {"run": _cmd_run, "plot": _cmd_plot, "meshes": _cmd_meshes,
                "emulator": _cmd_emulator, "export": _cmd_export, "view": _cmd_view, "studio": _cmd_studio,
                "teach": _cmd_teach, "bench": _cmd_bench, "identify": _cmd_identify}
    try:
        return handlers[args.command](args)
    except BobError as exc:
        print(f"bob: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print(f"bob: interrupted ({last_signal()})", file=sys.stderr)
        return EXIT_INTERRUPTED


def entry() -> None:
    """The ``bob`` command: :func:`main`, then out at once. By then every record is
    written and closed; what is left is the interpreter's teardown of the native
    libraries (MuJoCo, numba, CasADi), about 0.6 s of nothing after a Ctrl-C."""
    import os

    code = main()
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


if __name__ == "__main__":
    entry()
