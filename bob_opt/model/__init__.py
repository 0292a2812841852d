"""The arm model as data (one TOML file), read by every other stage."""

from bob_opt.model.arm_model import (
    ArmModel,
    DHRow,
    Gripper,
    Joint,
    ServoUnits,
    Tool,
    default_model,
    load_arm_model,
)

__all__ = ["ArmModel", "DHRow", "Gripper", "Joint", "ServoUnits", "Tool", "default_model",
           "load_arm_model"]
