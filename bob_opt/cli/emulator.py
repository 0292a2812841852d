"""``bob emulator``: serve the emulated arm on a pseudo-terminal."""

from __future__ import annotations

import argparse
import sys


def add_parser(sub) -> None:
    """The subcommand's arguments, on ``sub`` (the ``bob`` parser's subparsers)."""
    from bob_opt.emulator.config import add_fault_options

    emu = sub.add_parser("emulator", help="serve the emulated arm on a pseudo-terminal "
                         "(real time), with faults to inject")
    add_fault_options(emu)


def main(args: argparse.Namespace) -> int:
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

