"""Judging a run on the emulated arm by its physics, not by its plan.

* **Objects** (cubes, the pen): each placed object's final pose against where the plan
  put it: position error [mm] and yaw error [deg] (a cube is the same every quarter
  turn), and what became of it -- ``on_target``, ``off_target``, ``slipped`` (moved in the
  gripper, or left it, between the grasp and the release), ``fell`` (came to rest more
  than :data:`DROP` below where it was let go) or ``toppled`` (tilted more than
  :data:`TILT`).
* **Drawing**: where the pen's tip touched the whiteboard: those points' max and RMS
  distance from the ideal strokes [mm], and ``drawn_fraction``, the part of the strokes'
  length with a touch within the tolerance of it.
* **Buzz wire**: ``buzzes``, the separate contacts of the loop with the wire, and the
  least distance between them [mm].
"""

from __future__ import annotations

import math

import numpy as np

from bob_opt._geometry import distance_to_polyline
from bob_opt.kinematics.forward import forward_kinematics

DROP = 0.005  # [m]
TILT = math.radians(10.0)
SLIP = 0.005  # [m] an object that moves this far in the gripper slipped
STROKE_STEP = 0.001  # [m] the strokes are measured at this spacing


def _limit(plan, figure: str, default: float) -> float:
    return next((t.limit for t in plan.tolerances if t.figure == figure), default)


def judge_objects(plan, observed: list, physics: dict) -> dict:
    """Figures for the objects the plan moved: ``cubes`` (one entry each),
    ``cube_position_error_mm`` and ``cube_yaw_error_deg`` (the worst), and
    ``cubes_not_on_target``."""
    moved = {n for n, s in plan.final_supports.items() if s != plan.scene.objects[n].support
             or not np.allclose(plan.final_poses[n], plan.scene.objects[n].pose)}
    if not moved or not physics:
        return {}
    tol_mm = _limit(plan, "cube_position_error_mm", 3.0)
    tol_deg = _limit(plan, "cube_yaw_error_deg", 3.0)
    trouble = {n: None for n in moved}
    released = {}
    in_hand = {}  # each held object's pose in the tip's frame when first held
    for k, poses in observed:
        phase = plan.phases[k]
        held = phase.info.get("held")
        if held is not None and held[0] in poses and trouble[held[0]] is None:
            tip = forward_kinematics(phase.vias[-1], plan.tool, plan.model)
            rel = np.linalg.inv(tip) @ np.asarray(poses[held[0]])
            first = in_hand.setdefault(held[0], rel)
            if np.linalg.norm(rel[:3, 3] - first[:3, 3]) > SLIP:
                trouble[held[0]] = "slipped"
        if phase.event and phase.event[0] == "release" and k > 0:
            let_go = plan.phases[k - 1].info.get("held", ("",))[0]  # held until this phase
            before = dict(observed).get(k - 1, {})
            if let_go in moved and let_go in before and let_go not in released:
                released[let_go] = np.asarray(before[let_go])
    cubes = []
    for name in sorted(moved):
        final = np.asarray(physics["objects"][name])
        target = plan.final_poses[name]
        error = float(np.linalg.norm(final[:3, 3] - target[:3, 3]))
        yaw = _yaw_error(final[:3, :3], target[:3, :3], plan.scene.objects[name].kind)
        tilt = math.acos(max(-1.0, min(1.0, float(final[:3, :3][:, 2] @ target[:3, :3][:, 2]))))
        outcome = trouble[name]
        if outcome is None and tilt > TILT:
            outcome = "toppled"
        if outcome is None and name in released and released[name][2, 3] - final[2, 3] > DROP:
            outcome = "fell"
        if outcome is None:
            outcome = "on_target" if error * 1000 <= tol_mm and yaw <= tol_deg else "off_target"
        cubes.append({"name": name, "target": plan.final_supports[name],
                      "on_target": outcome == "on_target", "outcome": outcome,
                      "position_error_mm": error * 1000, "yaw_error_deg": yaw})
    return {"cubes": cubes,
            "cube_position_error_mm": max(c["position_error_mm"] for c in cubes),
            "cube_yaw_error_deg": max(c["yaw_error_deg"] for c in cubes),
            "cubes_not_on_target": sum(not c["on_target"] for c in cubes)}


def _yaw_error(R: np.ndarray, R_target: np.ndarray, kind: str) -> float:
    """The turn about the vertical between two orientations [deg], modulo the object's
    symmetry (a quarter turn for a cube; any turn for a pen)."""
    if kind == "pen":
        return 0.0
    rel = R_target.T @ R
    yaw = math.degrees(math.atan2(rel[1, 0], rel[0, 0]))
    return abs((yaw + 45.0) % 90.0 - 45.0)


def judge_drawing(plan, physics: dict) -> dict:
    """Figures from where the pen touched the whiteboard."""
    strokes = [np.asarray(ph.ideal, dtype=float) for ph in plan.phases if ph.drawing]
    if not strokes or not physics:
        return {}
    touches = np.asarray(physics.get("pen_contacts") or np.zeros((0, 3)), dtype=float).reshape(-1, 3)
    tol = _limit(plan, "drawing_max_deviation_mm", 2.0) / 1000.0
    samples = np.vstack([_resample(s) for s in strokes])
    out = {"drawing_touches": int(len(touches))}
    if len(touches):
        dev = np.min([distance_to_polyline(touches[:, :2], s[:, :2]) for s in strokes], axis=0)
        out["drawing_max_deviation_mm"] = float(dev.max() * 1000)
        out["drawing_rms_deviation_mm"] = float(np.sqrt((dev**2).mean()) * 1000)
        near = np.array([np.min(np.linalg.norm(touches[:, :2] - p[:2], axis=1)) <= tol for p in samples])
        out["drawn_fraction"] = float(near.mean())
    else:
        out["drawn_fraction"] = 0.0
    return out


def judge_wire(physics: dict) -> dict:
    """The buzzer loop against the wire."""
    if not physics or "buzzes" not in physics:
        return {}
    out = {"buzzes": int(physics["buzzes"])}
    if math.isfinite(physics.get("loop_wire_min_distance", math.inf)):
        out["executed_wire_clearance_mm"] = float(physics["loop_wire_min_distance"] * 1000)
    return out


def _resample(points: np.ndarray) -> np.ndarray:
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.arange(0.0, s[-1] + 1e-12, STROKE_STEP)
    return np.column_stack([np.interp(t, s, points[:, i]) for i in range(points.shape[1])])
