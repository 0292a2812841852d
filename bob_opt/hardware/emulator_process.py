"""The emulated arm in its own process: ``bob emulator`` and :class:`EmulatorProcess`.

The process is ``python -m bob_opt.hardware.emulator_process`` with a control socket, so
it can be started from any caller (no multiprocessing main-module rules); it prints the
pseudo-terminal's path on its first line.
"""

from __future__ import annotations

import gc
import json
import os
import socket
import subprocess
import sys
from dataclasses import asdict, replace
from multiprocessing.connection import Connection

from bob_opt.hardware.emulator import REST_POSE, EmulatedArm, EmulatorConfig, open_pty


def config_to_json(config: EmulatorConfig) -> str:
    d = asdict(config)
    d["overload_at"] = {str(k): v for k, v in config.overload_at.items()}
    d["silent_at"] = {str(k): v for k, v in config.silent_at.items()}
    return json.dumps(d)


def config_from_json(text: str) -> EmulatorConfig:
    d = json.loads(text)
    d["overload_at"] = {int(k): v for k, v in d.get("overload_at", {}).items()}
    d["silent_at"] = {int(k): v for k, v in d.get("silent_at", {}).items()}
    d["q0"] = tuple(d.get("q0", REST_POSE))
    return EmulatorConfig(**d)


def serve_forever(config: EmulatorConfig, conn=None, announce=print) -> None:
    """Open a pseudo-terminal, announce its path, serve until stopped."""
    master, slave, path = open_pty()
    arm = EmulatedArm(config)
    # The serving loop makes no reference cycles; a collector pause of tens of ms would
    # be a bus stall the real servos never have.
    gc.collect()
    gc.disable()
    announce(path)
    try:
        arm.serve(master, conn)
    finally:
        for fd in (master, slave):
            try:
                os.close(fd)
            except OSError:
                pass


class EmulatorProcess:
    """The emulated arm in its own process; ``port`` is the path to open.

    Started as ``python -m bob_opt.hardware.emulator`` with a control socket, so it works
    from any caller (no multiprocessing main-module rules). Use as a context manager;
    ``command(...)`` reaches :meth:`EmulatedArm.command`.
    """

    def __init__(self, config: EmulatorConfig | None = None) -> None:
        self.config = config or EmulatorConfig()
        ours, theirs = socket.socketpair()
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "bob_opt.hardware.emulator_process", "--control-fd",
             str(theirs.fileno()), "--config", config_to_json(self.config)],
            pass_fds=[theirs.fileno()], stdout=subprocess.PIPE, stdin=subprocess.DEVNULL,
            text=True)
        theirs.close()
        self._conn = Connection(ours.detach())
        line = self._proc.stdout.readline().strip()
        if not line.startswith("/"):
            self._proc.kill()
            raise RuntimeError(f"the emulator process did not start ({line!r})")
        self.port: str = line

    def command(self, *cmd):
        self._conn.send(cmd)
        if not self._conn.poll(10):
            raise RuntimeError("the emulator did not answer")
        out = self._conn.recv()
        if isinstance(out, Exception):
            raise out
        return out

    @property
    def alive(self) -> bool:
        return self._proc.poll() is None

    def close(self) -> None:
        if self.alive:
            try:
                self._conn.send(("stop",))
                self._conn.poll(2)
            except (BrokenPipeError, OSError, EOFError):
                pass
            try:
                self._proc.wait(2)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait(2)
        if self._proc.stdout:
            self._proc.stdout.close()
        self._conn.close()

    def __enter__(self) -> "EmulatorProcess":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def main(argv=None) -> None:
    import argparse

    parser = argparse.ArgumentParser(prog="bob emulator", description="the emulated arm")
    parser.add_argument("--baud", type=int, default=None)
    parser.add_argument("--control-fd", type=int, default=None)
    parser.add_argument("--config", default=None)
    args = parser.parse_args(argv)
    config = config_from_json(args.config) if args.config else EmulatorConfig()
    if args.baud:
        config = replace(config, baud=args.baud)
    conn = Connection(args.control_fd) if args.control_fd is not None else None
    try:
        serve_forever(config, conn, announce=lambda path: print(path, flush=True))
    except KeyboardInterrupt:
        pass


if __name__ == "__main__":
    main()
