"""``bob bench ...``: the benchmarks, each printing measured figures."""

from __future__ import annotations

import argparse
from pathlib import Path

from bob_opt.cli.common import add_velocity_gains, payload_mass, velocity_gains
from bob_opt.errors import InputError


def add_parser(sub) -> None:
    """The subcommand's arguments, on ``sub`` (the ``bob`` parser's subparsers)."""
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
    bview = bench_sub.add_parser("view", help="how soon bob view shows a run's arm in headless "
                                 "Chromium, from the command (wall clock)")
    bview.add_argument("--run", type=Path, default=None,
                       help="a run's output directory (default: one made first, not timed)")
    bview.add_argument("--task", type=Path, default=Path("tasks/pick_and_place.toml"),
                       help="the task run to make one (default tasks/pick_and_place.toml)")
    bview.add_argument("--repeat", type=int, default=3, help="fresh bob view processes (default 3)")
    coll = bench_sub.add_parser("collision", help="collision queries on the pick-and-place scene")
    coll.add_argument("--n", type=int, default=2000, help="configurations")
    bus = bench_sub.add_parser("bus", help="loop rate and tracking on the emulated arm")
    bus.add_argument("--seconds", type=float, default=5.0, help="per loop-rate figure")
    dyn = bench_sub.add_parser("dynamics", help="toppra-torque against the capped timings; "
                               "velocity PID against computed torque on the emulated arm")
    dyn.add_argument("--no-tasks", action="store_true", help="skip tracking the shipped tasks' phases")
    dyn.add_argument("--random", type=int, default=100, help="random pick-and-place layouts timed")
    dyn.add_argument("--seed", type=int, default=0, help="random seed of the cases (default 0)")
    from bob_opt.bench.sweep import add_options

    add_options(dyn, "out/bench_dynamics")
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
    idb.add_argument("--payload", type=float, default=0.0, metavar="KG",
                     help="identify with a second run holding this known mass at the tip "
                     "(bob identify --payload), which finds the torque constants whole")
    add_velocity_gains(idb, "the joints' Velocity P and I Gain in every run (default: the "
                       "servos'; a payload needs stiffer ones, e.g. 300 3840)")
    add_options(idb, "out/bench_identify")
    rob = bench_sub.add_parser("robustness", help="the shipped tasks x controllers x timings on "
                               "perturbed emulated arms (bob run --plant), simulated time")
    rob.add_argument("--plants", type=int, default=5, help="perturbed plants (default 5)")
    rob.add_argument("--seed", type=int, default=0, help="the first plant's seed (default 0)")
    add_options(rob, "out/bench_robustness")
    rob.add_argument("--tasks", nargs="+", default=None, metavar="TASK",
                     help="shipped tasks to run (default: all four)")
    rob.add_argument("--timings", nargs="+", default=None, metavar="METHOD",
                     help="timing methods (default: toppra toppra-torque toppra-jerk)")
    rob.add_argument("--controllers", nargs="+", default=None, metavar="CONTROLLER",
                     help="controllers (default: velocity-pid computed-torque)")
    rob.add_argument("--model", type=Path, default=None, metavar="FILE",
                     help="plan and control with this arm model file (e.g. bob identify's); "
                     "the plants are still drawn around the package's")
    add_velocity_gains(rob, "the joints' Velocity P and I Gain in every run (default: the servos')")
    rob.add_argument("--torque-margins", nargs="+", type=float, default=None, metavar="SHARE",
                     help="toppra-torque at each of these margins, in (0, 1] (default: 0.7)")
    rob.add_argument("--backlash", type=float, default=None, metavar="DEG",
                     help="give each plant's gears play, drawn per joint up to DEG degrees "
                     "(e.g. 0.3; default: none); the rest of each plant is the same")
    timing = bench_sub.add_parser("timing", help="timing methods across whole tasks")
    timing.add_argument("--random", type=int, default=100, help="random pick-and-place layouts")
    add_options(timing, "out/bench_timing")
    timing.add_argument("--seed", type=int, default=0, help="random seed of the cases (default 0)")
    timing.add_argument("--execute", action="store_true",
                        help="also run the shipped tasks on the emulated arm (simulated time)")
    timing.add_argument("--repeat", type=int, default=15, help="repetitions per component figure")
    timing.add_argument("--sequences", type=int, default=30,
                        help="sparse via sequences of the jerk-limited table (default 30)")
    timing.add_argument("--bless", action="store_true",
                        help="rewrite the golden baselines tests/golden/{timing,tasks,executed}.json "
                        "instead of benchmarking")
    timing.add_argument("--bless-machine", metavar="KIND",
                        help="write this kind of machine's task baseline, "
                        "tests/golden/tasks-KIND.json, instead of benchmarking (its numpy and "
                        "BLAS may round differently: the suite accepts any blessed kind)")


def main(args: argparse.Namespace) -> int:
    _BENCHES[args.what](args)
    return 0


def _ik(args: argparse.Namespace) -> None:
    from bob_opt.bench import ik_bench
    from bob_opt.model.arm_model import default_model

    default_model().tool(args.tool)
    if args.n < 1:
        raise InputError("--n", "must be >= 1")
    ik_bench.run(n_nlp=args.n, tool=args.tool, seed=args.seed)


def _studio(args: argparse.Namespace) -> None:
    from bob_opt.bench import studio_bench

    if args.moves < 1:
        raise InputError("--moves", "must be >= 1")
    studio_bench.run(n=args.moves, seed=args.seed)


def _view(args: argparse.Namespace) -> None:
    from bob_opt.bench import view_bench

    if args.repeat < 1:
        raise InputError("--repeat", "must be >= 1")
    view_bench.run(args.run, task=args.task, repeat=args.repeat)


def _collision(args: argparse.Namespace) -> None:
    from bob_opt.bench import collision_bench

    if args.n < 1:
        raise InputError("--n", "must be >= 1")
    collision_bench.run(n=args.n)


def _bus(args: argparse.Namespace) -> None:
    from bob_opt.bench import bus_bench

    if not args.seconds > 0:
        raise InputError("--seconds", "must be > 0")
    bus_bench.run(seconds=args.seconds)


def _dynamics(args: argparse.Namespace) -> None:
    from bob_opt.bench import dynamics_bench

    if args.random < 0:
        raise InputError("--random", f"must be >= 0, got {args.random}")
    if args.jobs < 1:
        raise InputError("--jobs", f"must be >= 1, got {args.jobs}")
    dynamics_bench.run(tasks=not args.no_tasks, n_random=args.random, seed=args.seed,
                       out=args.out, jobs=args.jobs, ray=args.ray)


def _sim(args: argparse.Namespace) -> None:
    from bob_opt.bench import sim_bench

    if args.steps < 100:
        raise InputError("--steps", "must be >= 100")
    sim_bench.run(steps=args.steps)


def _record(args: argparse.Namespace) -> None:
    from bob_opt.bench import record_bench

    if args.tries < 1:
        raise InputError("--tries", "must be >= 1")
    record_bench.run(tries=args.tries)


def _startup(args: argparse.Namespace) -> None:
    from bob_opt.bench import startup_bench

    if args.repeat < 1 or args.runs < 1:
        raise InputError("--repeat" if args.repeat < 1 else "--runs", "must be >= 1")
    if not args.task.is_file():
        raise InputError(str(args.task), "file not found")
    startup_bench.run(args.task, repeat=args.repeat, runs=args.runs)


def _plan(args: argparse.Namespace) -> None:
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


def _identify(args: argparse.Namespace) -> None:
    from bob_opt.bench import identify_bench
    from bob_opt.model.arm_model import default_model

    for name, value, low in (("--plants", args.plants, 1), ("--seed", args.seed, 0),
                             ("--jobs", args.jobs, 1)):
        if value < low:
            raise InputError(name, f"must be >= {low}")
    payload = payload_mass(args.payload, default_model().rated_payload, " (or 0 for none)")
    identify_bench.run(plants=args.plants, seed=args.seed, out=args.out, jobs=args.jobs,
                       ray=args.ray, torque_constants=not args.same_torque_constants,
                       payload=payload, velocity_gains=velocity_gains(args.velocity_gains))


def _robustness(args: argparse.Namespace) -> None:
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
    backlash = None
    if args.backlash is not None:
        from bob_opt.emulator.plant import check_backlash

        backlash = check_backlash(args.backlash, "--backlash")
    model_file = None
    if args.model is not None:
        load_arm_model(args.model)  # a bad file: its one-line error now, before any case
        model_file = str(args.model.resolve())
    rb.run(plants=args.plants, seed=args.seed, jobs=args.jobs, out=args.out,
           tasks=chosen["--tasks"], timings=chosen["--timings"],
           controllers=chosen["--controllers"], torque_margins=margins or [None], ray=args.ray,
           model=model_file, velocity_gains=velocity_gains(args.velocity_gains),
           backlash=backlash)


def _golden_folder(option: str):
    """The source checkout's tests/golden/, where ``option`` writes its baselines."""
    from bob_opt._resources import CHECKOUT

    golden = CHECKOUT / "tests" / "golden"
    if not golden.is_dir():
        raise InputError(option, f"the baselines live in a source checkout's tests/golden/, "
                                 f"and {golden} is not there")
    return golden


def _timing(args: argparse.Namespace) -> None:
    if args.bless_machine is not None:
        import re

        from bob_opt.bench.golden import write_task_golden

        if not re.fullmatch(r"[a-z0-9][a-z0-9_]*", args.bless_machine):
            raise InputError("--bless-machine", f"a kind is lower-case letters, digits and _, "
                             f"got {args.bless_machine!r}")
        path = _golden_folder("--bless-machine") / f"tasks-{args.bless_machine}.json"
        write_task_golden(path)
        print(f"wrote the task baseline {path}")
        return
    if args.bless:
        from bob_opt.bench.golden import write_golden

        golden = _golden_folder("--bless")
        names = ("timing.json", "tasks.json", "executed.json")
        write_golden(*(golden / name for name in names))
        print(f"wrote the golden baselines {', '.join(str(golden / n) for n in names)}")
        return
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


#: ``bob bench WHAT``: each bench's checks of its options, then its run.
_BENCHES = {"ik": _ik, "studio": _studio, "view": _view, "collision": _collision, "bus": _bus,
            "dynamics": _dynamics, "sim": _sim, "record": _record, "startup": _startup,
            "plan": _plan, "identify": _identify, "robustness": _robustness, "timing": _timing}

