"""``bob identify``: excite the arm, fit its dynamics, write an arm model file."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from bob_opt.cli.common import add_velocity_gains, payload_mass, velocity_gains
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
    ident.add_argument("--payload", type=float, default=None, metavar="KG",
                       help="mass [kg] of a weighed object: the excitation runs a second "
                       "time holding it at the tool tip (in the closed gripper, centred on "
                       "the tip), which finds the servos' torque constants whole, not only "
                       "their ratios; on the real arm bob waits for it between the runs")
    ident.add_argument("--payload-size", type=float, default=None, metavar="M",
                       help="edge [m] of a cube centred on the tip that the payload fits in, "
                       "kept clear of the table and the arm in both runs (default 0.025)")
    add_velocity_gains(ident, "write the joints' Velocity P and I Gain at start-up, for both "
                       "runs (factory 100 1920, left as they are by default); with a payload "
                       "the factory gains make the emulated arm oscillate at ~5 Hz, 300 3840 "
                       "hold it")
    ident.add_argument("--out", type=Path, default=Path("out/identify"),
                       help="output folder: identified.toml and identify.json (default "
                       "out/identify)")


def main(args: argparse.Namespace) -> int:
    """Design, run, fit and write (:mod:`bob_opt.sysid.experiment`)."""
    from bob_opt.model.arm_model import load_arm_model
    from bob_opt.sysid.experiment import PAYLOAD_SIZE, identify, write

    if args.plant is not None and (args.port is not None or args.plant < 0):
        raise InputError("--plant", "a plant seed is an integer >= 0" if args.plant < 0 else
                         "a plant is the emulated arm's: not with --port")
    if not args.period > 0 or args.periods < 1:
        raise InputError("--period" if not args.period > 0 else "--periods",
                         "must be > 0 s" if not args.period > 0 else "must be >= 1")
    gains = velocity_gains(args.velocity_gains)
    model = load_arm_model(args.model)
    payload = payload_mass(args.payload, model.rated_payload)
    if args.payload_size is not None and (payload == 0 or not 0 < args.payload_size <= 0.2):
        raise InputError("--payload-size", "only with --payload" if payload == 0 else
                         f"an edge in m, > 0 and at most 0.2, got {args.payload_size:g}")
    size = args.payload_size or PAYLOAD_SIZE
    try:  # before anything moves: --out writable
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError("--out", f"cannot make {args.out}: {exc.strerror}") from None
    if not os.access(args.out, os.W_OK):
        raise InputError("--out", f"{args.out} is not writable")

    def progress(text: str) -> None:
        print(f"bob: {text}", file=sys.stderr, flush=True)

    def attach(payload: float) -> None:
        """Between the runs on the real arm: wait for the payload (the emulated arm holds
        it by itself)."""
        if args.port is None:
            return
        progress(f"fix the {payload * 1000:.0f} g payload (at most {size * 1000:.0f} mm across) "
                 f"at the tool tip, in the closed gripper, centred on the tip; then press Enter")
        try:
            input()
        except EOFError:
            raise InputError("--payload", "no Enter on standard input to say the payload is "
                             "fixed (the first run's fit is not written)") from None

    result = identify(model, plant=args.plant, port=args.port, seed=args.seed, progress=progress,
                      period=args.period, periods=args.periods, payload=payload,
                      attach=attach, velocity_gains=gains, payload_size=size)
    try:
        model_path, figures_path = write(result, args.out, args.port or "emulated")
    except OSError as exc:  # the arm is at rest by now; the fit is lost with the files
        raise InputError("--out", f"cannot write into {args.out}: {exc.strerror}") from None
    f = result.found
    print(f"identified {len(f.base)} base parameters ({int(f.well_identified().sum())} within 2 % "
          f"standard deviation) from {f.samples} samples; RMS residual "
          f"{', '.join(f'{r * 1000:.1f}' for r in f.rms)} mN m; servos' torque constants "
          f"{', '.join(f'{s:.3f}' for s in f.torque_scale)} x the model's "
          f"{'(from the payload run)' if result.payload > 0 else '(their mean taken as 1)'}; "
          f"wrote {model_path} and "
          f"{figures_path} (use it with bob run --model {model_path})")
    return 0

