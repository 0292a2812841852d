"""``bob view``: a run or a task's plan in 3-D, on a local viser server."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from bob_opt.errors import InputError


def add_parser(sub) -> None:
    """The subcommand's arguments, on ``sub`` (the ``bob`` parser's subparsers)."""
    view = sub.add_parser("view", help="show a run (its output directory) or a task's plan in 3-D "
                          "on a local viser server, until Ctrl-C")
    view.add_argument("what", type=Path, help="a run's output directory, or a task file")
    view.add_argument("--plan-only", action="store_true",
                      help="with a task file: plan it and show the plan (the default for a task)")
    view.add_argument("--port", type=int, default=8080, help="local port (default 8080)")


def main(args: argparse.Namespace) -> int:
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

