"""bob_opt: an optimisation-based motion stack for the ROBOTIS OpenMANIPULATOR-X.

The pipeline, one subpackage per stage:

    task file -> scene -> planning -> timing -> verification -> control -> hardware -> report

``import bob_opt`` stays light (numpy only): CasADi, FCL, toppra, ruckig, matplotlib and
dynamixel-sdk are imported by the modules that need them, when they are first used.
"""

from __future__ import annotations

import logging

from bob_opt.errors import BobError, PlanningError, UnreachableError
from bob_opt.ik.closed_form import inverse_kinematics, solve_closed_form
from bob_opt.ik.nlp import IKResult, solve_ik
from bob_opt.kinematics.forward import forward_kinematics, frames, tool_pitch
from bob_opt.model.arm_model import ArmModel, Tool, default_model, load_arm_model

logging.getLogger(__name__).addHandler(logging.NullHandler())

__version__ = "0.1.0"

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
]
