"""Closed-form, gripper-aware inverse kinematics: the BOB report's section 1.3 and 2.1.

The BOB report writes joints 2-4 and the tool angle with the opposite sign to ours:

    report's theta_2, theta_3, theta_4 = -q2, -q3, -q4     report's theta_g = -phi

Its formulas are implemented below in the BOB report's angles and mapped back at the end.
Steps, for a tip target (x, y, z) and tool pitch phi:

1. theta_1 = atan2(y, x); planar reduction x' = sqrt(x^2 + y^2), y' = z - 0.077.
2. Gripper-aware step back from the tip to the wrist (the BOB report's 2.1):
   theta_go = theta_g - atan2(L5, L4), D_go = sqrt(L4^2 + L5^2),
   wrist = tip - D_go (cos theta_go, sin theta_go).
3. R-formula: L2 cos theta_3 + L1 sin theta_3 = R sin(theta_3 + alpha) with
   R = sqrt(L1^2 + L2^2), alpha = atan2(L2, L1); the sign of cos(theta_3 + alpha)
   picks the elbow branch (positive is "up", the branch that holds q = 0).
4. theta_2 from (x', y') = Rot(theta_2) (k1, k2), k1 = L3 c3 + L2, k2 = L3 s3 + L1,
   with atan2 on both sides (the BOB report's R-formula, valid in every quadrant).
5. theta_4 = theta_g - theta_2 - theta_3, i.e. q4 = phi - q2 - q3.

Example (standard tool)::

    >>> inverse_kinematics([0.274, 0.0, 0.205], pitch=0.0)
    array([0., 0., 0., 0.])
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bob_opt._validate import finite_array
from bob_opt.errors import InputError, UnreachableError
from bob_opt.ik import ELBOWS
from bob_opt.kinematics.planar import planar_arm
from bob_opt.model.arm_model import ArmModel, Tool, default_model


@dataclass(frozen=True)
class ClosedFormSolution:
    """Batched closed-form IK result.

    Attributes:
        q: Joint angles [rad], shape (..., 4); NaN where the target is out of reach.
        in_reach: Shape (...,): the wrist target lies in the reachable shell.
        reach_excess: Shape (...,): how far [m] the wrist target lies outside the shell
            (0 inside).
        limit_excess: Shape (..., 4): how far [rad] each joint lies outside its limits
            (0 within; NaN where out of reach).
    """

    q: np.ndarray
    in_reach: np.ndarray
    reach_excess: np.ndarray
    limit_excess: np.ndarray

    @property
    def ok(self) -> np.ndarray:
        """Shape (...,): reachable and within every joint limit."""
        return self.in_reach & np.all(self.limit_excess <= 0.0, axis=-1)


def _wrap(angle: np.ndarray) -> np.ndarray:
    """Wrap to (-pi, pi]."""
    return np.pi - np.mod(np.pi - angle, 2.0 * np.pi)


def solve_closed_form(
    position,
    pitch,
    tool: str | Tool = "standard",
    elbow: str = "up",
    model: ArmModel | None = None,
) -> ClosedFormSolution:
    """Closed-form IK for every target, without raising on unreachable ones.

    Args:
        position: Tip targets in the base frame [m], shape (..., 3).
        pitch: Tool pitch phi [rad] below the horizontal, broadcastable to (...,).
        tool: Tool name or :class:`Tool`.
        elbow: ``"up"`` or ``"down"``.
        model: Arm model; the package default when None.
    """
    model = model or default_model()
    tool = model.tool(tool)
    if elbow not in ELBOWS:
        raise InputError("elbow", f"must be one of {ELBOWS}, got {elbow!r}")
    p = finite_array(position, "position", last_dim=3)
    phi = finite_array(pitch, "pitch")
    try:
        phi = np.broadcast_to(phi, p.shape[:-1])
    except ValueError:
        raise InputError("pitch", f"shape {phi.shape} does not match position {p.shape}") from None
    arm = planar_arm(model)
    L1, L2, L3 = arm.L1, arm.L2, arm.L3

    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    theta1 = np.arctan2(y, x)
    r = np.hypot(x, y)
    h = z - arm.shoulder_height

    # Step back from the tip to the wrist along the tool (BOB report's theta_go, D_go).
    theta_g = -phi
    d_go = np.hypot(tool.L4, tool.L5)
    theta_go = theta_g - np.arctan2(tool.L5, tool.L4)
    xw = r - d_go * np.cos(theta_go)
    yw = h - d_go * np.sin(theta_go)

    # theta_3 by the R-formula.
    R = arm.upper_arm
    alpha = np.arctan2(L2, L1)
    dist2 = xw * xw + yw * yw
    s = (dist2 - L3 * L3 - L2 * L2 - L1 * L1) / (2.0 * L3 * R)
    in_reach = np.abs(s) <= 1.0
    inner, outer = arm.wrist_reach
    dist = np.sqrt(dist2)
    reach_excess = np.maximum(np.maximum(dist - outer, inner - dist), 0.0)
    s_c = np.clip(s, -1.0, 1.0)
    c = np.sqrt(1.0 - s_c * s_c)
    if elbow == "down":
        c = -c
    theta3 = np.arctan2(s_c, c) - alpha

    # theta_2 from the rotation that takes (k1, k2) to (x', y').
    k1 = L3 * np.cos(theta3) + L2
    k2 = L3 * np.sin(theta3) + L1
    theta2 = np.arctan2(yw, xw) - np.arctan2(k2, k1)

    q = np.empty(p.shape[:-1] + (4,))
    q[..., 0] = theta1
    q[..., 1] = _wrap(-theta2)
    q[..., 2] = _wrap(-theta3)
    q[..., 3] = _wrap(phi - q[..., 1] - q[..., 2])
    q[~in_reach] = np.nan

    lower, upper = model.lower, model.upper
    limit_excess = np.maximum(np.maximum(lower - q, q - upper), 0.0)
    return ClosedFormSolution(q=q, in_reach=in_reach, reach_excess=reach_excess,
                              limit_excess=limit_excess)


def inverse_kinematics(
    position,
    pitch,
    tool: str | Tool = "standard",
    elbow: str = "up",
    model: ArmModel | None = None,
) -> np.ndarray:
    """Joint angles that put the tool tip at ``position`` with tool pitch ``pitch``.

    Args:
        position: Tip target(s) in the base frame [m], shape (3,) or (..., 3).
        pitch: Tool pitch phi [rad], the tool axis's angle below the horizontal
            (0 horizontal, pi/2 pointing down).
        tool: Tool name (``standard``, ``offset``, ``pen``, ``buzzer``) or a Tool.
        elbow: ``"up"`` (the branch holding q = 0) or ``"down"``.
        model: Arm model; the package default when None.

    Returns:
        q [rad], shape (..., 4).

    Raises:
        UnreachableError: for the first target that is out of reach (with the distance
            outside the reachable shell) or breaks a joint limit (with the joint and by
            how much).

    Example:
        (0.274, 0, 0.205) m at pitch 0 -> q = (0, 0, 0, 0);
        (0.148, 0, 0.079) m at pitch pi/2 -> q = (0, 0, 0, pi/2).
    """
    sol = solve_closed_form(position, pitch, tool=tool, elbow=elbow, model=model)
    if np.all(sol.ok):
        return sol.q
    p = np.asarray(position, dtype=float).reshape(-1, 3)
    flat_reach = sol.in_reach.reshape(-1)
    flat_excess = sol.reach_excess.reshape(-1)
    flat_limits = sol.limit_excess.reshape(-1, 4)
    n_bad = int(np.count_nonzero(~sol.ok))
    more = f" ({n_bad} of {flat_reach.size} targets fail)" if flat_reach.size > 1 else ""
    model = model or default_model()
    for i in range(flat_reach.size):
        target = p[i]
        where = f"target ({target[0]:.4f}, {target[1]:.4f}, {target[2]:.4f}) m"
        if not flat_reach[i]:
            raise UnreachableError(
                f"{where} is out of reach: the wrist lies {flat_excess[i] * 1000:.1f} mm "
                f"outside the reachable shell{more}",
                reason="out_of_reach",
                distance=float(flat_excess[i]),
            )
        bad = np.flatnonzero(flat_limits[i] > 0.0)
        if bad.size:
            j = int(bad[np.argmax(flat_limits[i][bad])])
            joint = model.joints[j]
            raise UnreachableError(
                f"{where}, elbow {elbow}: joint {j + 1} ({joint.name}) breaks its limit "
                f"[{joint.lower:.3f}, {joint.upper:.3f}] rad by {flat_limits[i][j]:.4f} rad{more}",
                reason="joint_limit",
                joint=j + 1,
                excess=float(flat_limits[i][j]),
            )
    raise AssertionError("unreachable: a failing target was not found")  # pragma: no cover
