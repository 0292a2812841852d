"""The timing methods by name (light: task files and the command line check names here
without loading the timing code)."""

from __future__ import annotations

#: Every timing method by name (see :func:`bob_opt.timing.time_path`).
METHODS = (
    "quintic-linear",
    "quintic-velocity",
    "quintic-acceleration",
    "quintic-scaled",
    "toppra",
    "toppra-torque",
    "toppra-jerk",
    "topp3",
    "ruckig",
)
#: The methods a task file or ``bob run --timing`` may name: the quintic heuristics as
#: the BOB report has them are scaled to the limits when a plan is timed.
RUN_TIMINGS = tuple(m for m in METHODS if m != "quintic-scaled")


def check_torque_margin(value: float, key: str = "torque_margin") -> float:
    """``value`` if it is a share of the servos' speed-torque line, in (0, 1]; else an
    :class:`~bob_opt.errors.InputError` naming ``key``."""
    if not 0.0 < value <= 1.0:
        from bob_opt.errors import InputError

        raise InputError(key, f"must be in (0, 1], got {value!r}")
    return value
