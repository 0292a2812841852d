"""Figures from the executed motion (the measured joints, so on a real arm too): each
tip-path step's deviation from its commanded path, the pen tip's deviation from the
strokes it drew, the buzzer loop's clearance from the wire."""

from __future__ import annotations

import numpy as np

from bob_opt._geometry import distance_to_polyline
from bob_opt.kinematics.forward import forward_kinematics


def executed(plan, trajectories, records) -> dict:
    """Deviation of the executed tip from the ideal strokes (phases that draw), clearance
    of the executed buzzer loop from the wire (phases that turn the loop)."""
    out: dict = {}
    if any(ph.drawing for ph in plan.phases):
        devs = []
        for ph, rec in zip(plan.phases, records):
            if ph.drawing and ph.ideal is not None and len(rec.q):
                tip = forward_kinematics(rec.q, plan.tool, plan.model)[:, :3, 3]
                devs.append(distance_to_polyline(tip, ph.ideal))
        if devs:
            d = np.concatenate(devs)
            out["drawing_max_deviation_mm"] = float(d.max() * 1000)
            out["drawing_rms_deviation_mm"] = float(np.sqrt((d**2).mean()) * 1000)
    if any(ph.loop is not None and ph.kind != "hold" for ph in plan.phases):
        from bob_opt.collision.swept import check_path
        from bob_opt.timing.plan import via_schedule

        worst = np.inf
        for ph, traj, rec in zip(plan.phases, trajectories, records):
            if ph.loop is not None and len(rec.q):
                loop = via_schedule(traj, ph.loop)(rec.t)  # as it was commanded
                res = check_path(ph.world, np.column_stack([rec.q, loop]))
                worst = min(worst, res.min_clearance)
                if not res.ok:
                    out["executed_wire_contact"] = res.contact
        if np.isfinite(worst):
            out["executed_wire_clearance_mm"] = float(worst * 1000)
    return out


def tip_paths(plan, records) -> dict:
    """Every tip-path phase (a line, a path: lines, strokes, arcs, a square's sides, the
    wire) judged by the measured tip, FK of the measured joints, against the commanded
    one, FK of the commanded joints: each measured point's distance from the commanded
    polyline [mm] while the phase's trajectory runs. ``tip_paths`` per phase (max and
    RMS), ``tip_path_max_deviation_mm`` and ``tip_path_rms_deviation_mm`` over all."""
    rows, all_dev = [], []
    for k, (ph, rec) in enumerate(zip(plan.phases, records)):
        if ph.kind not in ("line", "path") or len(rec.q) < 2:
            continue
        running = rec.t <= rec.duration
        if running.sum() < 2:
            running = np.ones(len(rec.t), bool)
        measured = forward_kinematics(rec.q[running], plan.tool, plan.model)[:, :3, 3]
        commanded = forward_kinematics(rec.q_des[running], plan.tool, plan.model)[:, :3, 3]
        dev = distance_to_polyline(measured, commanded) * 1000
        rows.append({"phase": ph.name, "index": k + 1, "max_mm": float(dev.max()),
                     "rms_mm": float(np.sqrt((dev**2).mean()))})
        all_dev.append(dev)
    if not rows:
        return {}
    d = np.concatenate(all_dev)
    return {"tip_paths": rows, "tip_path_max_deviation_mm": float(d.max()),
            "tip_path_rms_deviation_mm": float(np.sqrt((d**2).mean()))}
