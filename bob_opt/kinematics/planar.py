"""The arm's planar geometry, derived from the model's DH chain.

Joints 2-4 are parallel pitch joints, so after joint 1 the arm is a planar 3-link chain
in the (r, h) plane: r the radial distance from the joint-1 axis, h the height above the
shoulder (joint-2) axis. The closed-form IK and the planner work in this plane; both read
the lengths here, which are measured off the model's own forward kinematics at q = 0.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass

import numpy as np

from bob_opt.errors import ModelError
from bob_opt.kinematics.forward import chain_transforms
from bob_opt.model.arm_model import ArmModel

_TOL = 1e-9


@dataclass(frozen=True)
class PlanarArm:
    """Lengths of the planar chain [m], in the BOB report's names.

    Attributes:
        shoulder_height: Height of the joint-2 axis above the base (the BOB report's 77 mm).
        L1: Upward part of the upper arm at q = 0 (128 mm).
        L2: Forward part of the upper arm at q = 0, the elbow offset (24 mm).
        L3: Forearm, joint 3 to joint 4 (124 mm).
    """

    shoulder_height: float
    L1: float
    L2: float
    L3: float

    @property
    def upper_arm(self) -> float:
        """Joint 2 to joint 3 distance, sqrt(L1^2 + L2^2) [m]."""
        return math.hypot(self.L1, self.L2)

    @property
    def wrist_reach(self) -> tuple[float, float]:
        """Inner and outer radius [m] of the annulus the wrist can reach from joint 2."""
        return abs(self.upper_arm - self.L3), self.upper_arm + self.L3


#: Measured planar arms by the model's id; a model is frozen, so its arm never changes.
_MEASURED: dict[int, tuple[weakref.ref, PlanarArm]] = {}


def planar_arm(model: ArmModel) -> PlanarArm:
    """Measure the planar chain from the model, checking the assumptions it needs (once
    per model)."""
    found = _MEASURED.get(id(model))
    if found is not None and found[0]() is model:
        return found[1]
    if model.n_joints != 4:
        raise ModelError("joints", f"the planar arm needs 4 joints, the model has {model.n_joints}")
    frames = chain_transforms(model.chain, np.zeros(4))
    by_joint = {}
    for k, row in enumerate(model.chain):
        if row.joint is not None:
            by_joint[row.joint] = frames[k]
    axis_1 = by_joint[0][:3, 2]
    if not np.allclose(axis_1, [0, 0, 1], atol=_TOL) or not np.allclose(
        by_joint[0][:2, 3], 0, atol=_TOL
    ):
        raise ModelError("chain", "joint 1 must turn about the base z axis")
    for j in (1, 2, 3):
        if not np.allclose(by_joint[j][:3, 2], [0, 1, 0], atol=_TOL):
            raise ModelError(
                "chain", f"joint {j + 1} axis must be +y at q = 0 (pitch, positive forward/down)"
            )
    shoulder, elbow, wrist = (by_joint[j][:3, 3] for j in (1, 2, 3))
    if not np.allclose(shoulder[:2], 0, atol=_TOL) or abs(elbow[1]) > _TOL or abs(wrist[1]) > _TOL:
        raise ModelError("chain", "joints 2-4 must lie in the x-z plane at q = 0")
    upper = elbow - shoulder
    forearm = wrist - elbow
    if abs(forearm[2]) > _TOL or forearm[0] <= 0:
        raise ModelError("chain", "the forearm must point along +x at q = 0")
    # The tool rows start from joint 4's frame: its x axis must be the forward horizontal.
    if not np.allclose(by_joint[3][:3, 0], [1, 0, 0], atol=_TOL):
        raise ModelError("chain", "joint 4's x axis must point along +x at q = 0")
    result = PlanarArm(
        shoulder_height=float(shoulder[2]),
        L1=float(upper[2]),
        L2=float(upper[0]),
        L3=float(forearm[0]),
    )
    key = id(model)

    def forget(_: object) -> None:
        _MEASURED.pop(key, None)

    _MEASURED[key] = (weakref.ref(model, forget), result)
    return result
