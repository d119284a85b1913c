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

  and the generalized force is sum_B J_B^T [n; f] (J_B the body Jacobian).
* The Christoffel C(q, q') zeta is the symmetric bilinear form of the bias
  term c(q, v) = C(q, v) v, obtained by polarization:
  C(q, q') zeta = (c(q, q' + zeta) - c(q, q' - zeta)) / 4. Drake supplies the
  kinematics (poses, Jacobians, bias spatial accelerations); the regressor is
  assembled in numpy.
* Columns for the reflected rotor inertia (zeta'_j on joint j) and viscous
  damping (zeta_j) are appended, then optionally Coulomb columns sgn(zeta_j).
* The base (identifiable) set is found numerically once, from the regressor at
  random states: columns that are zero or linear combinations of earlier
  columns are dropped and their parameters folded into the kept ones
  (a_base = a_kept + beta a_dropped with Y_dropped = Y_kept beta).
"""
import numpy as np
from pydrake.multibody.tree import BodyIndex, JacobianWrtVariable, JointActuatorIndex, JointIndex

_BODY_PARAM_NAMES = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz")


def _skew(v):
    """Stack of skew matrices [v]x for v of shape (N, 3)."""
    S = np.zeros(v.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -v[..., 2], v[..., 1]
    S[..., 1, 0], S[..., 1, 2] = v[..., 2], -v[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -v[..., 1], v[..., 0]
    return S


def _inertia_map(w):
    """L(w) with L(w) [Ixx, Ixy, Ixz, Iyy, Iyz, Izz] = I w, for w of shape (N, 3)."""
    L = np.zeros(w.shape[:-1] + (3, 6))
    wx, wy, wz = w[..., 0], w[..., 1], w[..., 2]
    L[..., 0, 0], L[..., 0, 1], L[..., 0, 2] = wx, wy, wz
    L[..., 1, 1], L[..., 1, 3], L[..., 1, 4] = wx, wy, wz
    L[..., 2, 2], L[..., 2, 4], L[..., 2, 5] = wx, wy, wz
    return L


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

        if base:
            self._find_base(n_samples, seed)
        else:
            self._base_idx = np.arange(self.num_full)
            self.names = list(names)
            self.a_true = self.a_true_full.copy()
            self.base_map = np.eye(self.num_full)

    # ------------------------------------------------------------------
    def _find_base(self, n_samples, seed):
        rng = np.random.default_rng(seed)
        n = self.n
        Ys = np.vstack([self.full(*(rng.uniform(-np.pi, np.pi, n) if k == 0 else rng.normal(size=n)
                                    for k in range(4))) for _ in range(n_samples)])
        norms = np.linalg.norm(Ys, axis=0)
        tol = 1e-9 * max(norms.max(), 1.0)
        kept = []
        rank = 0
        # Prefer the columns of bodies that carry mass, so that a massless
        # helper body welded to a link (a URDF hub, a tool frame) is folded
        # into the link and not the other way round.
        massive = [j for j in range(Ys.shape[1]) if not self._massless_column(j)]
        for j in massive + [j for j in range(Ys.shape[1]) if j not in massive]:
            if norms[j] <= tol:
                continue
            trial = Ys[:, kept + [j]] / norms[kept + [j]]
            r = np.linalg.matrix_rank(trial, tol=1e-8 * np.sqrt(trial.shape[0]))
            if r > rank:
                kept.append(j)
                rank = r
        kept.sort()
        dropped = [j for j in range(Ys.shape[1]) if j not in kept]
        beta = np.zeros((len(kept), len(dropped)))
        if dropped:
            beta = np.linalg.lstsq(Ys[:, kept], Ys[:, dropped], rcond=None)[0]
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
    def full(self, q, v, zeta, zeta_dot):
        """Regressor over the full (non-reduced) parameter list, n x num_full."""
        plant, ctx = self._plant, self._context
        q, v = np.asarray(q, float), np.asarray(v, float)
        zeta, zeta_dot = np.asarray(zeta, float), np.asarray(zeta_dot, float)
        plant.SetPositions(ctx, q)
        J = np.array([plant.CalcJacobianSpatialVelocity(
            ctx, JacobianWrtVariable.kV, b.body_frame(), np.zeros(3), self._world, self._world)
            for b in self._bodies])                                  # (N, 6, n), [w; v] in W
        R = np.array([plant.EvalBodyPoseInWorld(ctx, b).rotation().matrix() for b in self._bodies])
        zero = np.zeros(self.n)
        bias = []
        for vv in (v + zeta, v - zeta):                              # polarization of c(q, v)
            plant.SetVelocities(ctx, vv)
            A = plant.CalcSpatialAccelerationsFromVdot(ctx, zero)
            bias.append(np.array([np.r_[A[i].rotational(), A[i].translational()] for i in self._body_idx]))
        dbias = (bias[0] - bias[1]) / 4.0                            # (N, 6)
        acc_W = J @ zeta_dot + dbias
        acc_W[:, 3:] -= self._g_W                                    # gravity as an upward acceleration
        Rt = np.swapaxes(R, 1, 2)
        alpha = np.einsum("nij,nj->ni", Rt, acc_W[:, :3])
        a = np.einsum("nij,nj->ni", Rt, acc_W[:, 3:])
        w1 = np.einsum("nij,njk,k->ni", Rt, J[:, :3], v + zeta)
        w2 = np.einsum("nij,njk,k->ni", Rt, J[:, :3], v - zeta)
        S1, S2 = _skew(w1), _skew(w2)
        Qf = (S1 @ S1 - S2 @ S2) / 4.0                               # w x (w x .), polarized
        Qn = (S1 @ _inertia_map(w1) - S2 @ _inertia_map(w2)) / 4.0   # w x (I w), polarized
        Nb = len(self._bodies)
        Yb = np.zeros((Nb, 6, 10))                                   # body-frame wrench [n; f]
        Yb[:, 0:3, 1:4] = -_skew(a)
        Yb[:, 0:3, 4:10] = _inertia_map(alpha) + Qn
        Yb[:, 3:6, 0] = a
        Yb[:, 3:6, 1:4] = _skew(alpha) + Qf
        Yw = np.concatenate([R @ Yb[:, 0:3], R @ Yb[:, 3:6]], axis=1)  # wrench in W
        Y = np.einsum("nji,njk->ink", J, Yw).reshape(self.n, 10 * Nb)
        cols = [Y, np.diag(zeta_dot), np.diag(zeta)]
        if self._coulomb:
            cols.append(np.diag(np.sign(zeta)))
        return np.hstack(cols)

    def __call__(self, q, v, zeta, zeta_dot):
        """Y_d(q, q', zeta, zeta') over the base parameters, n x num_params (eq. (5))."""
        return self.full(q, v, zeta, zeta_dot)[:, self._base_idx]
