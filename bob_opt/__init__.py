"""bob_opt: an optimisation-based motion stack for the ROBOTIS OpenMANIPULATOR-X.

The pipeline, one subpackage per stage, each value carrying the arm model it was made with:

    task file (tasks) -> Scene + steps (scene, planning.steps) -> Plan (planning)
      -> TimedPlan (timing) -> VerifiedPlan (verify) -> Run (control, hardware)
      -> report (report)

    scene = bob_opt.Scene(tool="standard")
    scene.add_holder("A", x=0.20, y=0.10, cube="cube_A")
    scene.add_holder("B", x=0.125, y=0.15)
    steps = [bob_opt.Gripper.open(), bob_opt.Pick("cube_A"), bob_opt.Place(on="B")]
    run = bob_opt.plan(scene, steps).time("toppra").verify().execute()
    run.report("out")

``import bob_opt`` stays light (numpy only): the names below that need CasADi, FCL,
toppra, ruckig, matplotlib or dynamixel-sdk load their modules when first used.
"""

from __future__ import annotations

import importlib
import logging

from bob_opt.errors import BobError, PlanningError, UnreachableError
from bob_opt.ik.closed_form import inverse_kinematics, solve_closed_form
from bob_opt.ik.nlp import IKResult, solve_ik
from bob_opt.kinematics.forward import forward_kinematics, frames, tool_pitch
from bob_opt.model.arm_model import ArmModel, Tool, default_model, load_arm_model

logging.getLogger(__name__).addHandler(logging.NullHandler())

__version__ = "0.1.0"

#: The pipeline's public names, by the module that defines them (loaded on first use).
_LAZY = {
    "Scene": "bob_opt.scene.scene",
    "Move": "bob_opt.planning.steps",
    "Line": "bob_opt.planning.steps",
    "Path": "bob_opt.planning.steps",
    "Arc": "bob_opt.planning.steps",
    "Gripper": "bob_opt.planning.steps",
    "Pick": "bob_opt.planning.steps",
    "Place": "bob_opt.planning.steps",
    "plan": "bob_opt.planning.plan",
    "Plan": "bob_opt.planning.plan",
    "TimedPlan": "bob_opt.timing.plan",
    "VerifiedPlan": "bob_opt.verify.plan",
    "Run": "bob_opt.control.run",
    "load_task": "bob_opt.tasks.task",
    "Task": "bob_opt.tasks.task",
    "EmulatorConfig": "bob_opt.emulator.config",
}


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'bob_opt' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


__all__ = [
    "ArmModel",
    "BobError",
    "IKResult",
    "PlanningError",
    "Tool",
    "UnreachableError",
    "default_model",
    "forward_kinematics",
    "frames",
    "inverse_kinematics",
    "load_arm_model",
    "solve_closed_form",
    "solve_ik",
    "tool_pitch",
    *_LAZY,
]
