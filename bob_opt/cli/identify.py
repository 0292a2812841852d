"""``bob identify``: excite the arm, fit its dynamics, write an arm model file."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from bob_opt.errors import InputError


def add_parser(sub) -> None:
    """The subcommand's arguments, on ``sub`` (the ``bob`` parser's subparsers)."""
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


def main(args: argparse.Namespace) -> int:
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
          f"{', '.join(f'{r * 1000:.1f}' for r in f.rms)} mN m; servos' torque constants "
          f"{', '.join(f'{s:.3f}' for s in f.torque_scale)} x the model's (their mean taken "
          f"as 1); wrote {model_path} and "
          f"{figures_path} (use it with bob run --model {model_path})")
    return 0

