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
