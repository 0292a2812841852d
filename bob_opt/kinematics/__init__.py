"""Forward kinematics of the model's DH chain, and its planar reduction."""

from __future__ import annotations

from typing import TYPE_CHECKING

from bob_opt._lazy import attach

if TYPE_CHECKING:
    from bob_opt.kinematics.forward import Frames, forward_kinematics, frames, tool_pitch
    from bob_opt.kinematics.planar import PlanarArm, planar_arm

__getattr__, __dir__, __all__ = attach(__name__, {
    "Frames": "bob_opt.kinematics.forward",
    "forward_kinematics": "bob_opt.kinematics.forward",
    "frames": "bob_opt.kinematics.forward",
    "tool_pitch": "bob_opt.kinematics.forward",
    "PlanarArm": "bob_opt.kinematics.planar",
    "planar_arm": "bob_opt.kinematics.planar",
})
