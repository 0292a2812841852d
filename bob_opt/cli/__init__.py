"""The ``bob`` command line: one module per subcommand (its ``add_parser(sub)`` and its
``main(args)``), and here the parser that gathers them and :func:`main`. Every BobError
becomes one line on stderr and its exit code.

A subcommand module imports only what its arguments need; what it runs is imported when
it runs, so that ``bob --help`` and a bad task file's error come at once.
"""

from __future__ import annotations

import argparse
import logging
import sys
from typing import Sequence

from bob_opt import __version__
from bob_opt.cli import bench, emulator, export, identify, meshes, plot, run, studio, teach, view
from bob_opt.errors import EXIT_INTERRUPTED, BobError

log = logging.getLogger("bob_opt")

#: The subcommands, in the order ``bob --help`` lists them: {name: its module}.
COMMANDS = {"run": run, "teach": teach, "view": view, "studio": studio, "identify": identify,
            "plot": plot, "emulator": emulator, "meshes": meshes, "export": export,
            "bench": bench}


def parser() -> argparse.ArgumentParser:
    """The ``bob`` parser, every subcommand's arguments on it."""
    top = argparse.ArgumentParser(prog="bob", description="bob_opt motion stack for the "
                                  "OpenMANIPULATOR-X")
    top.add_argument("-v", "--verbose", action="store_true", help="log details")
    top.add_argument("--version", action="version", version=f"bob_opt {__version__}")
    sub = top.add_subparsers(dest="command", required=True)
    for module in COMMANDS.values():
        module.add_parser(sub)
    return top


def main(argv: Sequence[str] | None = None) -> int:
    from bob_opt.control.stop import install_process_handlers, last_signal

    install_process_handlers()  # SIGTERM as SIGINT, for the life of the process
    try:
        return _main(argv)
    except KeyboardInterrupt:  # an interrupt before or after a command's own handling
        print(f"bob: interrupted ({last_signal()})", file=sys.stderr)
        return EXIT_INTERRUPTED




def _main(argv: Sequence[str] | None) -> int:
    args = parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    from bob_opt.control.stop import last_signal

    try:
        return COMMANDS[args.command].main(args)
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
