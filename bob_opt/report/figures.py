"""Figures from the executed motion: the pen tip's deviation from the strokes it drew,
the buzzer loop's clearance from the wire."""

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
                tip = forward_kinematics(rec.q, plan.tool)[:, :3, 3]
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
                    out["executed_wire_contact"] = f"{res.contact_pair[0]} meets {res.contact_pair[1]}"
        if np.isfinite(worst):
            out["executed_wire_clearance_mm"] = float(worst * 1000)
    return out
