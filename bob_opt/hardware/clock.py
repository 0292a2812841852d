"""The clock the bus and the executor read time from: one interface, two kinds.

* :class:`WallClock` -- real time (a real port, or the emulated arm in real time). The
  SDK's reply waits run on the wall clock, as dynamixel-sdk's own do.
* :class:`SimulatedClock` -- the emulated arm's clock. Time moves only by what is
  modelled: packets on the wire, the servos' Return Delay Time, the adapter's latency,
  the host's turnaround before each packet (:class:`~bob_opt.emulator.EmulatorConfig`)
  and the host's own sleeps. A reply wait is decided by the reply's simulated arrival,
  never by how long the machine took to deliver it, so a busy machine is slower, never
  different.

Both implement ``now()`` [s] and ``sleep(seconds)``, and the hooks the bus's port calls
in place of dynamixel-sdk's own timing (``begin_timeout``, ``read``, ``timed_out``,
``write``, ``clear``, ``close``, ``expect_stale``).

**No reply is taken for the wrong question.** dynamixel-sdk clears the input before
each transmit, but a reply that comes after its timeout may still be on its way then,
and would be read as the answer to the next instruction. So after a timeout (or a reply
of the wrong length, see ``expect_stale``) the next transmit first waits for a quiet
line -- no byte for :func:`quiet_time` -- and discards everything up to then.

**The link** between :class:`SimulatedClock` and the emulator is a stream socket of
fixed :data:`RECORD` s ``(kind, a, b, t)``:

* host -> emulator ``SENT (start, end, t)``: the host's bytes ``[start, end)`` of its
  output stream were sent at host time ``t`` (``start == end``: time only, a sleep);
* emulator -> host ``REPLY (end, 0, t)``: the emulator's bytes up to offset ``end`` of
  its output reach the host at ``t``;
* emulator -> host ``DONE (consumed, 0, t)``: the emulator has taken in and answered the
  host's bytes up to ``consumed``; the last instruction among them was in at ``t``.

The host sends ``SENT`` before writing the bytes, and the emulator reads the link after
the port, so every packet it parses has its time.
"""

from __future__ import annotations

import os
import select
import socket
import struct
import time
from collections import deque
from typing import Protocol

RECORD = struct.Struct("<Bqqd")
SENT, REPLY, DONE = 1, 2, 3

#: How long [s] a simulated-time wait may take on the wall clock before the emulated
#: arm counts as gone: generous, because a slow machine is slower, never wrong.
WALL_TIMEOUT = 30.0


def quiet_time(latency_ms: float) -> float:
    """The quiet line [s] awaited after a timeout: 2 ms plus the adapter's latency."""
    return 0.002 + latency_ms * 1e-3


def _write_all(fd: int, data) -> int:
    """All of ``data`` to the descriptor ``fd`` (waiting while a non-blocking one is full)."""
    written = 0
    while written < len(data):
        try:
            written += os.write(fd, data[written:])
        except BlockingIOError:
            select.select([], [fd], [], 0.01)
    return written


class Clock(Protocol):
    """What the bus and the executor need of a clock: the time [s], a sleep, and whether
    it is the emulated arm's simulated clock (``simulated``) or the wall clock. The
    port's hooks (``begin_timeout`` and the rest) are the bus's business."""

    simulated: bool

    def now(self) -> float: ...

    def sleep(self, seconds: float) -> None: ...


class WallClock:
    """Real time: ``time.perf_counter``, and dynamixel-sdk's wall-clock reply waits.

    Reading: the port is polled while a reply can still be on the wire (its wire time
    plus 2 ms), so it is seen the moment it lands; after that, each empty read waits up
    to 0.2 ms in select, so a reply held by an adapter's latency timer does not cost a
    core spinning.
    """

    simulated = False

    def __init__(self) -> None:
        self._poll_until = 0.0
        self._stale = False

    def now(self) -> float:
        return time.perf_counter()

    def sleep(self, seconds: float) -> None:
        time.sleep(max(0.0, seconds))

    # ------------------------------------------------------------------ port hooks

    def begin_timeout(self, port, timeout_ms: float, wire_ms: float = 0.0) -> None:
        port.packet_start_time = port.getCurrentTime()
        port.packet_timeout = timeout_ms
        self._poll_until = time.perf_counter() + (wire_ms + 2.0) * 1e-3

    def timed_out(self, port) -> bool:
        if port.getTimeSinceStart() > port.packet_timeout:
            port.packet_timeout = 0
            self._stale = True
            return True
        return False

    def read(self, port, length: int) -> bytes:
        data = port.ser.read(length)
        if not data and time.perf_counter() > self._poll_until:
            select.select([port.ser.fileno()], [], [], 0.0002)
            data = port.ser.read(length)
        return data

    def write(self, port, data: bytes) -> int:
        """All of ``data``, straight to the port's descriptor (pyserial's own write adds a
        select and a byte-by-byte copy per call)."""
        fd = getattr(port.ser, "fd", None)
        if fd is None:  # not a POSIX serial port: pyserial's own write
            return port.ser.write(data)
        return _write_all(fd, data)

    def clear(self, port) -> None:
        """Before a transmit: drop the input, after a quiet line if a reply may be late."""
        if self._stale:
            self._stale = False
            quiet = quiet_time(port.latency_ms)
            fd = port.ser.fileno()
            while select.select([fd], [], [], quiet)[0]:
                if not port.ser.read(4096):
                    break
        port.ser.reset_input_buffer()

    def close(self, port) -> None:
        pass

    def expect_stale(self) -> None:
        """A reply did not fit its question: wait for a quiet line before the next."""
        self._stale = True


class SimulatedClock:
    """The emulated arm's clock, over the link described in the module docstring.

    Args:
        link: The host end of the emulator's link socket.
        wall_timeout: Wall-clock seconds a wait may take before the emulated arm counts
            as gone (an ``OSError``, which the bus reports as a :class:`BusError`).
    """

    simulated = True

    def __init__(self, link: socket.socket, wall_timeout: float = WALL_TIMEOUT) -> None:
        self._link = link
        self._wall_timeout = wall_timeout
        self._t = 0.0
        self._tx = 0  # bytes the host has written
        self._consumed = 0  # of those, taken in and answered by the emulator
        self._t_in = 0.0  # when the last instruction among them was in
        self._emitted = 0  # bytes the emulator has written
        self._received = 0  # of those, read from the port by the host
        self._delivered = 0  # of those, handed to dynamixel-sdk (or discarded)
        self._buf = bytearray()  # emulator bytes [delivered, received)
        self._segments: deque[tuple[int, float]] = deque()  # (end offset, arrival), undelivered
        self._timeout: float | None = None
        self._deadline = float("inf")
        self._stale = False
        self._clear_at: float | None = None  # a clear of the input at this time, pending
        self._records = bytearray()
        self._records_out = bytearray()  # SENT records not yet on the link
        self._out = bytearray()  # host bytes not yet on the port
        self._out_fd = -1

    def now(self) -> float:
        return self._t

    def sleep(self, seconds: float) -> None:
        """Let ``seconds`` of simulated time pass; the emulator's physics runs through them."""
        self._t += max(0.0, seconds)
        self.mark()

    def mark(self) -> None:
        """Tell the emulator the host's time (before a command on its control socket)."""
        self._records_out += RECORD.pack(SENT, self._tx, self._tx, self._t)
        self._flush()

    # ------------------------------------------------------------------ port hooks

    def begin_timeout(self, port, timeout_ms: float, wire_ms: float = 0.0) -> None:
        # counted from when the instruction just written was in; resolved in _sync
        self._timeout = timeout_ms * 1e-3

    def timed_out(self, port) -> bool:
        self._sync(port)
        if self._segments and self._segments[0][1] <= max(self._t, self._deadline):
            return False
        self._t = max(self._t, self._deadline)
        self._stale = True
        return True

    def read(self, port, length: int) -> bytes:
        self._sync(port)
        available = self._delivered
        for end, arrival in self._segments:
            if arrival > self._t:
                break
            available = end
        if available == self._delivered and self._segments:
            end, arrival = self._segments[0]
            if arrival <= self._deadline:  # wait for it
                self._t = max(self._t, arrival)
                available = end
        n = min(length, available - self._delivered)
        return self._take(n)

    def write(self, port, data: bytes) -> int:
        """Queue ``data`` at the host's present time; it goes to the port, with its
        ``SENT`` record, before anything waits on the emulator (:meth:`_flush`)."""
        self._records_out += RECORD.pack(SENT, self._tx, self._tx + len(data), self._t)
        self._out += data
        self._out_fd = port.ser.fileno()
        self._tx += len(data)
        return len(data)

    def clear(self, port) -> None:
        """Drop the input that has arrived by now: at the next sync, exactly, so a
        transmit need not wait for the emulator (what arrives later is answers to what
        is sent from now on, or late). After a timeout, first a quiet line."""
        if self._stale:
            self._stale = False
            self._sync(port)
            last = self._segments[-1][1] if self._segments else self._t
            self._t = max(self._t, last) + quiet_time(port.latency_ms)
            self._take(self._received - self._delivered)
            return
        self._clear_at = self._t

    def close(self, port) -> None:
        """Take in everything the emulator has sent, so the streams stay in step."""
        try:
            self._sync(port)
        except OSError:
            pass
        self._take(self._received - self._delivered)

    def expect_stale(self) -> None:
        self._stale = True

    # ------------------------------------------------------------------ the link

    def _take(self, n: int) -> bytes:
        out = bytes(self._buf[:n])
        del self._buf[:n]
        self._delivered += n
        while self._segments and self._segments[0][0] <= self._delivered:
            self._segments.popleft()
        return out

    def _flush(self) -> None:
        """Send the queued records, then the queued bytes (the emulator reads the link
        after the port, so every packet it parses has its time). A transmit that needs
        no answer (a sync write) thus shares one wake-up of the emulator with the
        instruction after it, and the outcome is the same: time is in the records."""
        try:
            if self._records_out:
                self._link.sendall(bytes(self._records_out))
                self._records_out.clear()
            if self._out:
                _write_all(self._out_fd, self._out)
                self._out.clear()
        except OSError as exc:
            raise OSError(f"the emulated arm is gone ({exc})") from None

    def _sync(self, port) -> None:
        """Wait until the emulator has answered everything sent and its bytes are read."""
        if (self._consumed == self._tx and self._received == self._emitted and not self._out
                and not self._records_out and self._clear_at is None and self._timeout is None):
            return  # in step already (the second and later reads of a transaction)
        self._flush()
        wall_deadline = time.monotonic() + self._wall_timeout
        while self._consumed < self._tx:
            self._receive_records(wall_deadline)
        fd = port.ser.fileno()
        while self._received < self._emitted:
            left = wall_deadline - time.monotonic()
            if left <= 0 or not select.select([fd], [], [], left)[0]:
                raise OSError(f"the emulated arm's replies did not arrive within "
                              f"{self._wall_timeout:.0f} s (wall clock)")
            data = os.read(fd, self._emitted - self._received)
            if not data:
                raise OSError("the emulated arm's port closed")
            self._buf += data
            self._received += len(data)
        if self._clear_at is not None:
            arrived = self._delivered
            for end, arrival in self._segments:
                if arrival > self._clear_at:
                    break
                arrived = end
            self._take(arrived - self._delivered)
            self._clear_at = None
        if self._timeout is not None:
            self._deadline = self._t_in + self._timeout
            self._timeout = None

    def _receive_records(self, wall_deadline: float) -> None:
        left = wall_deadline - time.monotonic()
        if left <= 0 or not select.select([self._link], [], [], left)[0]:
            raise OSError(f"the emulated arm did not answer within {self._wall_timeout:.0f} s "
                          f"(wall clock)")
        data = self._link.recv(65536)
        if not data:
            raise OSError("the emulated arm's port vanished")
        self._records += data
        size = RECORD.size
        n = len(self._records) // size
        for k in range(n):
            kind, a, _, t = RECORD.unpack_from(self._records, k * size)
            if kind == REPLY:
                self._segments.append((a, t))
                self._emitted = a
            elif kind == DONE:
                self._consumed, self._t_in = a, t
        del self._records[:n * size]
