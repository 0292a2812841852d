"""Inverse kinematics: the BOB report's closed form and a CasADi NLP, on one model."""

from __future__ import annotations

from typing import TYPE_CHECKING

from bob_opt._lazy import attach

if TYPE_CHECKING:
    from bob_opt.ik.closed_form import ClosedFormSolution, inverse_kinematics, solve_closed_form
    from bob_opt.ik.nlp import IKResult, NlpIK, solve_ik

#: The public names: those imported for type checkers above, each loaded on first use.
__getattr__, __dir__, __all__ = attach(__name__)

#: The closed form's two branches (light: a task file names one without loading IK).
ELBOWS = ("up", "down")
