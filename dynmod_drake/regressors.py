"""Regressors derived from the model.

Dynamic regressor (Property 4, eq. (5)) of any fixed-base MultibodyPlant:

    Y_d(q, q', zeta, zeta') a_d = M(q) zeta' + C(q, q') zeta + B zeta + g(q)

with C the Christoffel form (so M' - 2C is skew-symmetric), M including the
reflected rotor inertia, B the joint viscous damping, and optional Coulomb
columns diag(sgn(zeta)) as used on the UR10 (paper Sec. VI).

How it is computed (no symbolic algebra, no hand-typed model):

* Inverse dynamics is linear in each body's ten inertial parameters
  p_B = [m, m c_x, m c_y, m c_z, Ixx, Ixy, Ixz, Iyy, Iyz, Izz] (first moment
  and rotational inertia about the body origin, in the body frame). For a body
  with angular velocity w, angular acceleration alpha and origin acceleration a
  (all in the body frame), the wrench about its origin is

      n = I alpha + w x (I w) + (m c) x a,    f = m a + alpha x (m c) + w x (w x (m c)),

  and the generalized force is sum_B J_B^T [n; f], with J_B the body Jacobian
  expressed in the body frame (spatial velocity [w; v] of the body origin in
  the world, in body coordinates), so that Jacobians and wrenches need no
  rotation.
* [n; f] is linear in the 15 features phi_B = [alpha, a, vec(w w^T)]
  (w x (w x mc) = (W - tr(W) 1) mc and w x (I w) = eps_ijk (I W)_kj with
  W = w w^T), so the 6 x 10 body block is Y_B = reshape(phi_B^T G) with one
  constant 15 x 60 matrix G, built once from the two equations above.
* The Christoffel C(q, q') zeta is the symmetric bilinear form of the bias
  term c(q, v) = C(q, v) v, obtained by polarization:
  C(q, q') zeta = (c(q, q' + zeta) - c(q, q' - zeta)) / 4, applied body by
  body. Drake's spatial accelerations of all bodies (in the world frame),
  A(q, v, v') = J_W(q) v' + A_bias(q, v), are affine in v', so two calls give
      [alpha; a] = (A(q, q' + zeta, 4 zeta') - A(q, q' - zeta, 0)) / 4
                 = J_W zeta' + (A_bias(q, q' + zeta) - A_bias(q, q' - zeta)) / 4,
  which is rotated into the body frame; gravity enters as an upward
  acceleration -g. The quadratic term is polarized alike:
  (w+ w+^T - w- w-^T) / 4 = (w_v w_z^T + w_z w_v^T) / 2 with w_v = J_B,w q'
  and w_z = J_B,w zeta (w+- = w_v +- w_z); G's w-rows are built on symmetrized
  unit matrices, so vec(w_v w_z^T) is fed as is. Drake supplies the kinematics
  (poses, Jacobians, spatial accelerations); the regressor is assembled in
  numpy.
* Columns for the reflected rotor inertia (zeta'_j on joint j) and viscous
  damping (zeta_j) are appended, then optionally Coulomb columns sgn(zeta_j).
* The base (identifiable) set is found numerically once, from the regressor at
  random states: columns that are zero or linear combinations of earlier
  columns are dropped and their parameters folded into the kept ones
  (a_base = a_kept + beta a_dropped with Y_dropped = Y_kept beta). The
  normalized columns are scanned once (massive bodies' columns first) with
  incremental Gram-Schmidt: a column is kept iff its residual off the span of
  the columns kept so far is not negligible, i.e. iff it increases the rank.
  The base regressor only evaluates the bodies that own a base column (a
  massless hub or tool frame welded to a link, or a body welded to the world,
  has none).
"""
import numpy as np
from pydrake.multibody.tree import BodyIndex, JacobianWrtVariable, JointActuatorIndex, JointIndex

_BODY_PARAM_NAMES = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz")

# Levi-Civita symbol eps_ijk, and the unit inertia matrices E_p with
# I = sum_p E_p [Ixx, Ixy, Ixz, Iyy, Iyz, Izz]_p.
_EPS = np.zeros((3, 3, 3))
_EPS[0, 1, 2] = _EPS[1, 2, 0] = _EPS[2, 0, 1] = 1.0
_EPS[0, 2, 1] = _EPS[2, 1, 0] = _EPS[1, 0, 2] = -1.0
_INERTIA_BASIS = []
for _i, _j in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)):
    _E = np.zeros((3, 3))
    _E[_i, _j] = _E[_j, _i] = 1.0
    _INERTIA_BASIS.append(_E)
del _i, _j, _E


def _skew(v):
    """Skew matrix [v]x of a 3-vector."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _body_wrench_map(alpha, a, W):
    """The 6 x 10 map p_B -> [n; f] of one body (module docstring), with W in
    place of w w^T; linear in (alpha, a, W)."""
    Y = np.zeros((6, 10))
    Y[0:3, 1:4] = -_skew(a)                                          # (m c) x a
    for p, E in enumerate(_INERTIA_BASIS):
        Y[0:3, 4 + p] = E @ alpha + np.einsum("ijk,kj->i", _EPS, E @ W)  # I alpha + w x (I w)
    Y[3:6, 0] = a                                                    # m a
    Y[3:6, 1:4] = _skew(alpha) + W - np.trace(W) * np.eye(3)         # alpha x mc + w x (w x mc)
    return Y


def _feature_map():
    """G (15 x 60) with Y_B = reshape(phi_B^T G, (6, 10)) for
    phi_B = [alpha, a, vec(P)], any P whose symmetric part is w w^T."""
    e, z, Z = np.eye(3), np.zeros(3), np.zeros((3, 3))
    rows = [_body_wrench_map(e[k], z, Z) for k in range(3)]
    rows += [_body_wrench_map(z, e[k], Z) for k in range(3)]
    rows += [_body_wrench_map(z, z, 0.5 * (np.outer(e[i], e[j]) + np.outer(e[j], e[i])))
             for i in range(3) for j in range(3)]
    return np.array([r.ravel() for r in rows])


class _Columns:
    """What evaluating a subset ``columns`` (sorted) of full()'s columns needs:
    the bodies owning one of them, and for every output entry its index in
    src = [vec of the (bodies, n, 10) array of the J_B^T Y_B, zeta', zeta,
    (sgn zeta,) 0]."""

    def __init__(self, reg, columns):
        n, nb = reg.n, 10 * len(reg._bodies)
        columns = np.asarray(columns, dtype=int)
        inertial, extra = columns[columns < nb], columns[columns >= nb] - nb
        owners = np.unique(inertial // 10)
        self.bodies = [reg._bodies[k] for k in owners]
        self.frames = [b.body_frame() for b in self.bodies]
        self.body_idx = [int(b.index()) for b in self.bodies]
        n_inertial_src = 10 * n * len(owners)
        zero = n_inertial_src + (3 if reg._coulomb else 2) * n
        self.source = np.full((n, len(columns)), zero)
        body = np.searchsorted(owners, inertial // 10)
        self.source[:, :len(inertial)] = 10 * n * body + 10 * np.arange(n)[:, None] + inertial % 10
        # Extra column: entry ``extra`` of [zeta', zeta, sgn zeta] on row extra % n.
        self.source[extra % n, len(inertial) + np.arange(len(extra))] = n_inertial_src + extra


class DynamicRegressor:
    """Dynamic regressor Y_d(q, q', zeta, zeta') of a fixed-base MultibodyPlant.

    Parameters
    ----------
    plant : MultibodyPlant (double), finalized, fixed base, q and v of equal size.
    coulomb : bool
        Append Coulomb columns diag(sgn(zeta)) (paper Sec. VI, f_c = D sgn(q')).
    coulomb_true : array_like, optional
        Coulomb levels D of the simulated robot, for ``a_true`` (default zeros).
    base : bool
        Reduce to the identifiable (base) parameter set (default True).
    n_samples, seed : sampling used to find the base set.

    Attributes
    ----------
    n : number of joints (velocities).
    names : list of str, one per entry of a_d. A base parameter that absorbed
        dependent columns is marked with a trailing ``*``.
    a_true : ndarray, the model's own a_d (for tests and Lyapunov checks only;
        an adaptive controller never reads it).
    num_full, full_names : size and names before the base reduction.
    """

    def __init__(self, plant, *, coulomb=False, coulomb_true=None, base=True,
                 n_samples=40, seed=0):
        if plant.num_positions() != plant.num_velocities():
            raise ValueError("DynamicRegressor needs a fixed-base plant with q and v of equal size")
        self._plant = plant
        self._context = plant.CreateDefaultContext()
        self.n = n = plant.num_velocities()
        self._world = plant.world_frame()
        self._zero1, self._zero3, self._zero_n = np.zeros(1), np.zeros(3), np.zeros(n)
        self._g_W = np.asarray(plant.gravity_field().gravity_vector(), dtype=float)
        self._bodies = [plant.get_body(BodyIndex(i)) for i in range(1, plant.num_bodies())]
        self._body_idx = [int(b.index()) for b in self._bodies]
        self._coulomb = bool(coulomb)

        # The model's own parameters, in the column order of full().
        names, values = [], []
        for b in self._bodies:
            M = b.CalcSpatialInertiaInBodyFrame(self._context)
            m = M.get_mass()
            mc = m * np.asarray(M.get_com())
            I = M.CalcRotationalInertia().CopyToFullMatrix3()
            values += [m, *mc, I[0, 0], I[0, 1], I[0, 2], I[1, 1], I[1, 2], I[2, 2]]
            names += [f"{b.name()}.{p}" for p in _BODY_PARAM_NAMES]
        rotor = np.zeros(n)
        for i in range(plant.num_actuators()):
            act = plant.get_joint_actuator(JointActuatorIndex(i))
            j = act.joint().velocity_start()
            rotor[j] += act.calc_reflected_inertia(self._context)
        damping = np.zeros(n)
        self._dof_names = [f"v{i}" for i in range(n)]
        for i in range(plant.num_joints()):
            joint = plant.get_joint(JointIndex(i))
            k, nv = joint.velocity_start(), joint.num_velocities()
            if nv:
                damping[k:k + nv] = joint.GetDampingVector(self._context)
                for r in range(nv):
                    self._dof_names[k + r] = joint.name() if nv == 1 else f"{joint.name()}[{r}]"
        names += [f"{d}.rotor_inertia" for d in self._dof_names]
        names += [f"{d}.damping" for d in self._dof_names]
        values += list(rotor) + list(damping)
        if coulomb:
            cou = np.zeros(n) if coulomb_true is None else np.asarray(coulomb_true, float)
            if cou.shape != (n,):
                raise ValueError(f"coulomb_true must have {n} entries, got shape {cou.shape}")
            names += [f"{d}.coulomb" for d in self._dof_names]
            values += list(cou)
        self.full_names = names
        self.a_true_full = np.array(values)
        self.num_full = len(names)
        self._G = _feature_map()
        self._full_cols = _Columns(self, np.arange(self.num_full))

        if base:
            self._find_base(n_samples, seed)
        else:
            self._base_idx = np.arange(self.num_full)
            self.names = list(names)
            self.a_true = self.a_true_full.copy()
            self.base_map = np.eye(self.num_full)
        self._base_cols = _Columns(self, self._base_idx)

    # ------------------------------------------------------------------
    def _find_base(self, n_samples, seed):
        rng = np.random.default_rng(seed)
        n = self.n
        Ys = np.vstack([self.full(*(rng.uniform(-np.pi, np.pi, n) if k == 0 else rng.normal(size=n)
                                    for k in range(4))) for _ in range(n_samples)])
        norms = np.linalg.norm(Ys, axis=0)
        tol = 1e-9 * max(norms.max(), 1.0)
        rank_tol = 1e-8 * np.sqrt(Ys.shape[0])
        # Prefer the columns of bodies that carry mass, so that a massless
        # helper body welded to a link (a URDF hub, a tool frame) is folded
        # into the link and not the other way round. A column is kept iff it
        # increases the rank: its residual off the span of the kept columns
        # (Gram-Schmidt of the normalized columns, re-orthogonalized once) is
        # above rank_tol.
        massless = [self._massless_column(j) for j in range(Ys.shape[1])]
        order = [j for j in range(Ys.shape[1]) if not massless[j]] + \
                [j for j in range(Ys.shape[1]) if massless[j]]
        Q = np.zeros((Ys.shape[1], Ys.shape[0]))  # rows: orthonormal basis of span(Y_kept)
        kept = []
        for j in order:
            if norms[j] <= tol:
                continue
            r = Ys[:, j] / norms[j]
            for _ in range(2):
                r -= Q[:len(kept)].T @ (Q[:len(kept)] @ r)
            res = np.linalg.norm(r)
            if res > rank_tol:
                Q[len(kept)] = r / res
                kept.append(j)
        Q = Q[:len(kept)]
        kept.sort()
        dropped = [j for j in range(Ys.shape[1]) if j not in kept]
        beta = np.zeros((len(kept), len(dropped)))
        if kept and dropped:
            # Least squares Y_kept beta = Y_dropped, projected on that basis
            # (a square invertible system; an SVD-based lstsq is much slower
            # with a multithreaded BLAS on a busy machine).
            beta = np.linalg.solve(Q @ Ys[:, kept], Q @ Ys[:, dropped])
            beta[np.abs(beta) < 1e-9] = 0.0
        # a_base = P a_full with P = [I beta] in (kept, dropped) column order.
        P = np.zeros((len(kept), self.num_full))
        P[np.arange(len(kept)), kept] = 1.0
        P[:, dropped] = beta
        self.base_map = P
        self._base_idx = np.array(kept)
        self.a_true = P @ self.a_true_full
        absorbed = np.any(beta != 0.0, axis=1) if dropped else np.zeros(len(kept), bool)
        self.names = [self.full_names[j] + ("*" if absorbed[k] else "") for k, j in enumerate(kept)]

    def _massless_column(self, j):
        body = j // 10
        return body < len(self._bodies) and self.a_true_full[10 * body] == 0.0

    @property
    def num_params(self):
        return len(self._base_idx)

    # ------------------------------------------------------------------
    def _evaluate(self, cols, q, v, zeta, zeta_dot):
        """The columns ``cols`` (a _Columns) of full(q, v, zeta, zeta_dot)."""
        plant, ctx = self._plant, self._context
        q, v = np.asarray(q, float), np.asarray(v, float)
        zeta, zeta_dot = np.asarray(zeta, float), np.asarray(zeta_dot, float)
        N = len(cols.bodies)
        JtY = np.zeros(0)
        if N:
            plant.SetPositions(ctx, q)
            J = np.array([plant.CalcJacobianSpatialVelocity(
                ctx, JacobianWrtVariable.kV, f, self._zero3, self._world, f)
                for f in cols.frames])                               # (N, 6, n), [w; v] in B
            R = np.array([plant.EvalBodyPoseInWorld(ctx, b).GetAsMatrix34()
                          for b in cols.bodies])[:, :, :3]           # R_WB
            # Polarization: (A(q' + zeta, 4 zeta') - A(q' - zeta, 0)) / 4 = [alpha; a] in W.
            plant.SetVelocities(ctx, v + zeta)
            A_plus = plant.CalcSpatialAccelerationsFromVdot(ctx, 4.0 * zeta_dot)
            plant.SetVelocities(ctx, v - zeta)
            A_minus = plant.CalcSpatialAccelerationsFromVdot(ctx, self._zero_n)
            A = np.array([A_plus[i].get_coeffs() for i in cols.body_idx]
                         + [A_minus[i].get_coeffs() for i in cols.body_idx])
            acc_W = (A[:N] - A[N:]).reshape(N, 2, 3)
            acc_W *= 0.25
            acc_W[:, 1] -= self._g_W                                 # gravity as an upward acceleration
            phi = np.empty((N, 15))                                  # [alpha, a, vec(w_v w_z^T)] in B
            np.matmul(acc_W, R, out=phi[:, :6].reshape(N, 2, 3))     # rows x R = (R^T x)^T
            np.multiply((J[:, :3] @ v)[:, :, None], (J[:, :3] @ zeta)[:, None, :],
                        out=phi[:, 6:].reshape(N, 3, 3))
            Yb = (phi @ self._G).reshape(N, 6, 10)                   # body-frame wrench [n; f]
            JtY = (np.swapaxes(J, 1, 2) @ Yb).reshape(-1)            # (N, n, 10), flattened
        extra = (zeta_dot, zeta, np.sign(zeta)) if self._coulomb else (zeta_dot, zeta)
        return np.concatenate((JtY, *extra, self._zero1))[cols.source]

    def full(self, q, v, zeta, zeta_dot):
        """Regressor over the full (non-reduced) parameter list, n x num_full."""
        return self._evaluate(self._full_cols, q, v, zeta, zeta_dot)

    def __call__(self, q, v, zeta, zeta_dot):
        """Y_d(q, q', zeta, zeta') over the base parameters, n x num_params (eq. (5))."""
        return self._evaluate(self._base_cols, q, v, zeta, zeta_dot)
