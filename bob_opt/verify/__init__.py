"""Verification of timed trajectories before any motion: joint, velocity and
acceleration limits, and swept collision of the trajectory as timed."""

from __future__ import annotations

from typing import TYPE_CHECKING

from bob_opt._lazy import attach

if TYPE_CHECKING:
    from bob_opt.verify.checks import Verification, verify_trajectory

#: The public names: those imported for type checkers above, each loaded on first use.
__getattr__, __dir__, __all__ = attach(__name__)
