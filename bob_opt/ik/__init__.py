"""Inverse kinematics: the BOB report's closed form and a CasADi NLP, on one model."""

from __future__ import annotations

from typing import TYPE_CHECKING

from bob_opt._lazy import attach

if TYPE_CHECKING:
    from bob_opt.ik.closed_form import ClosedFormSolution, inverse_kinematics, solve_closed_form
    from bob_opt.ik.nlp import IKResult, NlpIK, solve_ik

__getattr__, __dir__, __all__ = attach(__name__, {
    "ClosedFormSolution": "bob_opt.ik.closed_form",
    "inverse_kinematics": "bob_opt.ik.closed_form",
    "solve_closed_form": "bob_opt.ik.closed_form",
    "IKResult": "bob_opt.ik.nlp",
    "NlpIK": "bob_opt.ik.nlp",
    "solve_ik": "bob_opt.ik.nlp",
})
