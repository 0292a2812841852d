"""One stop path: a request set by SIGINT or SIGTERM, checked by the control loop.

A signal must not raise inside a reply wait (dynamixel-sdk would be left mid-transaction
with its port marked busy, and the stop's own writes refused), so while
:func:`stop_on_signals` is active the handlers only set :class:`StopRequest`; the loop
checks it every cycle, between transactions, and stops the arm itself. A second signal
only repeats the request.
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


@contextlib.contextmanager
def stop_on_signals(signals=(signal.SIGINT, signal.SIGTERM)) -> Iterator[StopRequest]:
    """Within the block, the signals set the yielded request instead of raising.
    Outside the main thread there are no handlers to install: the request is returned
    unchanged (a caller may still set it)."""
    request = StopRequest()
    if threading.current_thread() is not threading.main_thread():
        yield request
        return
    previous = {s: signal.signal(s, lambda signum, frame: request.request(signum)) for s in signals}
    try:
        yield request
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
