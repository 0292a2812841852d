"""The emulated arm in its own process: :class:`EmulatorProcess` and ``bob emulator``.

The process is ``python -m bob_opt.emulator.process`` with a control socket (and, in
simulated time, the clock link), so it can be started from any caller (no
multiprocessing main-module rules); it prints the pseudo-terminal's path on its first
line. It runs in a session of its own: a Ctrl-C at the terminal reaches only its owner,
which then stops the emulated arm as it would stop a real one.
"""

from __future__ import annotations

import gc
import os
import socket
import subprocess
import sys
import tty
from multiprocessing.connection import Connection

from bob_opt.emulator.arm import EmulatedArm
from bob_opt.emulator.config import EmulatorConfig, add_fault_options, config_from_options
from bob_opt.emulator.scheduler import serve_realtime, serve_simulated
from bob_opt.model.arm_model import default_model


def open_pty() -> tuple[int, int, str]:
    """A raw pseudo-terminal pair: (master fd, slave fd, slave path)."""
    master, slave = os.openpty()
    tty.setraw(slave)
    tty.setraw(master)
    return master, slave, os.ttyname(slave)


def serve_forever(config: EmulatorConfig, conn=None, link: socket.socket | None = None,
                  announce=print) -> None:
    """Open a pseudo-terminal, announce its path, serve until stopped.

    Simulated time needs ``link`` (the host's clock link); without it the arm serves in
    real time whatever ``config.realtime`` says: a program that opens the port as a
    real port cannot see a simulated clock.
    """
    master, slave, path = open_pty()
    # The emulated arm is the OpenMANIPULATOR-X of the default model file; ``config.plant``
    # is how its physics differs (the plan and the controllers keep their own model).
    arm = EmulatedArm(config, default_model())
    # The serving loops make no reference cycles; a collector pause of tens of ms would
    # be a bus stall the real servos never have.
    gc.collect()
    gc.disable()
    announce(path)
    try:
        if link is not None and not config.realtime:
            serve_simulated(arm, master, link, conn)
        else:
            serve_realtime(arm, master, conn)
    finally:
        try:
            os.close(slave)
        except OSError:
            pass


class EmulatorProcess:
    """The emulated arm in its own process. Use as a context manager.

    Attributes:
        port: The pseudo-terminal to open, like ``/dev/ttyUSB0``.
        clock: The clock a bus on this arm must use: the emulator's
            :class:`~bob_opt.hardware.clock.SimulatedClock` (the default), or a
            :class:`~bob_opt.hardware.clock.WallClock` when ``config.realtime``.

    ``command(...)`` reaches :meth:`EmulatedArm.command`, at the host clock's present time.
    """

    def __init__(self, config: EmulatorConfig | None = None) -> None:
        from bob_opt.hardware.clock import SimulatedClock, WallClock

        self.config = config or EmulatorConfig()
        ours, theirs = socket.socketpair()
        args = [sys.executable, "-m", "bob_opt.emulator.process", "--control-fd",
                str(theirs.fileno()), "--config", self.config.to_json()]
        fds = [theirs.fileno()]
        link_ours = link_theirs = None
        if not self.config.realtime:
            link_ours, link_theirs = socket.socketpair()
            args += ["--link-fd", str(link_theirs.fileno())]
            fds.append(link_theirs.fileno())
        self._proc = subprocess.Popen(args, pass_fds=fds, stdout=subprocess.PIPE,
                                      stdin=subprocess.DEVNULL, text=True,
                                      start_new_session=True)
        theirs.close()
        if link_theirs is not None:
            link_theirs.close()
        self._conn = Connection(ours.detach())
        self._link = link_ours
        self.clock = SimulatedClock(link_ours) if link_ours is not None else WallClock()
        assert self._proc.stdout is not None  # piped above
        line = self._proc.stdout.readline().strip()
        if not line.startswith("/"):
            self._proc.kill()
            raise RuntimeError(f"the emulator process did not start ({line!r})")
        self.port: str = line

    def command(self, *cmd):
        mark = getattr(self.clock, "mark", None)
        if mark is not None:
            mark()
        self._conn.send(cmd)
        if not self._conn.poll(30):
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
        if self._link is not None:
            self._link.close()

    def __enter__(self) -> "EmulatorProcess":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def main(argv=None) -> None:
    import argparse

    parser = argparse.ArgumentParser(prog="bob emulator", description="the emulated arm")
    add_fault_options(parser)
    parser.add_argument("--control-fd", type=int, default=None)
    parser.add_argument("--link-fd", type=int, default=None)
    parser.add_argument("--config", default=None)
    args = parser.parse_args(argv)
    config = (EmulatorConfig.from_json(args.config) if args.config
              else config_from_options(args))
    conn = Connection(args.control_fd) if args.control_fd is not None else None
    link = socket.socket(fileno=args.link_fd) if args.link_fd is not None else None
    try:
        serve_forever(config, conn, link, announce=lambda path: print(path, flush=True))
    except KeyboardInterrupt:
        pass


if __name__ == "__main__":
    main()
