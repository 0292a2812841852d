"""The run's outputs: report.json, trajectory.csv, executed.csv and the PNG plots."""

from __future__ import annotations

import weakref
from pathlib import Path
from typing import Callable

import numpy as np

from bob_opt.control.run import Progress, progress_callback
from bob_opt.errors import RecordError
from bob_opt.report import record
from bob_opt.report.summary import summary
from bob_opt.timing.trajectory import sample_times


#: Each run's figures, judged once (a run is frozen: they cannot change).
_JUDGED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def report(run, out: str | Path | None = None, plots: bool = True, replay: bool = True,
           recorder=None, progress: Progress = True) -> dict:
    """``run``'s report (a :class:`~bob_opt.control.run.Run`): its figures
    (:func:`bob_opt.report.summary.summary`, judged once per run); with
    ``out``, also written there: trajectory.csv, executed.csv, (``plots``) the PNGs,
    (``replay``) replay.html, the run in 3-D to play in a browser, and report.json last.
    With ``recorder`` (the run's :class:`~bob_opt.report.record.FlightRecorder`), its
    streamed executed.csv stands and it writes the final report.json. ``progress`` hears
    of each slow file (the plots, the replay) before it is written: a callable, True (the
    default: a line on stderr) or False (silent).

    Raises:
        RecordError: a file could not be written (a full disk, a folder gone).
    """
    figures = _JUDGED.get(run)
    if figures is None:
        figures = _JUDGED[run] = summary(run)
    if out is not None:
        write_outputs(out, figures, run, plots=plots, replay=replay, recorder=recorder,
                      progress=progress_callback(progress))
    return figures


def planned_samples(timed, dt: float = 1e-3) -> dict:
    """All phases of a timed plan back to back at ``dt``: t, q, qd, qdd, qddd, gripper,
    phase index; one sample per time (a phase's first sample is the one before's last,
    and is left out)."""
    ts, qs, vs, accs, js, grips, idx, starts = [], [], [], [], [], [], [], []
    offset = 0.0
    for k, (ph, traj) in enumerate(zip(timed.plan.phases, timed.trajectories)):
        t = sample_times(traj.duration, dt)
        if k:
            t = t[1:]
        s = traj.sample(t)
        ts.append(t + offset)
        qs.append(s.position)
        vs.append(s.velocity)
        accs.append(s.acceleration)
        js.append(s.jerk)
        grips.append(np.full(len(t), ph.gripper))
        idx.append(np.full(len(t), k))
        starts.append(offset)
        offset += traj.duration
    t = np.concatenate(ts)
    # a phase's end within a microsecond of its last step would print as the same time
    keep = np.concatenate([[True], np.diff(np.round(t, 6)) > 0])
    return {"t": t[keep], "q": np.vstack(qs)[keep], "v": np.vstack(vs)[keep],
            "a": np.vstack(accs)[keep], "j": np.vstack(js)[keep],
            "gripper": np.concatenate(grips)[keep], "phase": np.concatenate(idx)[keep],
            "starts": np.array(starts)}


def write_outputs(out_dir: str | Path, report: dict, run, plots: bool = True,
                  replay: bool = True, recorder=None,
                  progress: Callable[[str], None] | None = None) -> list[Path]:
    """``run``'s trajectory.csv, executed.csv, (unless ``plots`` is False) the PNGs,
    (unless ``replay`` is False) replay.html, and report.json last, atomically, so that
    a report in the folder means the rest is there. With ``recorder`` (the run's
    :class:`~bob_opt.report.record.FlightRecorder`, which streamed executed.csv while
    the arm moved) executed.csv is left as streamed, and the recorder writes the report.
    ``progress`` hears of the plots and the replay before each is written.

    Raises:
        RecordError: a file could not be written (a full disk, a folder gone).
    """
    records = run.records
    timed = run.verified.timed
    out = Path(out_dir)
    written = []
    if recorder is not None:
        recorder.pending = report  # what an interrupted or failed writing still reports
    try:
        out.mkdir(parents=True, exist_ok=True)
        s = planned_samples(timed)
        with record._open(out / "trajectory.csv", "w") as f:
            f.write("t,q1,q2,q3,q4,qd1,qd2,qd3,qd4,qdd1,qdd2,qdd3,qdd4,gripper,phase\n")
            for k in range(len(s["t"])):
                row = [s["t"][k], *s["q"][k], *s["v"][k], *s["a"][k], s["gripper"][k]]
                f.write(",".join(f"{v:.6f}" for v in row) + f",{int(s['phase'][k])}\n")
        written.append(out / "trajectory.csv")
        if recorder is None or not recorder.streamed:
            with record._open(out / "executed.csv", "w") as f:
                f.write(record.EXECUTED_HEADER)
                origin = records[0].start if records else 0.0
                for k, rec in enumerate(records):
                    for i in range(len(rec.t)):
                        f.write(record.executed_row(
                            rec.start - origin + rec.t[i], k,
                            (rec.t[i], rec.q_des[i], rec.q[i], rec.v_ff[i], rec.v_cmd[i],
                             rec.e[i], rec.stale[i])))
        written.append(out / "executed.csv")
        say = progress or (lambda text: None)
        if plots:
            from bob_opt.report.plots import run_plots

            say("plotting joints, tracking and the scene")
            written += run_plots(out, timed, s, records)
        if replay:
            from bob_opt.report.replay import write_replay

            say("writing replay.html")
            written.append(write_replay(run, out / "replay.html"))
        if recorder is not None:
            recorder.finish(report)
        else:
            record.write_json_atomic(out / "report.json", report)
    except OSError as exc:
        raise RecordError(f"cannot write the report into {out}: {exc.strerror or exc}") from None
    written.append(out / "report.json")
    return written
