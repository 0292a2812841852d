"""Judging a run on the emulated arm by its physics, not by its plan.

* **Objects** (cubes, the pen): every object's final pose against where the plan
  leaves it, whether the plan moved it, put it back or never touched it: position error
  [mm], the full rotation angle [deg] (a cube's faces count: the task turns them on
  purpose; a pen's spin about its own axis does not), the part of it about the world
  vertical, and what became of it -- ``on_target``, ``off_target``, ``slipped`` (moved in
  the gripper, measured against the measured tip, or left it, between the grasp and the
  release), ``fell`` (came to rest more than :data:`DROP` below where it was let go) or
  ``toppled`` (its up direction tilted more than :data:`TILT`), or ``missing`` (not in
  the world at all).
* **Drawing**: where the pen's tip touched the whiteboard: those points' max and RMS
  distance from the ideal strokes [mm] in the board's own plane, and ``drawn_fraction``, the part of the strokes'
  length with a touch within the tolerance of it.
* **Buzz wire**: ``buzzes``, the separate contacts of the loop with the wire, the
  least distance between them [mm] (against the planned clearance), and whether the
  game was played: the wire's axis through the ring's hole all along the planned path.
"""

from __future__ import annotations

import math

import numpy as np

from bob_opt._geometry import distance_to_polyline
from bob_opt.kinematics.forward import forward_kinematics

DROP = 0.005  # [m]
TILT = math.radians(10.0)
SLIP = 0.005  # [m] an object that moves this far in the gripper slipped
#: The pen is back where the plan leaves it (standing in its holder's cup, which has
#: play) within this much [mm] of position and [deg] of its axis.
PEN_TOLERANCE_MM = 5.0
PEN_TOLERANCE_DEG = 10.0
STROKE_STEP = 0.001  # [m] the strokes are measured at this spacing
#: [m] The wire's points this close to the loop's planned path are the game: each must
#: pass through the ring.
WIRE_PATH = 0.003
#: [mm] The executed loop-wire clearance may differ from the planned one by this much.
WIRE_CLEARANCE_AGREEMENT = 1.5


def _limit(plan, figure: str, default: float) -> float:
    return next((t.limit for t in plan.tolerances if t.figure == figure), default)


def plan_of(plan, name: str) -> str:
    """What the plan does with object ``name``: ``"moved"`` (it ends elsewhere),
    ``"returned"`` (taken and put back where it stood) or ``"untouched"``."""
    obj = plan.scene.objects[name]
    if (plan.final_supports.get(name) != obj.support
            or not np.allclose(plan.final_poses[name], obj.pose, atol=1e-9)):
        return "moved"
    held = any(ph.held is not None and ph.held.name == name for ph in plan.phases)
    return "returned" if held else "untouched"


def _angle(c: float) -> float:
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def orientation_errors(R: np.ndarray, R_target: np.ndarray, kind: str) -> tuple[float, float, float]:
    """(rotation, yaw, tilt) [deg] of ``R`` from ``R_target``, both in the base frame:
    the full rotation angle between them; the part of it about the world vertical; and
    the tilt, the angle between the world's up as each sees it (in the object's own
    frame, so a cube quarter-turned on purpose is upright at 0). A pen is the same
    however it spins about its own axis: its rotation is its axis's tilt, its yaw 0."""
    up, up_target = R.T @ np.array([0.0, 0.0, 1.0]), R_target.T @ np.array([0.0, 0.0, 1.0])
    tilt = _angle(float(up @ up_target))
    if kind == "pen":
        return _angle(float(R[:, 2] @ R_target[:, 2])), 0.0, tilt
    rel = R_target.T @ R
    rotation = _angle((float(np.trace(rel)) - 1.0) / 2.0)
    world = R @ R_target.T  # the same turn, seen in the base frame
    yaw = abs(math.degrees(math.atan2(world[1, 0] - world[0, 1], world[0, 0] + world[1, 1])))
    return rotation, yaw, tilt


def judge_objects(plan, observed: list, physics: dict, records=None) -> dict:
    """Figures for every object of the scene, against where the plan leaves it --
    moved, put back or never touched: ``objects`` (one entry each), and for the cubes
    ``cubes``, ``cube_position_error_mm``, ``cube_rotation_error_deg`` and
    ``cube_yaw_error_deg`` (the worst), ``cubes_not_on_target``; and
    ``objects_not_on_target`` over all. Slip is judged against the *measured* tip (FK
    of each phase's last measured joints in ``records``, else the planned)."""
    if not physics or not plan.scene.objects:
        return {}
    names = sorted(plan.scene.objects)
    trouble: dict[str, str | None] = {n: None for n in names}
    released: dict[str, np.ndarray] = {}
    in_hand: dict[str, np.ndarray] = {}  # each held object's pose in the tip's frame when first held
    for k, poses in observed:
        phase = plan.phases[k]
        held = phase.held.name if phase.held is not None else None
        if held is not None and held in poses and trouble[held] is None:
            measured = records is not None and k < len(records) and len(records[k].q)
            q = records[k].q[-1] if measured else phase.vias[-1]
            tip = forward_kinematics(q, plan.tool, plan.model)
            rel = np.linalg.inv(tip) @ np.asarray(poses[held])
            first = in_hand.setdefault(held, rel)
            if np.linalg.norm(rel[:3, 3] - first[:3, 3]) > SLIP:
                trouble[held] = "slipped"
        if phase.event and phase.event[0] == "release" and k > 0:
            before_phase = plan.phases[k - 1].held  # held until this phase
            let_go = before_phase.name if before_phase is not None else ""
            before = dict(observed).get(k - 1, {})
            if let_go in before and let_go not in released:
                released[let_go] = np.asarray(before[let_go])
    objects = []
    for name in names:
        obj = plan.scene.objects[name]
        cube = obj.kind == "cube"
        tol_mm = _limit(plan, "cube_position_error_mm", 3.0) if cube else PEN_TOLERANCE_MM
        tol_deg = _limit(plan, "cube_rotation_error_deg", 3.0) if cube else PEN_TOLERANCE_DEG
        target = plan.final_poses[name]
        if name not in physics["objects"]:  # nothing of it in the world
            objects.append({"name": name, "kind": obj.kind, "plan": plan_of(plan, name),
                            "target": plan.final_supports[name], "on_target": False,
                            "outcome": "missing", "tolerance_mm": tol_mm, "tolerance_deg": tol_deg})
            continue
        final = np.asarray(physics["objects"][name])
        error = float(np.linalg.norm(final[:3, 3] - target[:3, 3]))
        rotation, yaw, tilt = orientation_errors(final[:3, :3], target[:3, :3], obj.kind)
        outcome = trouble[name]
        if outcome is None and math.radians(tilt) > TILT:
            outcome = "toppled"
        if outcome is None and name in released and released[name][2, 3] - final[2, 3] > DROP:
            outcome = "fell"
        if outcome is None:
            outcome = "on_target" if error * 1000 <= tol_mm and rotation <= tol_deg else "off_target"
        objects.append({"name": name, "kind": obj.kind, "plan": plan_of(plan, name),
                        "target": plan.final_supports[name], "on_target": outcome == "on_target",
                        "outcome": outcome, "position_error_mm": error * 1000,
                        "final_position_m": [float(x) for x in final[:3, 3]],
                        "rotation_error_deg": rotation, "yaw_error_deg": yaw, "tilt_deg": tilt,
                        "tolerance_mm": tol_mm, "tolerance_deg": tol_deg})
    out: dict = {"objects": objects,
                 "objects_not_on_target": sum(not o["on_target"] for o in objects)}
    cubes = [o for o in objects if o["kind"] == "cube" and o["outcome"] != "missing"]
    if cubes:
        out.update({"cubes": cubes,
                    "cube_position_error_mm": max(c["position_error_mm"] for c in cubes),
                    "cube_rotation_error_deg": max(c["rotation_error_deg"] for c in cubes),
                    "cube_yaw_error_deg": max(c["yaw_error_deg"] for c in cubes),
                    "cubes_not_on_target": sum(not o["on_target"] for o in objects
                                               if o["kind"] == "cube")})
    return out


def judge_drawing(plan, physics: dict) -> dict:
    """Figures from where the pen touched the whiteboard."""
    strokes = [np.asarray(ph.ideal, dtype=float) for ph in plan.phases if ph.drawing]
    if not strokes or not physics:
        return {}
    touches = np.asarray(physics.get("pen_contacts") or np.zeros((0, 3)), dtype=float).reshape(-1, 3)
    tol = _limit(plan, "drawing_max_deviation_mm", 2.0) / 1000.0
    # in the board's own frame, whose x-y is its surface (however it lies)
    board = next((o.pose for o in plan.scene.obstacles if o.name == "whiteboard"), np.eye(4))
    to_board = np.linalg.inv(np.asarray(board, dtype=float))
    touches = touches @ to_board[:3, :3].T + to_board[:3, 3]
    strokes = [s @ to_board[:3, :3].T + to_board[:3, 3] for s in strokes]
    samples = np.vstack([_resample(s) for s in strokes])
    out: dict[str, float] = {"drawing_touches": int(len(touches))}
    if len(touches):
        dev = np.min([distance_to_polyline(touches[:, :2], s[:, :2]) for s in strokes], axis=0)
        out["drawing_max_deviation_mm"] = float(dev.max() * 1000)
        out["drawing_rms_deviation_mm"] = float(np.sqrt((dev**2).mean()) * 1000)
        near = np.array([np.min(np.linalg.norm(touches[:, :2] - p[:2], axis=1)) <= tol for p in samples])
        out["drawn_fraction"] = float(near.mean())
    else:
        out["drawn_fraction"] = 0.0
    return out


def judge_wire(plan, physics: dict, planned_clearance_mm: float | None = None) -> dict:
    """The buzzer loop against the wire: ``buzzes``; ``executed_wire_clearance_mm``;
    ``wire_threaded_fraction``, the share of the wire along the planned game (its points
    within :data:`WIRE_PATH` of the loop's planned path) whose axis passed through the
    ring's hole; ``wire_not_threaded`` (1 when any of it did not, 0 otherwise); and
    ``wire_clearance_disagreement_mm``, how far the executed clearance is from the
    planned one."""
    if not physics or "buzzes" not in physics:
        return {}
    out: dict = {"buzzes": int(physics["buzzes"])}
    if math.isfinite(physics.get("loop_wire_min_distance", math.inf)):
        out["executed_wire_clearance_mm"] = float(physics["loop_wire_min_distance"] * 1000)
        if planned_clearance_mm is not None:
            out["wire_clearance_disagreement_mm"] = abs(out["executed_wire_clearance_mm"]
                                                        - planned_clearance_mm)
    points, threaded = physics.get("wire_points"), physics.get("wire_threaded")
    paths = [np.asarray(ph.ideal, dtype=float) for ph in plan.phases
             if ph.loop is not None and ph.kind == "path" and ph.ideal is not None]
    if points is not None and threaded is not None and paths:
        points, threaded = np.asarray(points, dtype=float), np.asarray(threaded, dtype=bool)
        near = np.min([distance_to_polyline(points, p) for p in paths], axis=0) <= WIRE_PATH
        along = threaded[near] if near.any() else np.zeros(1, bool)
        out["wire_threaded_fraction"] = float(along.mean())
        out["wire_not_threaded"] = int(not along.all())
    return out


def _resample(points: np.ndarray) -> np.ndarray:
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.arange(0.0, s[-1] + 1e-12, STROKE_STEP)
    return np.column_stack([np.interp(t, s, points[:, i]) for i in range(points.shape[1])])
