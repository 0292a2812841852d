"""The flight recorder: a run's record on disk from its first second, whatever ends it.

``bob run`` opens a :class:`FlightRecorder` on its output directory before anything
else. From then on the directory always says where the run is:

* ``report.json`` is written at once with status ``running`` and the stage (loading,
  start-up, planning, timing, verifying, moving, writing), rewritten at every change of
  stage and replaced by the final report at the end, each time atomically (a temporary
  file renamed over it): a reader sees one whole report or the one before, never half.
  A report still saying ``running`` after the process is gone is an incomplete run (the
  process was killed; ``pid`` says which).
* ``executed.csv`` is streamed while the arm moves, one row per control cycle, and
  handed to the operating system at least every :data:`FLUSH_EVERY` of wall time and at
  every phase boundary, so a killed process leaves every cycle up to then. Its bytes
  are those :func:`executed_row` writes, the same as a report written after the run.
* ``events.jsonl``: one JSON object per line -- stage changes, phase starts, the fault,
  the stop's read-back -- each with its wall-clock time.

The directory is checked writable before anything moves (an :class:`InputError` on
``--out``). Files an earlier run left there (:data:`OUTPUTS`) are removed first, so no
stale file sits beside a new report; other files are left alone.

A write that fails while the arm moves (a full disk) is a :class:`RecordError`: the
control loop stops the arm as for any fault, and the run exits non-zero.
"""

from __future__ import annotations

import json
import os
import time
from functools import lru_cache
from pathlib import Path

import numpy as np

from bob_opt.errors import InputError, RecordError

#: [s] of wall time between two hand-overs of executed.csv to the operating system, at
#: most (a control cycle past this flushes): half the 100 ms a kill may lose.
FLUSH_EVERY = 0.05
#: Every file ``bob run`` writes into its output directory: removed before a new run.
OUTPUTS = ("report.json", "trajectory.csv", "executed.csv", "events.jsonl", "joints.png",
           "tracking.png", "scene.png", "drawing.png", "squares.png", "replay.html")
#: executed.csv's columns. t: the bus clock since the first phase began (one row per
#: control cycle, so one per time); t_phase: the phase trajectory's own time.
EXECUTED_HEADER = ("t,phase,t_phase,q_des1,q_des2,q_des3,q_des4,q1,q2,q3,q4,v_ff1,v_ff2,v_ff3,"
                   "v_ff4,v_cmd1,v_cmd2,v_cmd3,v_cmd4,e1,e2,e3,e4,stale\n")

_open = open  # the recorder's only way to open a file (a test replaces it with a full disk)


def executed_row(t_bus: float, phase: int, row) -> str:
    """One line of executed.csv: ``row`` is a cycle as the executor records it,
    (t, q_des, q, v_ff, v_cmd, e, stale, gripper)."""
    t, q_des, q, v_ff, v_cmd, e, stale = row[:7]
    values = [float(t_bus), int(phase), float(t)]
    for column in (q_des, q, v_ff, v_cmd, e):
        values += column.tolist() if isinstance(column, np.ndarray) else map(float, column)
    values.append(int(stale))
    return _row_format(len(values) - 4) % tuple(values)


@lru_cache(maxsize=8)
def _row_format(n: int) -> str:
    """executed.csv's line for ``n`` float columns after t: one %-format, in C."""
    return "%.6f,%d," + ",".join(["%.6f"] * (n + 1)) + ",%d\n"


def write_json_atomic(path: Path, data: dict) -> None:
    """``data`` as JSON at ``path``: written beside it, then renamed over it."""
    tmp = path.with_name(f".{path.name}.tmp")
    with _open(tmp, "w") as f:
        f.write(json.dumps(data, indent=2, default=to_json))
    os.replace(tmp, path)


def to_json(value):
    """JSON for numpy values (and the text of anything else)."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    return str(value)


class FlightRecorder:
    """The record of one ``bob run`` in ``out`` (see the module docstring).

    Also the executor's cycle sink: :meth:`phase` at each phase's start, :meth:`start`
    when its trajectory's clock starts, :meth:`cycle` for every control cycle.

    Args:
        out: The output directory (made if missing).
        task: The task file, for the report.
        wall: The wall clock [s] that times the flushes (a test gives its own).

    Raises:
        InputError: ``--out`` cannot be made or written; nothing has moved.
    """

    def __init__(self, out: str | Path, task: str | Path | None = None,
                 wall=time.monotonic) -> None:
        self.out = Path(out)
        self.task = str(task) if task is not None else None
        self.stage_name = "loading"
        self._wall = wall
        self._csv = None
        self._events = None
        self._buffer: list[str] = []
        self._last_flush = wall()
        self._phase = -1
        self._origin: float | None = None
        self._offset = 0.0  # the phase's t0 on the run's clock (from the first phase's t0)
        self._failed: RecordError | None = None
        self.streamed = False  # whether executed.csv holds the run's cycles
        #: The final report's figures once computed: kept by a report of a writing that
        #: was interrupted or failed.
        self.pending: dict = {}
        try:
            self.out.mkdir(parents=True, exist_ok=True)
            for name in OUTPUTS:
                path = self.out / name
                if path.is_file() or path.is_symlink():
                    path.unlink()
            self._events = _open(self.out / "events.jsonl", "w")
            self._write_report({})
        except OSError as exc:
            self.close()
            raise InputError("--out", f"cannot write the run's record into {self.out} "
                                      f"({exc.strerror or exc})") from None
        self.event("stage", stage=self.stage_name)

    # ------------------------------------------------------------------ the report

    def _write_report(self, extra: dict) -> None:
        write_json_atomic(self.out / "report.json", {
            "task": self.task, "status": "running", "stage": self.stage_name,
            "pid": os.getpid(), "executed": self.streamed, **extra})

    def stage(self, name: str) -> None:
        """The run entered stage ``name``: report.json and the events log say so."""
        self.stage_name = name
        self.event("stage", stage=name)
        self._guard(lambda: self._write_report({}), "report.json")

    def event(self, kind: str, **fields) -> None:
        """One line of events.jsonl (best effort: a failing disk loses the event)."""
        if self._events is None:
            return
        try:
            self._events.write(json.dumps({"wall": time.time(), "event": kind, **fields},
                                          default=to_json) + "\n")
            self._events.flush()
        except OSError:
            self._events = None

    def finish(self, report: dict) -> None:
        """The final report (status ok, fault, interrupted, ...), atomically, with the
        stage the run ended in."""
        if self._failed is None:
            self.flush()
        report = {**report, "stage": report.get("stage", self.stage_name)}
        self.event("finished", status=report.get("status"), stage=report["stage"])
        self._guard(lambda: write_json_atomic(self.out / "report.json", report), "report.json")

    # ------------------------------------------------------------------ cycles

    def phase(self, index: int, name: str) -> None:
        """Phase ``index`` (0-based) begins: what came before is flushed."""
        self.flush()
        if self.stage_name != "moving":
            self.stage("moving")
        self._phase = index
        self.event("phase", index=index + 1, name=name)

    def start(self, t0: float) -> None:
        """The phase's trajectory time 0 is ``t0`` on the bus clock."""
        if self._origin is None:
            self._origin = t0
        self._offset = t0 - self._origin

    def cycle(self, row) -> None:
        """One control cycle (the executor's row); flushed every :data:`FLUSH_EVERY`."""
        if self._failed is not None:
            raise self._failed
        if self._csv is None:
            self._csv = self._guard(lambda: _open(self.out / "executed.csv", "w"), "executed.csv")
            self._buffer.append(EXECUTED_HEADER)
            self.streamed = True
        self._buffer.append(executed_row(self._offset + row[0], self._phase, row))
        if self._wall() - self._last_flush >= FLUSH_EVERY:
            self.flush()

    def flush(self) -> None:
        """Hand what is buffered to the operating system."""
        self._last_flush = self._wall()
        if not self._buffer or self._csv is None or self._failed is not None:
            return
        text = "".join(self._buffer)
        self._buffer.clear()

        def write():
            self._csv.write(text)
            self._csv.flush()
        self._guard(write, "executed.csv")

    def _guard(self, fn, name: str):
        try:
            return fn()
        except OSError as exc:
            self._failed = RecordError(f"cannot write {self.out / name}: "
                                       f"{exc.strerror or exc}; the arm was commanded to rest")
            raise self._failed from None

    def close(self) -> None:
        """Flush and close the files (what can be)."""
        for f in (self._csv, self._events):
            if f is None:
                continue
            try:
                f.close()
            except OSError:
                pass
        self._csv = self._events = None
