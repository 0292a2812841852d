"""When the emulated arm answers: simulated time (the default) or real time.

**Simulated time** (:func:`serve_simulated`): the emulator waits for the host, never for
the clock. Each instruction packet's first byte goes on the bus at the host's time for
it (the link's ``SENT`` record, :mod:`bob_opt.hardware.clock`) plus the configured host
overhead, or when the bus is free; the physics is stepped up to when the packet is in;
the replies are written at once, each with its simulated arrival on the link. The
outcome is a function of the packets alone: the same on a busy machine as on an idle one.

**Real time** (:func:`serve_realtime`): replies are written when their last byte would
arrive on the wall clock, and the physics keeps to the wall clock on its 1 ms step. One
Python process is blind to the port while it steps, so steps go where they cannot delay
a packet -- while the host waits for replies (protocol 2.0 is half duplex), in the room
before the next reply is due -- and the port is polled for 1 ms after each reply. When
the emulator has been away (descheduled, or busy), it first takes in what arrived
meanwhile and only then advances its physics, so its own stall neither trips a Bus
Watchdog nor stops a joint the host kept commanding.
"""

from __future__ import annotations

import logging
import os
import select
import socket
import time
from collections import deque

from bob_opt.emulator.arm import EmulatedArm
from bob_opt.emulator.dispatch import Dispatcher
from bob_opt.hardware.clock import DONE, RECORD, REPLY, SENT

log = logging.getLogger(__name__)

#: [s] The shortest reply timeout dynamixel-sdk uses (2 ms plus wire time and latency):
#: replies that end within this of their instruction are read by the host before it
#: times out, so the physics may run ahead to their end (_SimulatedServer.look_ahead).
LOOKAHEAD_WINDOW = 0.002


def _command(arm: EmulatedArm, conn, lateness: deque | None = None,
             burden: list[float] | None = None) -> bool:
    """Answer one control command; False to stop serving.

    Real time only (given ``lateness``, the replies' write time minus their due time, and
    ``burden``, the extra wall time each physics step costs): ``("lateness",)`` gives its
    median, p95 and count; ``("stall", seconds)`` makes the emulator sleep as if
    descheduled, and ``("burden", seconds)`` makes every physics step that much slower, as
    on a machine too busy to keep up (both for tests of what it does then)."""
    try:
        cmd = conn.recv()
    except (EOFError, OSError):
        return False  # the owner is gone
    if cmd[0] == "stop":
        conn.send(True)
        return False
    if lateness is not None and cmd[0] == "stall":
        conn.send(True)
        time.sleep(float(cmd[1]))
        return True
    if burden is not None and cmd[0] == "burden":
        burden[0] = float(cmd[1])
        conn.send(True)
        return True
    if lateness is not None and cmd[0] == "lateness":
        late = sorted(lateness) or [0.0]
        conn.send({"median": late[len(late) // 2], "p95": late[int(0.95 * (len(late) - 1))],
                   "n": len(lateness)})
        return True
    try:
        conn.send(arm.command(cmd))
    except Exception as exc:  # noqa: BLE001 - report API misuse to the caller
        conn.send(exc)
    return True


# ------------------------------------------------------------------ simulated time


class _SimulatedServer:
    def __init__(self, arm: EmulatedArm, fd: int, link: socket.socket, conn) -> None:
        self.arm = arm
        self.bus = Dispatcher(arm)
        self.fd = fd
        self.link = link
        self.conn = conn
        self.overhead = arm.config.host_overhead
        self.consumed = 0  # host bytes taken in
        self.emitted = 0  # bytes written to the port
        self.sent: deque[tuple[int, float]] = deque()  # (start offset, host time)
        self.sent_end = 0  # end of the host's output, as far as the link has said
        self.host_t = 0.0  # the host's latest time
        self.t_in = 0.0
        self.warned = False
        self._records = bytearray()
        link.setblocking(False)

    def read_link(self) -> bool:
        """Take in every record waiting on the link; False when the host has gone. (One
        read takes all that waits unless it fills the buffer: no second read to find the
        link empty, once per cycle.)"""
        while True:
            try:
                data = self.link.recv(65536)
            except BlockingIOError:
                return True
            if not data:
                return False
            self._records += data
            size = RECORD.size
            n = len(self._records) // size
            for k in range(n):
                kind, a, b, t = RECORD.unpack_from(self._records, k * size)
                if kind == SENT:
                    if b > a:
                        self.sent.append((a, t))
                    self.sent_end = max(self.sent_end, b)
                    self.host_t = max(self.host_t, t)
            del self._records[:n * size]
            if len(data) < 65536:
                return True

    def host_time_for(self, start: int) -> float:
        """The host's time for the packet starting at offset ``start``."""
        sent = self.sent
        while len(sent) > 1 and sent[1][0] <= start:
            sent.popleft()
        if sent and sent[0][0] <= start:
            return sent[0][1]
        if not self.warned:
            self.warned = True
            log.warning("emulator: a packet came without its time on the clock link: the "
                        "emulated arm runs in simulated time, so open it with its clock "
                        "(EmulatorProcess.clock), or start it in real time")
        return self.host_t

    def read_port(self) -> bool:
        """Take in and answer what is on the port; False when the port is gone."""
        try:
            data = os.read(self.fd, 65536)
        except OSError:
            return False
        if not data:
            return False
        self.read_link()  # the records for these bytes were sent before them
        arm, bus = self.arm, self.bus
        replies = bytearray()
        records = bytearray()
        for packet in bus.parser.packets(data):
            t_start = self.host_time_for(packet.start) + self.overhead
            self.t_in, out = bus.handle(packet, t_start, before=arm.advance_to)
            for arrival, reply in out:
                replies += reply
                records += RECORD.pack(REPLY, self.emitted + len(replies), 0, arrival)
            if arm.vanished:
                return False
        self.consumed += len(data)
        records += RECORD.pack(DONE, self.consumed, 0, self.t_in)
        try:
            if replies:
                os.write(self.fd, bytes(replies))
            self.emitted += len(replies)
            self.link.sendall(bytes(records))
        except OSError:
            return False
        if replies:
            self.look_ahead()
        return True

    def look_ahead(self) -> None:
        """While the host reads the replies and works out its next command, step the
        physics up to where the replies end on the bus (``bus_free``): no instruction
        can be in before that, and a host that has read its replies is at that time or
        later, so these steps are the ones the next packet or command would have taken
        -- the same steps, taken while the host computes. Not after a reply slower than
        any reply timeout (a late-servo fault: the host may have given up before it), nor
        into the port's vanishing."""
        arm = self.arm
        until = self.bus.bus_free
        if until - self.t_in > LOOKAHEAD_WINDOW:
            return
        if arm.vanish_at is not None:
            until = min(until, arm.vanish_at - 2e-12)
        arm.advance_to(until)

    def catch_up(self) -> bool:
        """Take in everything the host has said it sent, then run the physics to the
        host's time (before a control command)."""
        while self.consumed < self.sent_end:
            if not select.select([self.fd], [], [], 30.0)[0] or not self.read_port():
                return False
        self.arm.advance_to(self.host_t)
        return not self.arm.vanished

    def serve(self) -> None:
        # The link is read after the port (its records for the bytes read are there by
        # then) and before a command; it needs no wake-up of its own.
        watched = [self.fd] + ([self.conn] if self.conn is not None else [])
        while True:
            ready, _, _ = select.select(watched, [], [])
            if self.fd in ready and not self.read_port():
                return
            if self.conn is not None and self.conn in ready:
                if not self.read_link() or not self.catch_up():
                    return
                if not _command(self.arm, self.conn):
                    return


def serve_simulated(arm: EmulatedArm, fd: int, link: socket.socket, conn=None) -> None:
    """Serve the bus on ``fd`` (a pty master) in simulated time until stopped, the host
    goes, or the port vanishes (then ``fd`` and ``link`` are closed)."""
    server = _SimulatedServer(arm, fd, link, conn)
    try:
        server.serve()
    finally:
        if arm.vanished:
            log.info("emulator: the port vanishes at t = %.3f s", arm.sim_time)
        for close in (lambda: os.close(fd), link.close):
            try:
                close()
            except OSError:
                pass


# ------------------------------------------------------------------ real time


def serve_realtime(arm: EmulatedArm, fd: int, conn=None, stop_after: float | None = None) -> None:
    """Serve the bus on ``fd`` (a pty master) against the wall clock until stopped, the
    owner goes, or the port vanishes (then ``fd`` is closed).

    The replies to an instruction are due at its arrival plus the wire times; the
    arrival is when the emulator saw the bytes, never earlier, so the pseudo-terminal's
    own delivery delay (tens of microseconds each way) is charged to the host, as an
    adapter's would be. The physics steps once it has fallen ``max_lag`` behind, so its
    state is at most that old.
    """
    bus = Dispatcher(arm)
    t0 = time.perf_counter()
    clock = time.perf_counter
    pending: list[tuple[float, bytes]] = []  # (due, packet)
    step = arm.config.step
    spin = 0.0003  # replies due sooner than this are waited for by spinning
    watch = 0.001  # the port is polled for this long after each reply
    max_lag = 4 * step
    step_cost = 2e-4  # running estimate of one physics step's duration [s]
    room = 1.5 * step_cost + 5e-5  # time before a reply's due time that a step needs
    last_reply = -1.0
    lateness: deque[float] = deque(maxlen=20_000)  # reply write - when it was due [s]
    burden = [0.0]  # extra wall time per physics step [s] (a test's busy machine)

    def take_in(timeout: float) -> bool:
        before = clock() - t0
        ready, _, _ = select.select([fd], [], [], timeout)
        after = clock() - t0
        if not ready:
            return True
        try:
            data = os.read(fd, 4096)
        except OSError:
            return False
        # Arrival: when select woke for the bytes, or, if they were already waiting,
        # when select was entered -- never earlier than they were.
        arrival = after if after - before > 1e-5 else before
        for packet in bus.parser.packets(data):
            _, out = bus.handle(packet, arrival)
            pending.extend(out)
        pending.sort(key=lambda item: item[0])
        return True

    try:
        while True:
            now = clock() - t0
            # Replies first, on time: spin for the last fraction of a millisecond.
            while pending and pending[0][0] - now < spin:
                due, packet = pending[0]
                if arm.sim_time + step <= now and due - now > room:
                    break  # a physics step fits first
                while clock() - t0 < due:
                    pass
                pending.pop(0)
                lateness.append(clock() - t0 - due)
                try:
                    os.write(fd, packet)
                except OSError:
                    return
                now = last_reply = clock() - t0
            steps = 0
            while arm.sim_time + step <= now:
                if now - arm.sim_time < max_lag:
                    if not pending:
                        break  # keep watching the port
                    if pending[0][0] - now < room:
                        break  # no room before the next reply
                else:
                    # away for a while (descheduled, or a machine too busy to keep up):
                    # what arrived meanwhile counts first, before each step, so that
                    # catching up never outruns the host's packets into a watchdog,
                    # and replies still go out on time, from a state that is behind
                    if not take_in(0.0):
                        return
                    if (pending and pending[0][0] - now < spin) or steps == 20:
                        break  # and the owner's commands are looked at every 20 steps
                steps += 1
                began = clock()
                arm.step_physics()
                while clock() - began < burden[0]:
                    pass
                took = clock() - began
                step_cost = 0.9 * step_cost + 0.1 * took if took < 4 * step_cost else step_cost
                room = 1.5 * step_cost + 5e-5
                now = clock() - t0
            if arm.vanished:
                log.info("emulator: the port vanishes at t = %.3f s", arm.sim_time)
                return
            if conn is not None and conn.poll() and not _command(arm, conn, lateness, burden):
                return
            if stop_after is not None and now > stop_after:
                return
            if pending:
                next_event = min(pending[0][0] - spin, max(arm.sim_time + step, now))
            elif now - last_reply < watch:
                next_event = now  # poll
            else:
                next_event = arm.sim_time + max_lag
            timeout = max(0.0, next_event - (clock() - t0))
            if timeout <= 0.0:
                os.sched_yield()  # polling: let the kernel's pty work run on this core
            if not take_in(min(timeout, 0.001)):
                return
    finally:
        try:
            os.close(fd)
        except OSError:
            pass
