"""``bob studio``: plan as you drag, in the browser."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from bob_opt.errors import InputError


def add_parser(sub) -> None:
    """The subcommand's arguments, on ``sub`` (the ``bob`` parser's subparsers)."""
    studio = sub.add_parser("studio", help="plan as you drag: a gizmo on the tip target in a "
                            "task's scene, replanned on each release; keep moves and save them "
                            "as a task file (until Ctrl-C)")
    studio.add_argument("task", type=Path, help="a task file: its scene and start")
    studio.add_argument("--port", type=int, default=8080, help="local port (default 8080)")


def main(args: argparse.Namespace) -> int:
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

