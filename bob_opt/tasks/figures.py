"""Task figures from the executed motion (drawing deviation, wire clearance), and the
tolerances a task's status is judged by."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bob_opt.kinematics.forward import forward_kinematics


@dataclass(frozen=True)
class Tolerance:
    """A task's own tolerance on one of its executed figures.

    Attributes:
        figure: The key in the report's ``task_figures``, e.g. ``"drawing_max_deviation_mm"``.
        limit: The bound, in the figure's unit.
        at_most: True: the figure must be <= ``limit``; False: it must be > ``limit``.
        key: Where the bound comes from, for the message (a task-file key).
    """

    figure: str
    limit: float
    at_most: bool
    key: str

    def broken(self, figures: dict) -> str | None:
        """A sentence when the executed ``figures`` break the tolerance, else None."""
        value = figures.get(self.figure)
        if value is None:
            return None
        if self.at_most and value <= self.limit or not self.at_most and value > self.limit:
            return None
        relation = "at most" if self.at_most else "more than"
        return f"{self.figure} is {value:.3g}, the task allows {relation} {self.limit:g} ({self.key})"

    def as_dict(self) -> dict:
        return {"figure": self.figure, "limit": self.limit,
                "bound": "max" if self.at_most else "greater_than", "key": self.key}


def _distance_to_polyline(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    best = np.full(len(points), np.inf)
    for a, b in zip(line[:-1], line[1:]):
        ab = b - a
        t = np.clip(((points - a) @ ab) / max(float(ab @ ab), 1e-18), 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(points - (a + t[:, None] * ab), axis=1))
    return best


def executed(plan, records) -> dict:
    """Deviation of the executed pen tip from the ideal strokes (drawing), clearance of the
    executed loop from the wire (buzz wire)."""
    out: dict = {}
    if plan.kind == "drawing":
        devs = []
        for ph, rec in zip(plan.phases, records):
            if ph.drawing and ph.ideal is not None and len(rec.q):
                tip = forward_kinematics(rec.q, plan.tool)[:, :3, 3]
                devs.append(_distance_to_polyline(tip, ph.ideal))
        if devs:
            d = np.concatenate(devs)
            out["drawing_max_deviation_mm"] = float(d.max() * 1000)
            out["drawing_rms_deviation_mm"] = float(np.sqrt((d**2).mean()) * 1000)
    if plan.kind == "buzz_wire":
        from bob_opt.collision.swept import check_path
        from bob_opt.tasks.runner import via_schedule

        worst = np.inf
        for ph, traj, rec in zip(plan.phases, plan.trajectories, records):
            if ph.loop is not None and len(rec.q):
                loop = via_schedule(traj, ph.loop)(rec.t)  # as it was commanded
                res = check_path(ph.world, np.column_stack([rec.q, loop]))
                worst = min(worst, res.min_clearance)
                if not res.ok:
                    out["executed_wire_contact"] = f"{res.contact_pair[0]} meets {res.contact_pair[1]}"
        if np.isfinite(worst):
            out["executed_wire_clearance_mm"] = float(worst * 1000)
    return out
