"""The run's outputs: report.json, trajectory.csv, executed.csv and the PNG plots."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from bob_opt.timing.trajectory import sample_times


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
                  replay: bool = True) -> list[Path]:
    """``run``'s report.json, trajectory.csv, executed.csv, (unless ``plots`` is False)
    the PNGs and (unless ``replay`` is False) replay.html."""
    records = run.records
    timed = run.verified.timed
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    (out / "report.json").write_text(json.dumps(report, indent=2, default=_json))
    written.append(out / "report.json")
    s = planned_samples(timed)
    header = ("t,q1,q2,q3,q4,qd1,qd2,qd3,qd4,qdd1,qdd2,qdd3,qdd4,gripper,phase")
    with open(out / "trajectory.csv", "w") as f:
        f.write(header + "\n")
        for k in range(len(s["t"])):
            row = [s["t"][k], *s["q"][k], *s["v"][k], *s["a"][k], s["gripper"][k]]
            f.write(",".join(f"{v:.6f}" for v in row) + f",{int(s['phase'][k])}\n")
    written.append(out / "trajectory.csv")
    with open(out / "executed.csv", "w") as f:
        # t: the bus clock since the first phase began (one row per control cycle, so
        # one per time); t_phase: the phase trajectory's own time
        f.write("t,phase,t_phase,q_des1,q_des2,q_des3,q_des4,q1,q2,q3,q4,v_ff1,v_ff2,v_ff3,"
                "v_ff4,v_cmd1,v_cmd2,v_cmd3,v_cmd4,e1,e2,e3,e4,stale\n")
        origin = records[0].start if records else 0.0
        for k, rec in enumerate(records):
            for i in range(len(rec.t)):
                row = [rec.start - origin + rec.t[i], rec.t[i], *rec.q_des[i], *rec.q[i],
                       *rec.v_ff[i], *rec.v_cmd[i], *rec.e[i]]
                f.write(f"{row[0]:.6f},{k}," + ",".join(f"{v:.6f}" for v in row[1:])
                        + f",{int(rec.stale[i])}\n")
    written.append(out / "executed.csv")
    if plots:
        from bob_opt.report.plots import run_plots

        written += run_plots(out, timed, s, records)
    if replay:
        from bob_opt.report.replay import write_replay

        written.append(write_replay(run, out / "replay.html"))
    return written


def _json(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    return str(value)
