"""Forward kinematics of the model's DH chain, and its planar reduction."""

from __future__ import annotations

from typing import TYPE_CHECKING

from bob_opt._lazy import attach

if TYPE_CHECKING:
    from bob_opt.kinematics.forward import Frames, forward_kinematics, frames, tool_pitch
    from bob_opt.kinematics.planar import PlanarArm, planar_arm

#: The public names: those imported for type checkers above, each loaded on first use.
__getattr__, __dir__, __all__ = attach(__name__)
