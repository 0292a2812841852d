"""Torque-limited time-optimal timing (``toppra-torque``): TOPP-RA under the torque the
servos have at each speed, instead of hand-set velocity and acceleration caps.

The constraint, per joint j at every gridpoint of the path q(s) (x = ṡ², u = s̈):

    |τ_j(q, q'ṡ, q'u + q''x) + f_c sign(q̇_j)| ≤ m τ_stall (1 − |q̇_j| / ω₀) − D_j |q̇_j|

τ is the rigid-body inverse dynamics (:class:`~bob_opt.physics.dynamics.ArmDynamics`, the
held object included), linear in (u, x): a u + b x + c. The speed terms are not: |q̇_j| =
|q'_j| √x. Since √ is concave, its tangent at any x₀ > 0 bounds it from above everywhere,
√x ≤ (x + x₀) / (2 √x₀), so replacing |q̇_j| by that bound gives a *linear* constraint
that is stricter than the true one: every solution is feasible. The tangent is tight at
x₀, so the timing is iterated: the first pass takes x₀ where the joints would move at
``FIRST_SPEED`` of the no-load speed (tight near rest, where a heavy load needs all the
torque there is; cautious above), each next pass the previous solution's x (at least
``X_FLOOR``), and the fastest pass is kept. Dry friction is taken at its full size
against the motion either way.

Between gridpoints the path acceleration is constant (as in
:mod:`~bob_opt.timing.toppra_retime`); the result is then checked at 1 ms and slowed down
uniformly, just enough, where a sample is over the limit.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.interpolate import CubicSpline

from bob_opt.errors import InputError, TimingError
from bob_opt.timing.limits import JointLimits
from bob_opt.timing.quintic import check_vias
from bob_opt.timing.toppra_retime import _compose, gridpoints_for, path_parameter
from bob_opt.timing.trajectory import Trajectory

PASSES = 6
FIRST_SPEED = 0.25  # of the no-load speed: where the first pass's tangents touch
X_FLOOR = 1e-4  # [rad^2/s^2 of path] the least x0 a tangent is taken at
CHECK_DT = 1e-3  # [s] the 1 ms check of the result
SLOWDOWN = 1.01  # time scale steps when the check finds a sample over the limit


def _constraint(dyn, x0: np.ndarray):
    """A toppra LinearConstraint for the speed-torque limit, tangents at ``x0`` per
    gridpoint."""
    from toppra.constraint import DiscretizationType, LinearConstraint
    from toppra.constraint.linear_constraint import canlinear_colloc_to_interpolate

    class SpeedTorqueConstraint(LinearConstraint):
        def __init__(self) -> None:
            super().__init__()
            self.set_discretization_type(DiscretizationType.Interpolation)
            self.identical = True

        def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
            p, ps, pss = path.eval(gridpoints), path.evald(gridpoints), path.evaldd(gridpoints)
            zero = np.zeros_like(p)
            c = dyn.gravity(p)
            a = dyn.rigid(p, zero, ps) - c
            b = dyn.rigid(p, ps, pss) - c
            limit = dyn.margin * dyn.stall - dyn.coulomb  # at rest, friction paid
            k = dyn.margin * dyn.stall / dyn.no_load + dyn.viscous  # per rad/s of speed
            root = np.sqrt(np.maximum(x0, X_FLOOR))[:, None]
            beta = k * np.abs(ps) / (2.0 * root)  # the tangent's slope in x, per joint
            # w = [tau + beta x + beta x0; -tau + beta x + beta x0] <= limit
            a_aug = np.hstack([a, -a])
            b_aug = np.hstack([b + beta, -b + beta])
            c_aug = np.hstack([c + beta * root**2, -c + beta * root**2])
            m = a_aug.shape[1]
            F = np.eye(m)
            g = np.tile(np.broadcast_to(limit, (a.shape[1],)), 2)  # per joint, both signs
            return canlinear_colloc_to_interpolate(a_aug, b_aug, c_aug, F, g, None, None,
                                                   gridpoints, identical=True)

    return SpeedTorqueConstraint()


def _solve(path, grid, constraints):
    import toppra.algorithm as algo

    instance = algo.TOPPRA(constraints, path, gridpoints=grid, solver_wrapper="seidel")
    try:
        instance.compute_parameterization(0.0, 0.0)
    except Exception:  # toppra raises bare exceptions from its solvers
        return None
    data = instance.problem_data
    if data.return_code != algo.ParameterizationReturnCode.Ok or data.sd_vec is None:
        return None
    sd = np.asarray(data.sd_vec)
    if not np.all(np.isfinite(sd)) or np.any(sd[1:] + sd[:-1] <= 0):
        return None
    return np.asarray(data.gridpoints), sd


def peak_load(traj: Trajectory, dyn, dt: float = CHECK_DT) -> float:
    """The largest |needed torque| / available torque over the trajectory sampled at ``dt``."""
    t = np.append(np.arange(0.0, traj.duration, dt), traj.duration)
    s = traj.sample(t)
    return float(np.max(dyn.load_ratio(s.position, s.velocity, s.acceleration)))


def toppra_torque_retime(vias, dyn, limits: JointLimits | None = None) -> Trajectory:
    """Time-optimal rest-to-rest trajectory through ``vias`` [rad] (k, 4) under the
    speed-torque limit of ``dyn`` (an :class:`~bob_opt.physics.dynamics.ArmDynamics`) and
    the servos' velocity limit."""
    from bob_opt._lazy import import_toppra

    ta = import_toppra()
    import toppra.constraint as constraint

    t_start = time.perf_counter()
    limits = limits or JointLimits.from_model(dyn.model)
    v = check_vias(vias)
    if v.shape[1] != 4:
        raise InputError("vias", f"expected 4 joints per via, got {v.shape[1]}")
    s_all, distinct = path_parameter(v)
    if distinct.size < 2:
        raise InputError("vias", "all vias are the same configuration: nothing to time")
    s_via, q_via = s_all[distinct], v[distinct]
    path = ta.SplineInterpolator(s_via, q_via)
    spline = CubicSpline(s_via, q_via)
    grid = gridpoints_for(s_via)
    vmax = np.array([j.velocity_limit for j in dyn.model.joints])
    vlim = constraint.JointVelocityConstraint(np.stack([-vmax, vmax], axis=1))
    ps = path.evald(grid)
    x0 = np.min((FIRST_SPEED * dyn.no_load / np.maximum(np.abs(ps), 1e-9)) ** 2, axis=1)
    best = None
    for _ in range(PASSES):
        found = _solve(path, grid, [vlim, _constraint(dyn, x0)])
        if found is None:
            break
        gridpoints, sd = found
        pp, t_grid = _compose(spline, gridpoints, sd)
        if best is None or t_grid[-1] < best[1][-1]:
            best = (pp, t_grid, gridpoints)
        x0 = np.maximum(sd**2, X_FLOOR)
    if best is None:
        raise TimingError(f"TOPP-RA found no torque-feasible parametrisation for a {len(v)}-via "
                          f"path of {float(s_via[-1]):.3f} rad")
    pp, t_grid, gridpoints = best
    via_idx = np.searchsorted(gridpoints, s_all - 1e-12).clip(0, len(gridpoints) - 1)
    traj = Trajectory(pp, t_grid[via_idx], v.copy(), "toppra-torque",
                      {"gridpoints": int(len(gridpoints)), "path_length": float(s_via[-1])})
    scale = 1.0
    while (load := peak_load(traj, dyn)) > 1.0:
        scale *= SLOWDOWN
        if scale > 3.0:
            raise TimingError(f"a torque-limited timing stays {load:.2f}x over the servos' torque")
        traj = Trajectory(pp, t_grid[via_idx], v.copy(), "toppra-torque",
                          dict(traj.info)).time_scaled(scale, scale_factor=scale)
    traj.info["scale_factor"] = scale
    traj.info["peak_load"] = peak_load(traj, dyn)
    traj.info["compute_time"] = time.perf_counter() - t_start
    return traj
