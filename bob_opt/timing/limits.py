"""Per-joint kinematic limits used by timing, verification and metrics."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bob_opt.errors import InputError
from bob_opt.model.arm_model import ArmModel


@dataclass(frozen=True)
class JointLimits:
    """Velocity [rad/s], acceleration [rad/s^2] and jerk [rad/s^3] limits, each (n,)."""

    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray

    def __post_init__(self) -> None:
        n = None
        for name in ("velocity", "acceleration", "jerk"):
            arr = np.atleast_1d(np.asarray(getattr(self, name), dtype=float))
            if arr.ndim != 1 or (n is not None and arr.shape[0] != n):
                raise InputError(f"limits.{name}", f"expected shape ({n or 'n'},), got {arr.shape}")
            if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
                raise InputError(f"limits.{name}", f"must be finite and > 0, got {arr.tolist()}")
            n = arr.shape[0]
            object.__setattr__(self, name, arr)

    @property
    def n(self) -> int:
        return self.velocity.shape[0]

    @classmethod
    def from_model(cls, model: ArmModel, scale: float = 1.0) -> "JointLimits":
        """The model's timing limits (velocity: each joint's ``trajectory_velocity``),
        optionally all scaled by ``scale``."""
        return cls(model.timing_velocity * scale, model.acceleration_limit * scale,
                   model.jerk_limit * scale)

    @classmethod
    def servo(cls, model: ArmModel) -> "JointLimits":
        """What bounds a torque-limited timing kinematically: each servo's own velocity
        limit; acceleration and jerk are left to the torque (bounds far above them)."""
        n = model.n_joints
        velocity = np.array([j.velocity_limit for j in model.joints], dtype=float)
        return cls(velocity, np.full(n, 1e4), np.full(n, 1e7))
