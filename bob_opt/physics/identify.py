"""Identification of the arm's dynamic parameters from measured motion and torque.

The joint torques are linear in the links' inertial parameters and in the joints'
armature and friction: ``tau = Y(q, q̇, q̈) pi + tau_rest``. Per link body (``link1`` ..
``link4``, in the body's own frame, about its origin) ``pi`` holds the ten standard
parameters ``m, m c_x, m c_y, m c_z, I_xx, I_yy, I_zz, I_xy, I_xz, I_yz``; per joint it
holds the armature (rotor inertia through the gears) and the viscous and Coulomb
friction. ``tau_rest`` is what the parameters leave out and the model file fixes (the
fingers on their slides).

* :class:`Regressor` gives ``Y`` from MuJoCo's own inverse dynamics (``mj_inverse``, on
  the model :mod:`bob_opt.physics.mjcf` builds, the same as the emulated arm's and as
  :class:`bob_opt.physics.dynamics.ArmDynamics`): the torque is linear in ``pi``, so each
  column is a central difference in one parameter, exact to rounding. So the regressor
  cannot disagree with the dynamics the timing and the controllers use.
* :func:`base_parameters`: not every parameter moves the torque (joint 1 turns about the
  vertical: only its link's ``I_zz`` and armature matter, and only as their sum). QR with
  column pivoting of the stacked regressor picks the identifiable (base) parameters,
  each an independent parameter plus fixed multiples of the dependent ones.
* :func:`fit`: the least-squares base parameters, and a physically consistent full
  parameter set (every link's pseudo-inertia positive definite -- a mass > 0, a centre of
  mass inside its inertia ellipsoid, the triangle inequalities of its inertia -- with
  armature and friction >= 0) that fits as well, solved in CasADi (IPOPT). Each link's
  pseudo-inertia is written as ``U U^T`` with ``U`` upper triangular, so every
  candidate is physical; the parameters the data cannot see stay at the model file's.

Samples slower than :data:`MIN_SPEED` are left out of a fit: there static friction
(stiction) is not yet Coulomb's.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from bob_opt.model.arm_model import ArmModel
from bob_opt.physics.dynamics import inverse_rows

#: A link's ten inertial parameters, in its body frame about its origin.
INERTIAL = ("m", "mcx", "mcy", "mcz", "Ixx", "Iyy", "Izz", "Ixy", "Ixz", "Iyz")
#: A joint's own parameters.
JOINT = ("armature", "viscous", "coulomb")
LINKS = ("link1", "link2", "link3", "link4")
#: [rad/s] Samples with a joint slower than this are not fitted (stiction).
MIN_SPEED = 0.15


def _skew_inertia(I6) -> np.ndarray:
    ixx, iyy, izz, ixy, ixz, iyz = I6
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


def inertial_vector(mass: float, com, R, diag) -> np.ndarray:
    """The ten parameters of a body of ``mass`` [kg] with its centre at ``com`` (3,) and
    principal inertia ``diag`` (3,) [kg m^2] along the columns of ``R`` (3x3), all in
    the body's frame: the inertia about the body's origin, by the parallel-axis rule."""
    c = np.asarray(com, dtype=float)
    Ic = R @ np.diag(diag) @ R.T
    Io = Ic + mass * (c @ c * np.eye(3) - np.outer(c, c))
    return np.array([mass, *(mass * c), Io[0, 0], Io[1, 1], Io[2, 2], Io[0, 1], Io[0, 2], Io[1, 2]])


def centre_inertia(pi) -> tuple[float, np.ndarray, np.ndarray]:
    """(mass, centre (3,), inertia tensor about the centre (3, 3)) of the ten parameters
    ``pi``, by the parallel-axis rule."""
    m = float(pi[0])
    c = np.asarray(pi[1:4], dtype=float) / m
    Io = _skew_inertia(pi[4:10])
    return m, c, Io - m * (c @ c * np.eye(3) - np.outer(c, c))


def body_inertial(pi) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """(mass, centre (3,), principal inertia (3,), quaternion wxyz (4,)) of the ten
    parameters ``pi``: MuJoCo's description of the same body."""
    import mujoco

    m, c, Ic = centre_inertia(pi)
    diag, R = np.linalg.eigh(Ic)
    if np.linalg.det(R) < 0:
        R[:, 0] = -R[:, 0]
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(R).ravel())
    return m, c, diag, quat


def pseudo_inertia(pi) -> np.ndarray:
    """The 4x4 pseudo-inertia ``[[Sigma, h], [h^T, m]]`` of ten parameters, with
    ``Sigma = tr(I)/2 E - I``: positive definite exactly when the parameters are a
    physical body's (Wensing, Kim and Slotine, 2017)."""
    Io = _skew_inertia(pi[4:10])
    J = np.empty((4, 4))
    J[:3, :3] = 0.5 * np.trace(Io) * np.eye(3) - Io
    J[:3, 3] = J[3, :3] = pi[1:4]
    J[3, 3] = pi[0]
    return J


def from_pseudo_inertia(J) -> list:
    """The ten parameters of a pseudo-inertia (the inverse of :func:`pseudo_inertia`),
    as a list: of numbers for an array, of expressions for a CasADi matrix."""
    tr = J[0, 0] + J[1, 1] + J[2, 2]
    return [J[3, 3], J[0, 3], J[1, 3], J[2, 3], tr - J[0, 0], tr - J[1, 1], tr - J[2, 2],
            -J[0, 1], -J[0, 2], -J[1, 2]]


class Regressor:
    """``tau = Y pi + tau_rest`` for the arm with ``tool`` (its held parts fixed), and
    ``payload`` [kg] fixed at the tool tip (:func:`bob_opt.physics.mjcf.tip_payload`):
    known, so it is part of ``tau_rest``.

    Attributes:
        names: The parameters, ``"link2.mcx"`` or ``"joint3.viscous"``, in ``pi``'s order.
        nominal: ``pi`` of the arm model file.
    """

    def __init__(self, model: ArmModel, tool: str = "standard", payload: float = 0.0) -> None:
        import mujoco

        from bob_opt.physics import mjcf

        self._mj = mujoco
        self.model, self.tool, self.payload = model, tool, float(payload)
        xml = mjcf.build_mjcf(model, {"tool": tool, "obstacles": [], "objects": []},
                              payload=mjcf.tip_payload(self.payload))
        self.mj = mujoco.MjModel.from_xml_string(xml)
        self.mj.dof_damping[:] = 0.0
        self.mj.dof_frictionloss[:] = 0.0
        self.mj.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
        self.data = mujoco.MjData(self.mj)
        joints = [self.mj.joint(name) for name in mjcf.JOINTS]
        self._qadr = np.array([int(j.qposadr[0]) for j in joints])
        self._dadr = np.array([int(j.dofadr[0]) for j in joints])
        self.mj.dof_armature[self._dadr] = 0.0  # a parameter of its own
        self._bodies = [self.mj.body(name).id for name in LINKS]
        self.names = tuple(f"{link}.{p}" for link in LINKS for p in INERTIAL) + tuple(
            f"joint{j}.{p}" for j in range(1, 5) for p in JOINT)
        links = [self._body_vector(b) for b in self._bodies]
        joint = np.column_stack([model.joint_armature, model.joint_viscous, model.joint_coulomb])
        self.nominal = np.concatenate([np.concatenate(links), joint.ravel()])
        self.n_inertial = len(LINKS) * len(INERTIAL)

    def _body_vector(self, b: int) -> np.ndarray:
        R = np.zeros(9)
        self._mj.mju_quat2Mat(R, self.mj.body_iquat[b])
        return inertial_vector(self.mj.body_mass[b], self.mj.body_ipos[b], R.reshape(3, 3),
                               self.mj.body_inertia[b])

    def _set(self, pi_links) -> None:
        for k, b in enumerate(self._bodies):
            m, c, diag, quat = body_inertial(pi_links[10 * k: 10 * k + 10])
            self.mj.body_mass[b], self.mj.body_ipos[b] = m, c
            self.mj.body_inertia[b], self.mj.body_iquat[b] = diag, quat

    def _rigid(self, q, qd, qdd) -> np.ndarray:
        return inverse_rows(self.mj, self.data, self._qadr, self._dadr, q, qd, qdd)

    def torque(self, pi, q, qd, qdd) -> np.ndarray:
        """The joint torques [N m] (n, 4) of parameters ``pi`` (a physical link set)."""
        q, qd, qdd = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (q, qd, qdd))
        pi = np.asarray(pi, dtype=float)
        self._set(pi[: self.n_inertial])
        try:
            rigid = self._rigid(q, qd, qdd)
        finally:
            self._set(self.nominal[: self.n_inertial])
        arm, visc, coul = (pi[self.n_inertial + i::3] for i in range(3))
        return rigid + arm * qdd + visc * qd + coul * np.sign(qd)

    def matrix(self, q, qd, qdd) -> tuple[np.ndarray, np.ndarray]:
        """``(Y, tau_rest)``: Y (n, 4, P) and tau_rest (n, 4), at the samples (n, 4)."""
        q, qd, qdd = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (q, qd, qdd))
        n, P = len(q), len(self.names)
        Y = np.zeros((n, 4, P))
        base = self.nominal[: self.n_inertial]
        try:
            # exact by linearity for any step: central steps small enough that each
            # stepped body stays a physical one (1 % of its mass, 1 mm of its centre,
            # 1 % of its smallest principal inertia)
            for k in range(self.n_inertial):
                body = base[10 * (k // 10): 10 * (k // 10) + 10]
                step = (0.01 * body[0] if k % 10 == 0 else 1e-3 * body[0] if k % 10 < 4
                        else 0.01 * float(body_inertial(body)[2].min()))
                plus, minus = base.copy(), base.copy()
                plus[k] += step
                minus[k] -= step
                self._set(plus)
                up = self._rigid(q, qd, qdd)
                self._set(minus)
                Y[:, :, k] = (up - self._rigid(q, qd, qdd)) / (2 * step)
        finally:
            self._set(base)
        rest = self._rigid(q, qd, qdd) - Y[:, :, : self.n_inertial] @ base
        for j in range(4):
            col = self.n_inertial + 3 * j
            Y[:, j, col] = qdd[:, j]
            Y[:, j, col + 1] = qd[:, j]
            Y[:, j, col + 2] = np.sign(qd[:, j])
        return Y, rest


@dataclass(frozen=True)
class BaseParameters:
    """The identifiable combinations of the parameters: ``beta = pi[independent] + K
    pi[dependent]``, and the torque is ``Y[:, independent] beta`` (+ tau_rest)."""

    names: tuple[str, ...]
    independent: np.ndarray  # indices into pi
    dependent: np.ndarray
    K: np.ndarray  # (n_base, n_dependent)

    def of(self, pi) -> np.ndarray:
        """The base parameters of a full parameter vector."""
        pi = np.asarray(pi, dtype=float)
        return pi[self.independent] + self.K @ pi[self.dependent]

    def describe(self, names) -> list[str]:
        """Each base parameter as a sum, e.g. ``link1.Izz + joint1.armature``."""
        out = []
        for i, k in enumerate(self.independent):
            terms = [names[k]] + [f"{c:+.4g} {names[d]}" for c, d in zip(self.K[i], self.dependent)
                                  if abs(c) > 1e-9]
            out.append(" ".join(terms))
        return out


def base_parameters(Y, names, tol: float = 1e-8) -> BaseParameters:
    """The base parameters of the stacked regressor ``Y`` (rows, P): QR with column
    pivoting; a column whose remaining part is below ``tol`` of the largest is
    dependent."""
    from scipy.linalg import qr

    A = np.asarray(Y, dtype=float).reshape(-1, np.shape(Y)[-1])
    norm = np.linalg.norm(A, axis=0)
    live = np.flatnonzero(norm > tol * np.median(norm[norm > 0]))  # the rest move nothing
    zero = np.setdiff1d(np.arange(A.shape[1]), live)
    scale = norm[live]
    _, R, perm = qr(A[:, live] / scale, mode="economic", pivoting=True)
    d = np.abs(np.diag(R))
    rank = int(np.sum(d > tol * d[0]))
    indep, dep = live[perm[:rank]], live[perm[rank:]]
    # A[:, dep] = A[:, indep] K, in unscaled columns
    K_scaled = np.linalg.solve(R[:rank, :rank], R[:rank, rank:])
    K = K_scaled * norm[dep][None, :] / norm[indep][:, None]
    K = np.where(np.abs(K) > tol, K, 0.0)
    order = np.argsort(indep)
    dependent = np.concatenate([dep, zero]).astype(int)
    K = np.hstack([K[order], np.zeros((rank, len(zero)))])
    return BaseParameters(tuple(names[k] for k in indep[order]), indep[order], dependent, K)


@dataclass(frozen=True)
class Identified:
    """A fit's result.

    Attributes:
        pi: Physically consistent full parameters (in :attr:`Regressor.names` order).
        base: Its base parameters; ``base_ls`` the unconstrained least-squares ones.
        base_std: The standard deviation of each least-squares base parameter, from the
            residual's variance: a parameter whose ``base_std`` is a large share of its
            value is barely seen by the data (more excitation, or less noise, needed).
        rms: Per joint, the RMS torque residual of ``pi`` on the fitted samples [N m].
        condition: Condition number of the base regressor (columns scaled).
        samples: How many samples were fitted.
        torque_scale: Per joint, the factor on the measured torque (on its servo's
            torque constant) the fit found, their mean 1 unless a run held a known
            payload (:func:`fit`); all 1 when the fit kept the measured torques as they
            are.
    """

    names: tuple[str, ...]
    pi: np.ndarray
    basis: BaseParameters
    base: np.ndarray
    base_ls: np.ndarray
    base_std: np.ndarray
    rms: np.ndarray
    condition: float
    samples: int
    torque_scale: np.ndarray

    def well_identified(self, share: float = 0.02) -> np.ndarray:
        """A mask of the base parameters whose standard deviation is below ``share`` of
        their value."""
        return self.base_std < share * np.abs(self.base_ls)


def moving(qd, min_speed: float = MIN_SPEED) -> np.ndarray:
    """A (n, 4) mask of the (sample, joint) rows a fit uses: the joint at least
    ``min_speed`` fast, out of stiction."""
    return np.abs(np.asarray(qd, dtype=float)) >= min_speed


#: A basis (4, 3) of the per-joint torque-scale changes that keep their mean: the scales
#: are ``1 + SCALE_BASIS @ u`` (orthonormal columns, each summing to zero).
SCALE_BASIS = np.linalg.qr(np.eye(4) - 0.25)[0][:, :3]


#: The prior's weight in :func:`fit`. The residual of a good fit is about 5e-5 of the mean
#: squared torque, and a plant's parameters are tens of scale units from the model
#: file's (a centre of mass 5 mm off is 5 units), so at 1e-6 the prior outweighed the
#: data and pulled well-seen parameters towards the file (on 20 perturbed plants 379 of
#: 412 well-determined base parameters came within 10 %, and one plant's friction missed
#: 20 %); from 1e-7 down to 1e-9 the fit gives the same 387-388 and all 20 frictions,
#: and below that IPOPT needs more iterations on the directions the data do not see.
PRIOR_WEIGHT = 1e-8


def _rows(regressor: Regressor, q, qd, qdd, tau, usable=None
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The fitted rows of one run: ``(A, measured, b, joint)``, the regressor's rows, the
    measured torque, what the parameters must explain (the measured torque less
    ``tau_rest``) and each row's joint, for the (sample, joint) pairs :func:`fit` keeps."""
    Y, rest = regressor.matrix(q, qd, qdd)
    keep = moving(qd) if usable is None else moving(qd) & np.asarray(usable, dtype=bool)
    keep = keep.ravel()
    measured = np.asarray(tau, dtype=float).ravel()[keep]
    return (Y.reshape(-1, Y.shape[-1])[keep], measured, measured - rest.ravel()[keep],
            np.tile(np.arange(4), len(q))[keep])


def fit(regressor: Regressor, q, qd, qdd, tau, usable=None,
        prior_weight: float = PRIOR_WEIGHT, torque_scales: bool = True,
        loaded: tuple[Regressor, tuple] | None = None) -> Identified:
    """Identify the parameters from samples (n, 4) of motion and of the joints' torque.

    Rows (sample, joint) where that joint is slower than :data:`MIN_SPEED` are left out,
    and those ``usable`` (n, 4) marks False.
    The consistent fit minimises the mean squared residual plus ``prior_weight`` times
    the mean squared torque times the squared, scaled distance to the model file's
    parameters (which decides only the directions the data do not; see
    :data:`PRIOR_WEIGHT`).

    With ``torque_scales`` each joint's measured torque (its current times the model's
    torque constant) is taken as ``s_j`` times too small or large, ``s_j`` found with the
    parameters: servos' torque constants differ (±10 % is assumed for the emulated arm),
    and a joint's error would otherwise land in the parameters. The links' parameters
    that several joints' torques share tell the scales' ratios apart; their common
    factor only scales every parameter alike, which current alone cannot see, so it is
    fixed by their mean, 1 (the model's torque constant right on average).

    ``loaded``: a second run's regressor and samples ``(q, qd, qdd, tau[, usable])``,
    made holding a payload of known mass (the regressor's ``payload``). Its torque is
    known in newton metres, not in current, so it fixes the common factor too: the four
    scales are found whole from both runs together, and the parameters then from the
    first run alone, its torque so scaled. (Fitted from both runs, the parameters came
    out worse: on 20 emulated plants link 4's inertia about the wrist axis was off by
    tens of per cent, for a cause not found; ``bob bench identify``.)
    """
    empty = _rows(regressor, q, qd, qdd, tau, usable)
    if loaded is None:
        return _fit(regressor, [empty], SCALE_BASIS if torque_scales else None, prior_weight)
    if loaded[0].model != regressor.model or loaded[0].tool != regressor.tool:
        raise ValueError("the loaded run's regressor is of another arm model or tool")
    whole = _fit(regressor, [empty, _rows(loaded[0], *loaded[1])], np.eye(4), prior_weight)
    A, measured, b, rows = empty
    scaled = measured * whole.torque_scale[rows]
    found = _fit(regressor, [(A, scaled, b + scaled - measured, rows)], None, prior_weight)
    return dataclasses.replace(found, torque_scale=whole.torque_scale)


def _fit(regressor: Regressor, runs: list, directions: np.ndarray | None,
         prior_weight: float) -> Identified:
    """:func:`fit` on the rows of ``runs`` (:func:`_rows`), with the torque scales
    ``1 + directions @ u`` (None: measured torques taken as they are)."""
    import casadi as ca

    A, measured, b, rows = (np.concatenate(parts) for parts in zip(*runs))
    if len(b) < A.shape[1]:
        raise ValueError(f"{len(b)} usable torque samples for {A.shape[1]} parameters")
    # s_j measured = A pi + rest, s = 1 + E u:  A pi - S u = b, S = D E with D the
    # measured torque in its joint's column; E = SCALE_BASIS keeps the scales' mean at 1
    if directions is None:
        directions = np.zeros((4, 0))
    n_u = directions.shape[1]
    S = measured[:, None] * directions[rows]
    names = regressor.names
    basis = base_parameters(A, names)
    Ab = np.hstack([A[:, basis.independent], -S])
    x_ls = np.linalg.lstsq(Ab, b, rcond=None)[0]
    dof = max(len(b) - Ab.shape[1], 1)
    sigma2 = float(np.sum((Ab @ x_ls - b) ** 2)) / dof
    n_base = len(basis.independent)
    base_ls = x_ls[:n_base]
    base_std = np.sqrt(sigma2 * np.diag(np.linalg.pinv(Ab.T @ Ab)))[:n_base]
    cols = Ab / np.linalg.norm(Ab, axis=0)
    condition = float(np.linalg.cond(cols))
    # the physically consistent fit, on the normal equations (small and exact)
    nominal = regressor.nominal
    scale = np.maximum(np.abs(nominal), 1e-6)
    scale[: regressor.n_inertial] = np.maximum(scale[: regressor.n_inertial],
                                               1e-3 * np.repeat(nominal[0: regressor.n_inertial: 10], 10))
    B = np.hstack([A, -S])
    G, g = B.T @ B / len(b), B.T @ b / len(b)
    us = []
    pis = []
    x0: list[float] = []
    lbx: list[float] = []
    for k in range(len(LINKS)):
        U = ca.SX.sym(f"U{k}", 10)
        M = ca.SX.zeros(4, 4)
        idx = 0
        for r in range(4):
            for c in range(r, 4):
                M[r, c] = U[idx]
                idx += 1
        pis.append(ca.vertcat(*from_pseudo_inertia(M @ M.T)))
        us.append(U)
        J0 = pseudo_inertia(nominal[10 * k: 10 * k + 10])
        # J = M M^T with M upper triangular: the Cholesky factor of the reversed matrix
        P = np.eye(4)[::-1]
        L = np.linalg.cholesky(P @ J0 @ P)
        M0 = P @ L @ P
        x0 += [M0[r, c] for r in range(4) for c in range(r, 4)]
        # a diagonal kept off zero keeps the body strictly physical (no flat or
        # massless links where the data cannot see them)
        lbx += [0.1 * M0[r, c] if r == c else -np.inf for r in range(4) for c in range(r, 4)]
    joint = ca.SX.sym("joint", 12)
    u = ca.SX.sym("u", n_u)
    x = ca.vertcat(*us, joint, u)
    pi = ca.vertcat(*pis, joint)
    z = ca.vertcat(pi, u)
    err = ca.DM(G) @ z
    cost = ca.dot(z, err) - 2 * ca.dot(ca.DM(g), z) + float(b @ b / len(b))
    # the prior: the model file's parameters, and scales of 1 (±10 % a unit)
    dev = ca.vertcat((pi - ca.DM(nominal)) / ca.DM(scale), u / 0.1)
    cost = cost + prior_weight * float(b @ b / len(b)) * ca.dot(dev, dev)
    x0 += list(nominal[regressor.n_inertial:]) + [0.0] * n_u
    lbx += [0.0] * 12 + [-np.inf] * n_u
    solver = ca.nlpsol("identify", "ipopt", {"x": x, "f": cost},
                       {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                        "ipopt.max_iter": 500, "ipopt.tol": 1e-12})
    sol = solver(x0=x0, lbx=lbx)
    f = ca.Function("pi", [x], [pi, u])
    pi_hat, u_hat = (np.array(v).ravel() for v in f(sol["x"]))
    residual = A @ pi_hat - S @ u_hat - b
    rms = np.array([np.sqrt(np.mean(residual[rows == j] ** 2)) if np.any(rows == j) else np.nan
                    for j in range(4)])
    torque_scale = 1.0 + directions[:, :n_u] @ u_hat
    return Identified(names, pi_hat, basis, basis.of(pi_hat), base_ls, base_std, rms, condition,
                      len(b), torque_scale)
