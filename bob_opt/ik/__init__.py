"""Inverse kinematics: the BOB report's closed form and a CasADi NLP, on one model."""

from bob_opt.ik.closed_form import ClosedFormSolution, inverse_kinematics, solve_closed_form
from bob_opt.ik.nlp import IKResult, NlpIK, solve_ik

__all__ = ["ClosedFormSolution", "IKResult", "NlpIK", "inverse_kinematics", "solve_closed_form",
           "solve_ik"]
