"""Phases: the pieces every plan is made of, in order, each a joint path in its own
collision world (what is held, what may touch) with the gripper's goal during it.

* ``move``  -- planned by the :class:`~bob_opt.planning.Planner` (grid A* + refinement);
* ``line``  -- a straight task-space line from the current tip (descend, lift, draw),
  sampled every 5 mm and solved with the closed form, then swept-checked;
* ``path``  -- a polyline of tip points (pen strokes, the buzz wire);
* ``hold``  -- stand still while the gripper opens or closes.

:class:`Sequence` keeps the current configuration and gripper so each phase starts
where the last one ended.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np

from bob_opt.collision.swept import check_path
from bob_opt.collision.world import CollisionWorld
from bob_opt.errors import PlanningError, UnreachableError
from bob_opt.ik.closed_form import solve_closed_form
from bob_opt.kinematics.forward import forward_kinematics, tool_pitch
from bob_opt.model.arm_model import ArmModel
from bob_opt.planning.planner import Planner, PlannerConfig
from bob_opt.planning.steps import HOLD_TIME, LINE_STEP

MAX_PATH_LENGTH = 5.0  # [m] a sanity bound on one tip path


@dataclass(frozen=True)
class Held:
    """An object in the gripper: its scene ``name``, its ``mass`` [kg] (for the phase's
    dynamics) and its ``pose`` in the tool tip's frame (4x4)."""

    name: str
    mass: float
    pose: np.ndarray


@dataclass(frozen=True, eq=False)
class Phase:
    """One piece of a task. ``vias`` [rad] (m, 4); ``gripper`` goal [rad] at the servo;
    ``loop`` the buzzer loop angle [rad] per via (buzzer tool only).

    Attributes:
        event: ``("grasp", width [m], mass [kg])`` or ``("release",)`` at the phase's end.
        planned: The planner's result for a ``move``.
        ideal: The tip points [m] the phase should follow (strokes, the wire).
        min_clearance: The planned clearance [m] of a ``line`` or ``path`` (its swept check).
        servo: The gripper servo's goal [rad] per via, where it changes along the phase
            (the buzzer's loop), else None: ``gripper`` throughout.
        held: What the gripper holds at the phase's end, else None.
    """

    name: str
    kind: str
    vias: np.ndarray
    world: CollisionWorld
    gripper: float
    duration: float = 0.0  # hold phases
    loop: np.ndarray | None = None
    drawing: bool = False
    event: tuple | None = None
    planning_time: float = 0.0
    planned: object = None
    ideal: np.ndarray | None = None
    min_clearance: float | None = None
    servo: np.ndarray | None = None
    held: Held | None = None


class Sequence:
    """Builds phases one after another from a start configuration."""

    def __init__(self, model: ArmModel, start_q, gripper: float,
                 planner_config: PlannerConfig | None = None) -> None:
        self.model = model
        self.q = np.asarray(start_q, dtype=float)
        self.gripper = float(gripper)
        self.loop: float | None = None
        self.phases: list[Phase] = []
        self.planner_config = planner_config or PlannerConfig()
        self._planners: dict[int, Planner] = {}

    def _planner(self, world: CollisionWorld) -> Planner:
        key = id(world)
        if key not in self._planners:
            self._planners[key] = Planner(world, self.planner_config)
        return self._planners[key]

    def move(self, name: str, world: CollisionWorld, position, pitch: float) -> Phase:
        """A planned, collision-free move to the tip ``position`` [m] at ``pitch`` [rad]."""
        t0 = time.perf_counter()
        planned = self._planner(world).plan(self.q, position, pitch, "current position", name)
        phase = Phase(name, "move", planned.q, world, self.gripper,
                      planning_time=time.perf_counter() - t0, planned=planned)
        return self._add(phase)

    def line(self, name: str, world: CollisionWorld, position, pitch: float | None = None,
             drawing: bool = False) -> Phase:
        """A straight line of the tip from where it is to ``position`` [m]."""
        pitch = float(tool_pitch(self.q)) if pitch is None else pitch
        start = forward_kinematics(self.q, world.tool, self.model)[:3, 3]
        return self.path(name, world, np.array([start, position]), [float(tool_pitch(self.q)), pitch],
                         drawing=drawing)

    def path(self, name: str, world: CollisionWorld, points, pitches, loop=None,
             drawing: bool = False, step: float = LINE_STEP) -> Phase:
        """The tip along the polyline ``points`` (k, 3) [m] with ``pitches`` (k,) [rad]
        (and the buzzer loop at ``loop`` (k,) [rad]), sampled every ``step`` [m]."""
        t0 = time.perf_counter()
        points = np.asarray(points, dtype=float)
        pitches = np.asarray(pitches, dtype=float)
        total = float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())
        if total > MAX_PATH_LENGTH:
            raise PlanningError(f"{name}: the tip path is {total:.1f} m long, more than the arm "
                                f"can reach across ({MAX_PATH_LENGTH} m)")
        dense, dense_pitch, dense_loop = [points[:1]], [pitches[:1]], [] if loop is None else [np.asarray(loop[:1])]
        for k in range(len(points) - 1):
            length = float(np.linalg.norm(points[k + 1] - points[k]))
            n = max(int(math.ceil(length / step)), 1)
            n = max(n, int(math.ceil(15 * abs(pitches[k + 1] - pitches[k]) / (math.pi / 2))))
            s = np.linspace(0.0, 1.0, n + 1)[1:, None]
            dense.append(points[k] + s * (points[k + 1] - points[k]))
            dense_pitch.append(pitches[k] + s[:, 0] * (pitches[k + 1] - pitches[k]))
            if loop is not None:
                dense_loop.append(loop[k] + s[:, 0] * (loop[k + 1] - loop[k]))
        tips, phis = np.vstack(dense), np.concatenate(dense_pitch)
        sol = solve_closed_form(tips, phis, tool=world.tool, model=self.model)
        if not np.all(sol.ok):
            bad = int(np.flatnonzero(~sol.ok)[0])
            p = tips[bad]
            why = (f"{sol.reach_excess[bad] * 1000:.1f} mm out of reach" if not sol.in_reach[bad]
                   else f"joint {int(np.argmax(sol.limit_excess[bad])) + 1} past its limit")
            raise UnreachableError(f"{name}: the tip cannot reach ({p[0]:.3f}, {p[1]:.3f}, "
                                   f"{p[2]:.3f}) m on its way ({why})", reason="out_of_reach"
                                   if not sol.in_reach[bad] else "joint_limit")
        q = sol.q
        if np.abs(q[0] - self.q).max() > 1e-6:
            # the path starts where the arm is, on the same IK branch
            if np.abs(q[0] - self.q).max() > 1e-3:
                raise PlanningError(f"{name}: the path does not start at the current configuration")
            q[0] = self.q
        loop_arr = np.concatenate(dense_loop) if loop is not None else None
        full = q if loop_arr is None else np.column_stack([q, loop_arr])
        check = check_path(world, full)
        if not check.ok:
            raise PlanningError(f"{name}: {check.contact} on the way")
        phase = Phase(name, "line" if len(points) == 2 else "path", q, world, self.gripper,
                      loop=loop_arr, drawing=drawing, planning_time=time.perf_counter() - t0,
                      ideal=points, min_clearance=check.min_clearance)
        return self._add(phase)

    def hold(self, name: str, world: CollisionWorld, gripper: float | None = None,
             duration: float = HOLD_TIME, event: tuple | None = None) -> Phase:
        """Stand still (while the gripper moves to ``gripper`` [rad])."""
        if gripper is not None:
            self.gripper = float(gripper)
        phase = Phase(name, "hold", self.q[None, :].copy(), world, self.gripper,
                      duration=duration, event=event)
        return self._add(phase)

    def amend(self, index: int, **changes) -> Phase:
        """Phase ``index`` (negative: from the end) with ``changes`` (as
        :func:`dataclasses.replace`), in place of the one there: a phase is frozen once
        made, so what the steps learn later (what it holds, the servo's schedule) comes
        in through here, before the plan is made."""
        phase = self.phases[index] = replace(self.phases[index], **changes)
        return phase

    def _add(self, phase: Phase) -> Phase:
        self.phases.append(phase)
        self.q = phase.vias[-1].copy()
        if phase.loop is not None:
            self.loop = float(phase.loop[-1])
        return phase
