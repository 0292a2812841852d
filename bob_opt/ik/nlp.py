"""Inverse kinematics as a CasADi NLP, built from the same DH rows as the numeric FK.

    minimise    || q - q_ref ||^2                     (stay near the warm start / posture)
    subject to  tip(q) = target                       (3 equations, FK from the model)
                q2 + q3 + q4 = pitch                  (when the pitch is given)
                lower <= q <= upper                   (joint limits)

The symbolic tip comes from :func:`symbolic_chain`, which multiplies the model's DH rows
with :func:`bob_opt.kinematics.forward.row_constant`: there is no second copy of the chain.

The solver is CasADi's ``sqpmethod`` with the small active-set QP solver ``qrqp``: for a
4-variable problem it converges in a few iterations and costs far less per call than
IPOPT. It is built once per (model, tool, pitch given or free) and reused. When the
constrained problem has no solution (target out of reach), a bound-constrained
least-squares fallback finds the closest configuration, and the result comes back with
``success=False`` and that residual.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from bob_opt._validate import finite_array, finite_scalar
from bob_opt.errors import InputError
from bob_opt.kinematics.forward import row_constant
from bob_opt.model.arm_model import ArmModel, DHRow, Tool, default_model

#: Constraint residual [m or rad] below which a solution counts as exact.
SUCCESS_TOLERANCE = 1e-8


@dataclass(frozen=True)
class IKResult:
    """Outcome of one NLP IK solve.

    Attributes:
        q: Joint angles [rad], shape (4,): the solution, or the least-squares closest
            configuration when ``success`` is False.
        success: The constraints hold within ``SUCCESS_TOLERANCE`` inside the limits.
        residual: Norm of the tip position error [m] and pitch error [rad] at ``q``.
        iterations: SQP iterations (of the fallback too, when it ran).
        solve_time: Wall time of the call [s].
        status: The solver's return status.
    """

    q: np.ndarray
    success: bool
    residual: float
    iterations: int
    solve_time: float
    status: str


def symbolic_chain(rows: tuple[DHRow, ...], q: Any) -> Any:
    """The tip transform of ``rows`` as a CasADi SX expression in ``q`` (4x4)."""
    import casadi as ca

    T = ca.SX.eye(4)
    for row in rows:
        theta = row.theta if row.joint is None else row.theta + q[row.joint]
        c, s = ca.cos(theta), ca.sin(theta)
        rz_tz = ca.vertcat(
            ca.horzcat(c, -s, 0, 0),
            ca.horzcat(s, c, 0, 0),
            ca.horzcat(0, 0, 1, row.d),
            ca.horzcat(0, 0, 0, 1),
        )
        T = T @ ca.SX(row_constant(row)) @ rz_tz
    return T


_SQP_OPTIONS: dict[str, Any] = {
    "qpsol": "qrqp",
    "qpsol_options": {
        "print_iter": False,
        "print_header": False,
        "print_info": False,
        "error_on_fail": False,
    },
    "hessian_approximation": "exact",
    "convexify_strategy": "regularize",
    "max_iter": 30,
    "tol_pr": 1e-12,
    "tol_du": 1e-10,
    "min_step_size": 1e-14,
    "print_header": False,
    "print_iteration": False,
    "print_status": False,
    "print_time": False,
    "error_on_fail": False,
}


class NlpIK:
    """A reusable NLP IK solver for one model, tool and pitch mode.

    Args:
        model: Arm model.
        tool: Tool name or Tool.
        pitch_free: When True the pitch is not constrained.
    """

    def __init__(self, model: ArmModel, tool: str | Tool, pitch_free: bool) -> None:
        import casadi as ca

        self.model = model
        self.tool = model.tool(tool)
        self.pitch_free = pitch_free
        q = ca.SX.sym("q", 4)
        target = ca.SX.sym("target", 3)
        pitch = ca.SX.sym("pitch")
        q_ref = ca.SX.sym("q_ref", 4)
        tip = symbolic_chain(model.chain_with_tool(self.tool), q)[:3, 3]
        pitch_expr = q[1] + q[2] + q[3]
        params = ca.vertcat(target, pitch, q_ref)

        residual = tip - target if pitch_free else ca.vertcat(tip - target, pitch_expr - pitch)
        nlp = {"x": q, "p": params, "f": ca.sumsqr(q - q_ref), "g": residual}
        self._solver = ca.nlpsol("ik_nlp", "sqpmethod", nlp, _SQP_OPTIONS)
        # Fallback: closest reachable configuration, for unreachable targets. The
        # pitch error is weighted as 0.1 m per rad, a small posture term breaks ties.
        ls_res = tip - target if pitch_free else ca.vertcat(tip - target, 0.1 * (pitch_expr - pitch))
        ls = {"x": q, "p": params, "f": ca.sumsqr(ls_res) + 1e-8 * ca.sumsqr(q - q_ref)}
        self._fallback = ca.nlpsol("ik_ls", "sqpmethod", ls, _SQP_OPTIONS)
        self._residual = ca.Function("ik_residual", [q, params], [residual])
        self._lbx = model.lower
        self._ubx = model.upper
        self._zeros_g = np.zeros(3 if pitch_free else 4)

    def solve(self, position, pitch: float | None = None, q0=None) -> IKResult:
        """Solve for a tip ``position`` [m] (3,), ``pitch`` [rad] and warm start ``q0``.

        With ``q0`` None the solve is cold: the posture preference is q = 0 and a few
        fixed initial guesses (joint 1 facing the target, elbow up) are tried in turn.
        """
        t0 = time.perf_counter()
        target = finite_array(position, "position")
        if target.shape != (3,):
            raise InputError("position", f"expected shape (3,), got {target.shape}")
        if q0 is None:
            q_ref = np.clip(np.zeros(4), self._lbx, self._ubx)
        else:
            q_ref = finite_array(q0, "q0")
            if q_ref.shape != (4,):
                raise InputError("q0", f"expected shape (4,), got {q_ref.shape}")
            q_ref = np.clip(q_ref, self._lbx, self._ubx)
        if self.pitch_free:
            pitches = [0.0]
        else:
            phi = finite_scalar(pitch, "pitch")
            # The same pitch modulo 2 pi: the turn nearest the reference's first, then
            # the next nearest (q2 + q3 + q4 spans more than 2 pi within the limits).
            k = (q_ref[1] + q_ref[2] + q_ref[3] - phi) / (2.0 * math.pi)
            k_near = round(k)
            k_next = k_near + (1 if k > k_near else -1)
            pitches = [phi + 2.0 * math.pi * k_near, phi + 2.0 * math.pi * k_next]
        # A warm start is tried first; should the SQP wander off from it (it can, near
        # singular Jacobians), the cold starts follow.
        tries = [(np.concatenate([target, [phi_k], q_ref]), q_ref) for phi_k in pitches]
        iterations = 0
        if q0 is not None:
            # Every link lies in the plane through the z axis at angle q1, so q1 is
            # atan2(y, x) (or that plus pi when reaching back over the base): start it
            # so. Near the z axis (the tip above the base) the Jacobian's q1 column
            # vanishes and an SQP step from a q1 that is off can run away.
            guess = q_ref.copy()
            facing = math.atan2(target[1], target[0])
            turns = facing + np.array([0.0, math.pi, -math.pi])
            guess[0] = np.clip(turns[np.argmin(np.abs(turns - q_ref[0]))], self._lbx[0], self._ubx[0])
            for params, _ in tries:
                q, res, status, its = self._run(self._solver, guess, params, constrained=True)
                iterations += its
                if res < SUCCESS_TOLERANCE:
                    return IKResult(q, True, res, iterations, time.perf_counter() - t0, status)
        facing = math.atan2(target[1], target[0])
        for params, _ in tries:
            phi_k = params[3]
            for q2, q3 in _COLD_STARTS:
                guess = np.clip([facing, q2, q3, phi_k - q2 - q3], self._lbx, self._ubx)
                q, res, status, its = self._run(self._solver, guess, params, constrained=True)
                iterations += its
                if res < SUCCESS_TOLERANCE:
                    return IKResult(q, True, res, iterations, time.perf_counter() - t0, status)
        # No exact solution from any initial guess: the closest configuration in the limits,
        # and if that turns out exact after all (the SQP stalled), polish it.
        best: tuple[float, np.ndarray, np.ndarray] | None = None
        for params, guess in tries:
            q_fb, _, _, its = self._run(self._fallback, guess, params, constrained=False)
            iterations += its
            res_fb = self._residual_norm(q_fb, params)
            if best is None or res_fb < best[0]:
                best = (res_fb, q_fb, params)
        assert best is not None  # there is always a try
        res, q, params = best
        status = "least_squares"
        if res < 1e-4:
            q_pol, res_pol, status_pol, its = self._run(self._solver, q, params, constrained=True)
            iterations += its
            if res_pol < res:
                q, res, status = q_pol, res_pol, status_pol
        success = res < SUCCESS_TOLERANCE
        return IKResult(q, success, res, iterations, time.perf_counter() - t0, status)

    def _run(self, solver, x0, params, constrained: bool) -> tuple[np.ndarray, float, str, int]:
        if constrained:
            sol = solver(x0=x0, p=params, lbx=self._lbx, ubx=self._ubx,
                         lbg=self._zeros_g, ubg=self._zeros_g)
        else:
            sol = solver(x0=x0, p=params, lbx=self._lbx, ubx=self._ubx)
        stats = solver.stats()
        q = np.clip(np.asarray(sol["x"]).reshape(4), self._lbx, self._ubx)
        res = float(np.linalg.norm(np.asarray(sol["g"]))) if constrained else math.inf
        if not np.all(np.isfinite(q)) or not math.isfinite(res) and constrained:
            res = math.inf
        return q, res, str(stats.get("return_status", "")), int(stats.get("iter_count", 0))

    def _residual_norm(self, q: np.ndarray, params: np.ndarray) -> float:
        return float(np.linalg.norm(np.asarray(self._residual(q, params))))


#: Cold-start guesses (q2, q3) [rad], tried in turn with joint 1 facing the target and
#: q4 completing the pitch: home first, then reaching out, tucked in, elbow flexed.
_COLD_STARTS = (
    (0.0, 0.0),
    (0.8, -0.3),
    (-0.8, 0.8),
    (0.0, 1.1),
    (-1.2, 0.6),
    (1.2, 0.4),
)


_SOLVERS: dict[tuple, NlpIK] = {}


def nlp_solver(model: ArmModel, tool: str | Tool, pitch_free: bool) -> NlpIK:
    """The cached solver for (model, tool, pitch mode); built on first use."""
    tool = model.tool(tool)
    key = (id(model), tool.name, tool.L4, tool.L5, pitch_free)
    solver = _SOLVERS.get(key)
    if solver is None or solver.model is not model:  # (an entry keeps its model alive)
        solver = _SOLVERS[key] = NlpIK(model, tool, pitch_free)
    return solver


def solve_ik(
    position,
    pitch: float | None = None,
    tool: str | Tool = "standard",
    q0=None,
    model: ArmModel | None = None,
) -> IKResult:
    """Solve IK as an NLP: the configuration nearest ``q0`` that reaches the target.

    Args:
        position: Tip target in the base frame [m], shape (3,).
        pitch: Tool pitch [rad] below the horizontal; None leaves it free.
        tool: Tool name or Tool.
        q0: Warm start and preferred posture [rad], shape (4,); zeros when None.
        model: Arm model; the package default when None.

    Returns:
        An :class:`IKResult`. An unreachable target gives ``success=False`` with the
        least-squares residual, not an exception.

    Example:
        solve_ik([0.274, 0, 0.205], pitch=0.0).q -> (0, 0, 0, 0).
    """
    model = model or default_model()
    return nlp_solver(model, tool, pitch is None).solve(position, pitch, q0)
