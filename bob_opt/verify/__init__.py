"""Verification of timed trajectories before any motion: joint, velocity and
acceleration limits, and swept collision of the trajectory as timed."""

from bob_opt.verify.checks import Verification, verify_trajectory

__all__ = ["Verification", "verify_trajectory"]
