"""One stop path: a request set by SIGINT or SIGTERM, checked by the control loop.

A signal must not raise inside a reply wait (dynamixel-sdk would be left mid-transaction
with its port marked busy, and the stop's own writes refused), so while
:func:`stop_on_signals` is active the handlers only set :class:`StopRequest`; the loop
checks it every cycle, between transactions, and stops the arm itself. A second signal
only repeats the request.

Outside the motion, :func:`install_process_handlers` (``bob`` installs them first
thing) makes SIGTERM act as SIGINT does, for the whole life of the process: a
``KeyboardInterrupt`` naming the signal, wherever the program is (loading, planning,
timing, verifying, writing), so that every stage ends at once through the same clean-up.
:func:`held_signals` holds them over a short critical section (the final record).
"""

from __future__ import annotations

import contextlib
import signal
import threading
from typing import Iterator


class StopRequest:
    """Set when the run must stop. ``signal`` names the signal that asked, if any."""

    def __init__(self) -> None:
        self.signal: int | None = None

    @property
    def requested(self) -> bool:
        return self.signal is not None

    def request(self, signum: int = signal.SIGINT) -> None:
        self.signal = signum

    @property
    def reason(self) -> str:
        if self.signal is None:
            return "not requested"
        return f"{signal.Signals(self.signal).name} received"


#: The signals that stop a run.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_received: list[int] = []  # every stop signal the process handlers saw, in order
_held: list[bool] = []  # non-empty: inside held_signals


def _raise(signum: int, frame) -> None:
    _received.append(signum)
    if _held:
        return  # held_signals raises it at its end
    raise KeyboardInterrupt(f"{signal.Signals(signum).name} received")


def install_process_handlers() -> None:
    """SIGINT and SIGTERM raise ``KeyboardInterrupt`` (naming the signal), from now on
    (main thread only)."""
    if threading.current_thread() is threading.main_thread():
        for s in STOP_SIGNALS:
            signal.signal(s, _raise)


def last_signal() -> str:
    """The last stop signal the process handlers saw, e.g. ``"SIGTERM received"``."""
    return f"{signal.Signals(_received[-1]).name} received" if _received else "KeyboardInterrupt"


@contextlib.contextmanager
def held_signals() -> Iterator[None]:
    """Within the block a stop signal is only noted; at its end, if one came, it is
    raised (``KeyboardInterrupt``). For what must finish once begun, and is short."""
    before = len(_received)
    _held.append(True)
    try:
        yield
    finally:
        _held.pop()
    if len(_received) > before and not _held:
        raise KeyboardInterrupt(last_signal())


@contextlib.contextmanager
def stop_on_signals(signals=(signal.SIGINT, signal.SIGTERM)) -> Iterator[StopRequest]:
    """Within the block, the signals set the yielded request instead of raising.
    Outside the main thread there are no handlers to install: the request is returned
    unchanged (a caller may still set it)."""
    request = StopRequest()
    if threading.current_thread() is not threading.main_thread():
        yield request
        return
    def handler(signum, frame):
        _received.append(signum)
        request.request(signum)

    previous = {s: signal.signal(s, handler) for s in signals}
    try:
        yield request
    finally:
        for s, old in previous.items():
            signal.signal(s, old)
