"""Forward kinematics of the model's DH chain, and its planar reduction."""

from bob_opt.kinematics.forward import Frames, forward_kinematics, frames, tool_pitch
from bob_opt.kinematics.planar import PlanarArm, planar_arm

__all__ = ["Frames", "PlanarArm", "forward_kinematics", "frames", "planar_arm", "tool_pitch"]
