"""Free moves of the tool tip: planned, collision-free moves to tip targets, in another
task's scene or on the bare table. What ``bob studio`` saves.

::

    kind = "moves"
    scene = "pick_and_place.toml"   # optional: that task file's scene (relative to this
                                    # file); its tool is then the tool
    tool = "standard"               # without a scene (the default)
    [[moves]]
    to = [0.20, 0.05, 0.10]         # tip target [m], base frame
    pitch_deg = 70.0                # tool pitch (0 horizontal, 90 pointing down)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from bob_opt.model.arm_model import ArmModel
from bob_opt.tasks.schema import Table


@dataclass(frozen=True)
class MovesTask:
    source: str
    tool: str
    scene: str | None  # the task file whose scene this uses, resolved
    moves: tuple[tuple[tuple[float, float, float], float], ...]  # (tip [m], pitch [rad])


def parse(root: Table, model: ArmModel) -> MovesTask:
    """Read a ``kind = "moves"`` task table."""
    scene = None
    if root.has("scene"):
        name = root.string("scene")
        path = (Path(root.source).parent / name).resolve()
        if not path.is_file():
            raise root.error("scene", f"no task file {name!r} next to this one ({path})")
        scene = str(path)
    tool = root.string("tool", "standard", choices=model.tool_names)
    moves = []
    for t in root.tables("moves", min_count=1):
        moves.append((t.vector3("to"),
                      math.radians(t.number("pitch_deg", 0.0, min=-180.0, max=180.0))))
        t.done()
    return MovesTask(root.source, tool, scene, tuple(moves))


def describe(task: MovesTask, model: ArmModel):
    """A planned move to each target, in the referenced task's scene (or the table)."""
    from bob_opt.planning.steps import Move
    from bob_opt.scene.scene import Scene

    if task.scene is not None:
        from bob_opt.tasks.task import load_task

        scene = load_task(task.scene, model).scene
    else:
        scene = Scene(task.tool, model)
    steps = [Move(to, pitch, f"move {i + 1}") for i, (to, pitch) in enumerate(task.moves)]
    return scene, steps, {"moves": len(steps)}, ()


def task_text(moves, scene: str | None = None, tool: str = "standard",
              start_deg=None) -> str:
    """A ``kind = "moves"`` task file's text for ``moves`` ((tip [m], pitch [rad]), ...)."""
    lines = ['# Saved by bob studio: planned moves of the tool tip.', 'kind = "moves"']
    if scene is not None:
        lines.append(f"scene = {_quoted(scene)}")
    else:
        lines.append(f"tool = {_quoted(tool)}")
    if start_deg is not None:
        lines.append("start_deg = [" + ", ".join(f"{v:.4f}" for v in start_deg) + "]")
    for to, pitch in moves:
        lines += ["", "[[moves]]", "to = [" + ", ".join(f"{v:.5f}" for v in to) + "]",
                  f"pitch_deg = {math.degrees(pitch):.3f}"]
    return "\n".join(lines) + "\n"


def _quoted(text: str) -> str:
    import json

    return json.dumps(text)
