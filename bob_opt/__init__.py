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

``import bob_opt`` stays light (the standard library only): every name below loads its
module when first used, so that CasADi, FCL, numba, toppra and the rest load only for
what a program uses.
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING

from bob_opt import errors as _errors
from bob_opt._lazy import attach
from bob_opt.errors import (BobError, BusError, CollisionRisk, ExecutionError, GoalInCollision,
                            GraspError, HardwareError, InputError, Interrupted, ModelError,
                            PlanningError, RecordError, ServoSettingError, StartInCollision,
                            TimingError, TrackingError, UnknownToolError, UnreachableError,
                            WatchdogTripped)

if TYPE_CHECKING:
    from bob_opt.api import Plan, Run, TimedPlan, VerifiedPlan, plan
    from bob_opt.emulator.config import EmulatorConfig
    from bob_opt.ik.closed_form import inverse_kinematics, solve_closed_form
    from bob_opt.ik.nlp import IKResult, solve_ik
    from bob_opt.ik.reach import ReachableRegion, reachable
    from bob_opt.kinematics.forward import forward_kinematics, frames, tool_pitch
    from bob_opt.model.arm_model import ArmModel, Tool, default_model, load_arm_model
    from bob_opt.planning.steps import Arc, Gripper, Line, Move, Path, Pick, Place
    from bob_opt.scene.scene import Scene
    from bob_opt.tasks.task import Task, load_task

logging.getLogger(__name__).addHandler(logging.NullHandler())

__version__ = "0.1.0"

#: The public names: those imported for type checkers above, each loaded on first use.
__getattr__, __dir__, _names = attach(__name__)

#: Every error class (bob_opt.errors, the standard library only) is exported as well.
#: ``Path`` (the tip-path step) is left out of ``__all__`` so that ``from bob_opt import *``
#: does not rebind pathlib's; ``bob_opt.Path`` is unchanged.
_ERRORS = [name for name, value in vars(_errors).items()
           if isinstance(value, type) and issubclass(value, BaseException)
           and value.__module__ == _errors.__name__]
__all__ = sorted({*_names, *_ERRORS} - {"Path"})
