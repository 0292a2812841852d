"""Task files: a TOML file becomes a :class:`Task` -- a scene and its steps -- and nothing
more. Each kind of task is a module here with ``parse(root, model)`` (the file, validated:
every error names the file, the key and the problem) and ``describe(spec, model)``
(the scene, the steps, the task's figures and its tolerances)."""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import numpy as np

from bob_opt.errors import BobError
from bob_opt.model.arm_model import ArmModel, default_model
from bob_opt.tasks.schema import load_toml
from bob_opt.planning.tolerance import TIP_TOLERANCE_MM, Tolerance
from bob_opt.timing.methods import RUN_TIMINGS

if TYPE_CHECKING:
    from bob_opt.api import Plan as ChainedPlan
    from bob_opt.scene.scene import Scene

KINDS = ("square", "pick_and_place", "drawing", "buzz_wire", "moves")
@dataclass(frozen=True)
class Task:
    """A validated task: its scene and steps, and what the file says about running them.

    Attributes:
        timing: The file's timing method (default toppra).
        start: The file's start configuration [rad], or None (the default start).
        figures: Task figures for the report. tolerances: The task's own Tolerance s.
    """

    source: str
    kind: str
    scene: Scene
    steps: tuple
    timing: str = "toppra"
    start: np.ndarray | None = None
    figures: dict = field(default_factory=dict)
    tolerances: tuple = ()

    def plan(self, start=None, config=None) -> ChainedPlan:
        """Plan the steps (from ``start`` [rad], else the file's, else the default): a
        :class:`bob_opt.api.Plan`, which times itself; errors name this task's file."""
        from bob_opt.api import plan  # (the planning stage is slow to import)

        try:
            return plan(self.scene, self.steps, self.start if start is None else start, config,
                        self.source, self.kind, self.figures, self.tolerances)
        except BobError as exc:
            if self.source not in str(exc):
                exc.args = (f"{self.source}: {exc}",)
            raise



def load_task(path: str | Path, model: ArmModel | None = None,
              validated: Callable[[], None] | None = None) -> Task:
    """Read and validate the task file at ``path``; ``validated()``, if given, is called
    once the file is found valid, before its scene and steps are built.

    Raises:
        InputError: a bad file (which file, which key, what is wrong).
        UnreachableError: a target the task names that the arm cannot reach.
    """
    model = model or default_model()
    root = load_toml(path)
    kind = root.string("kind", choices=KINDS)
    module = importlib.import_module(f"bob_opt.tasks.{kind}")
    timing = root.string("timing", "toppra", choices=RUN_TIMINGS)
    start = np.radians(root.vector("start_deg", 4)) if root.has("start_deg") else None
    if start is not None:
        over = np.maximum(start - model.upper, model.lower - start)
        if np.any(over > 1e-9):
            j = int(np.argmax(over))
            raise root.error("start_deg", f"joint {j + 1} starts outside its limits by "
                                          f"{np.degrees(over[j]):.1f} deg")
    tip_mm = root.number("tip_tolerance_mm", TIP_TOLERANCE_MM, positive=True, max=50.0)
    spec = module.parse(root, model)
    root.done()
    if validated is not None:
        validated()
    scene, steps, figures, tolerances = module.describe(spec, model)
    tolerances = (*tolerances, Tolerance("tip_path_max_deviation_mm", tip_mm, True, "tip_tolerance_mm"))
    return Task(str(path), kind, scene, tuple(steps), timing, start, figures, tuple(tolerances))
