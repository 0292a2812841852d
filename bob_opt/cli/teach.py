"""``bob teach``: hold the arm weightless and record waypoints by hand."""

from __future__ import annotations

import argparse
import contextlib
import sys
from pathlib import Path

from bob_opt.hardware.control_table import DEFAULT_BAUD


def add_parser(sub) -> None:
    """The subcommand's arguments, on ``sub`` (the ``bob`` parser's subparsers)."""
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


def main(args: argparse.Namespace) -> int:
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

