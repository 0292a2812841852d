"""Planning a task: a scene and its steps become a :class:`Plan` -- phases, each a joint
path in its own collision world -- before anything is timed or moves.

Each phase's world is the scene as the plan has left it so far: objects where they were
put, the held one attached to the tip (the fingers as far apart as it is wide), and the
contacts the step allows -- a held object against the support it leaves or lands on,
the jaws sliding along a pen in its holder, a pen on the whiteboard it draws on.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from bob_opt.errors import InputError, UnreachableError
from bob_opt.ik.closed_form import solve_closed_form
from bob_opt.ik.reach import reachable
from bob_opt.kinematics.forward import forward_kinematics, tool_pitch
from bob_opt.model.arm_model import ArmModel
from bob_opt.planning import steps as st
from bob_opt.planning.planner import PlannerConfig
from bob_opt.planning.sequence import Held, Phase, Sequence
from bob_opt.scene.scene import Scene, SceneState

@dataclass(frozen=True)
class Plan:
    """Phases ready to be timed, made from ``scene`` (and its arm model) from ``start``.

    Attributes:
        source, kind: Where the steps came from (a task file and its kind, or "steps").
        figures: Task figures for the report. tolerances: The task's own Tolerance s.
        final_poses: Where each object should be at the end (4x4, base frame), and
            ``final_supports`` on what. A phase that ends with an object in the gripper
            says which, its mass and where relative to the tip: ``phase.held``.
    """

    scene: Scene
    phases: tuple[Phase, ...]
    start: np.ndarray
    planning_time: float = 0.0
    source: str = ""
    kind: str = "steps"
    figures: dict = field(default_factory=dict)
    tolerances: tuple = ()
    final_poses: dict = field(default_factory=dict)
    final_supports: dict = field(default_factory=dict)

    @property
    def model(self) -> ArmModel:
        return self.scene.model

    @property
    def tool(self) -> str:
        return self.scene.tool


def plan(scene: Scene, steps, start=None, config: PlannerConfig | None = None, source: str = "",
         kind: str = "steps", figures: dict | None = None, tolerances=()) -> Plan:
    """Plan ``steps`` in ``scene`` from the joint configuration ``start`` [rad] (default:
    the arm model's rest pose, where the emulated arm stands at power-up).

    Raises:
        InputError: a step that does not fit the scene (an unknown object or support,
            placing with nothing held, a start outside the joint limits).
        UnreachableError, PlanningError: a target out of reach, no collision-free path.
    """
    model = scene.model
    start = np.asarray(model.rest_pose if start is None else start, dtype=float)
    if start.shape != (model.n_joints,) or not np.all(np.isfinite(start)):
        raise InputError("start", f"expected {model.n_joints} finite joint angles [rad], got {start}")
    over = np.maximum(start - model.upper, model.lower - start)
    if np.any(over > 1e-9):
        j = int(np.argmax(over))
        raise InputError("start", f"joint {j + 1} starts outside its limits by {over[j]:.3f} rad")
    if isinstance(steps, (str, bytes)) or not hasattr(steps, "__iter__"):
        raise InputError("steps", f"expected a list of steps, got {st._short(steps)}")
    steps = list(steps)
    if not steps:
        raise InputError("steps", "no steps to plan: give at least one (Move, Pick, ...)")
    for k, step in enumerate(steps, start=1):
        st.check_step(step, k)  # every step checked before any is planned
    t0 = time.perf_counter()
    builder = _Builder(scene, start, config)
    for k, step in enumerate(steps, start=1):
        builder.add(step, k)
    state = builder.state
    return Plan(scene, tuple(builder.seq.phases), start, time.perf_counter() - t0, source, kind,
                dict(figures or {}), tuple(tolerances), {n: p.copy() for n, p in state.poses.items()},
                dict(state.support_of))


class _Builder:
    """Steps into phases, keeping the scene's state and one world per distinct state."""

    def __init__(self, scene: Scene, start: np.ndarray, config) -> None:
        self.scene = scene
        self.model = scene.model
        self.state = SceneState.of(scene)
        self.seq = Sequence(self.model, start, self.model.gripper.open_position, config)
        self.loop = scene.buzzer_angle
        self.pick: st.Pick | None = None
        self._worlds: dict = {}
        self._version = 0  # bumped when an object moves
        self._parts: list[str] | None = None

    def world(self, held: bool = False, allowed=(), tool_touches: str | None = None):
        state, obj = self.state, self.scene.objects.get(self.state.held or "")
        pairs = tuple(allowed)
        if tool_touches is not None:
            pairs += tuple((part, tool_touches) for part in self._tool_parts())
        key = (held and state.held, pairs, self.loop, self._version)
        if key not in self._worlds:
            self._worlds[key] = self.scene.world(
                state.poses, state.held if held else None, state.tip_to_held if held else None,
                pairs, obj.width if held and obj is not None else None, self.loop)
        return self._worlds[key]

    def _tool_parts(self) -> list[str]:
        """The tool's bodies: the tool, and its fingers if it has them."""
        if self._parts is None:
            names = set(self.scene.world().body_names)
            self._parts = [n for n in ("tool", "finger_left", "finger_right") if n in names]
        return self._parts

    def _touching(self, names) -> tuple:
        held = self.state.held
        pairs = []
        for name in names:
            pairs += [(held, name)] if held else [(part, name) for part in self._tool_parts()]
        return tuple(pairs)

    # ------------------------------------------------------------------ steps

    def add(self, step, k: int) -> None:
        first = len(self.seq.phases)
        self._add(step, k)
        if self.state.held is not None and not isinstance(step, (st.Pick, st.Place)):
            for k in range(first, len(self.seq.phases)):
                _hold(self.seq, k, self.scene.objects[self.state.held], self.state.tip_to_held)

    def _add(self, step, k: int) -> None:
        seq = self.seq
        pitch = getattr(step, "pitch", None)
        if isinstance(step, st.Move):
            seq.move(step.name or f"move {k}", self.world(self.state.held is not None),
                     step.position, self._pitch(pitch))
        elif isinstance(step, st.Line):
            world = self.world(self.state.held is not None, self._touching(step.touching))
            seq.line(step.name or f"line {k}", world, step.position, pitch, drawing=step.drawing)
        elif isinstance(step, (st.Path, st.Arc)):
            points = step.points() if isinstance(step, st.Arc) else np.asarray(step.points, dtype=float)
            pitches = np.broadcast_to(np.asarray(self._pitch(pitch) if pitch is None or np.ndim(pitch) == 0
                                                 else pitch, dtype=float), (len(points),)).copy()
            world = self.world(self.state.held is not None, self._touching(step.touching))
            loop = getattr(step, "loop", None)
            seq.path(step.name or f"{type(step).__name__.lower()} {k}", world, points, pitches,
                     loop=loop, drawing=step.drawing, step=getattr(step, "step", st.LINE_STEP))
            if loop is not None:
                self.loop = float(np.asarray(loop)[-1])
            servo = getattr(step, "servo", None)
            if servo is not None:
                seq.amend(-1, servo=np.asarray(servo, dtype=float))
        elif isinstance(step, st.Gripper):
            if step.loop is not None:
                self.loop = float(step.loop)
            g = self.model.gripper
            goal = (step.position if step.position is not None else
                    g.open_position if step.opening is None else
                    g.position_for_opening(max(step.opening, g.closed_opening)))
            seq.hold(step.name or f"gripper {k}", self.world(self.state.held is not None), goal,
                     step.duration)
        elif isinstance(step, st.Pick):
            self._pick(step, k)
        elif isinstance(step, st.Place):
            self._place(step, k)
        else:
            raise InputError(f"steps[{k - 1}]", f"not a step: {step!r}; steps are "
                             f"{', '.join(s.__name__ for s in st.STEPS)}")

    def _pitch(self, pitch):
        return float(tool_pitch(self.seq.q)) if pitch is None else float(pitch)

    def _pick(self, step: st.Pick, k: int) -> None:
        scene, state, seq = self.scene, self.state, self.seq
        if step.object not in scene.objects:
            raise InputError(f"steps[{k - 1}].object", f"unknown object {step.object!r}; objects: "
                             f"{', '.join(scene.objects) or 'none'}")
        if state.held is not None:
            raise InputError(f"steps[{k - 1}]", f"the gripper already holds {state.held!r}")
        obj = scene.objects[step.object]
        label = f"{step.name or f'pick {obj.name} (step {k})'}: "
        src = state.support_of[obj.name] or obj.name
        centre = state.poses[obj.name][:3, 3]
        grasp = centre - obj.inset * _tool_axis(centre, step.pitch)
        above = grasp + [0, 0, obj.above + step.approach]
        self._check_reach(label, f"{obj.name} on {src!r}", [above, grasp], step.pitch)
        seq.move(f"{label}approach above {src}", self.world(), above, step.pitch)
        into = self.world(tool_touches=obj.name if obj.slides_in_jaws else None)
        seq.line(f"{label}descend", into, grasp, step.pitch)
        state.tip_to_held = np.linalg.inv(forward_kinematics(seq.q, scene.tool, self.model)) @ state.poses[obj.name]
        state.held = obj.name
        lift = self.world(True, [(obj.name, src)] if state.support_of[obj.name] else [])
        g = self.model.gripper
        seq.hold(f"{label}close the gripper", into if obj.slides_in_jaws else lift,
                 g.position_for_opening(max(obj.grip_opening, g.closed_opening)),
                 event=("grasp", obj.width, obj.mass))
        seq.line(f"{label}lift", lift, above, step.pitch)
        for k in (-2, -1):  # in the fingers at the end of the grip and the lift
            _hold(seq, k, obj, state.tip_to_held)
        self.pick = step

    def _place(self, step: st.Place, k: int) -> None:
        scene, state, seq = self.scene, self.state, self.seq
        if state.held is None:
            raise InputError(f"steps[{k - 1}]", "nothing is held to place")
        if step.on not in scene.supports:
            raise InputError(f"steps[{k - 1}].on", f"unknown support {step.on!r}; supports: "
                             f"{', '.join(scene.supports) or 'none'}")
        if any(s == step.on for n, s in state.support_of.items() if n != state.held):
            raise InputError(f"steps[{k - 1}].on", f"{step.on!r} is occupied")
        obj, dst = scene.objects[state.held], scene.supports[step.on]
        assert self.pick is not None and state.tip_to_held is not None  # set by its pick
        label = f"{step.name or f'place {obj.name} (step {k})'}: "
        pitch = self.pick.pitch if step.pitch is None else step.pitch
        approach = self.pick.approach if step.approach is None else step.approach
        seat = np.array([dst.x, dst.y, dst.z + obj.seat])
        tip = _tip_for_object(seat, state.tip_to_held[:3, 3], pitch)
        above = tip + [0, 0, obj.above + approach]
        self._check_reach(label, f"{obj.name} over {dst.name!r}", [above, tip], pitch)
        held = state.tip_to_held.copy()
        seq.move(f"{label}transfer to above {dst.name}", self.world(True), above, pitch)
        land = self.world(True, [(obj.name, dst.name)])
        seq.line(f"{label}descend", land, tip, pitch)
        for k in (-2, -1):
            _hold(seq, k, obj, held)
        seq.hold(f"{label}open the gripper", land, self.model.gripper.open_position,
                 event=("release",))
        state.poses[obj.name] = forward_kinematics(seq.q, scene.tool, self.model) @ state.tip_to_held
        state.support_of[obj.name] = dst.name
        state.held, state.tip_to_held = None, None
        self._version += 1
        seq.line(f"{label}retreat", self.world(tool_touches=obj.name if obj.slides_in_jaws else None),
                 above, pitch)

    def _check_reach(self, label: str, what: str, points, pitch: float) -> None:
        sol = solve_closed_form(np.asarray(points), pitch, tool=self.scene.tool, model=self.model)
        if not np.all(sol.ok):
            k = int(np.flatnonzero(~sol.ok)[0])
            detail = (f"{sol.reach_excess[k] * 1000:.0f} mm out of reach" if not sol.in_reach[k]
                      else f"joint {int(np.argmax(sol.limit_excess[k])) + 1} past its limit")
            target = np.asarray(points, dtype=float)[k]
            near = reachable(self.scene, pitch).nearest(target)
            raise UnreachableError(f"{label}{what} cannot be reached at pitch "
                                   f"{math.degrees(pitch):.0f} deg ({detail}); the nearest tip "
                                   f"position it reaches at that pitch is ({near[0]:.3f}, "
                                   f"{near[1]:.3f}, {near[2]:.3f}) m, "
                                   f"{np.linalg.norm(near - target) * 1000:.0f} mm from the "
                                   f"target ({target[0]:.3f}, {target[1]:.3f}, {target[2]:.3f}) m",
                                   reason="out_of_reach" if not sol.in_reach[k] else "joint_limit")


def _tool_axis(point: np.ndarray, pitch: float) -> np.ndarray:
    """The tool axis (unit, base frame) when the tip is at ``point`` with ``pitch``."""
    yaw = math.atan2(point[1], point[0])
    return np.array([math.cos(pitch) * math.cos(yaw), math.cos(pitch) * math.sin(yaw), -math.sin(pitch)])


def _tip_for_object(centre: np.ndarray, object_in_tip: np.ndarray, pitch: float) -> np.ndarray:
    """The tip position that puts an object held at ``object_in_tip`` (tip frame, in the
    arm plane) at ``centre`` with tool pitch ``pitch``: the tip and the object share the
    vertical plane through the base axis."""
    yaw = math.atan2(centre[1], centre[0])
    c, s = math.cos(pitch), math.sin(pitch)
    Ry = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    cz, sz = math.cos(yaw), math.sin(yaw)
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return centre - Rz @ Ry @ object_in_tip


def _hold(seq: Sequence, index: int, obj, tip_to_held) -> None:
    """Mark phase ``index`` of ``seq`` as ending with ``obj`` in the gripper at
    ``tip_to_held``."""
    seq.amend(index, held=Held(obj.name, float(obj.mass), np.array(tip_to_held, dtype=float)))
