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
  body. The accelerations of the bodies A(q, v, v') = J_W(q) v' + A_bias(q, v)
  are affine in v', so two passes give
      [alpha; a] = (A(q, q' + zeta, 4 zeta') - A(q, q' - zeta, 0)) / 4
                 = J_W zeta' + (A_bias(q, q' + zeta) - A_bias(q, q' - zeta)) / 4,
  rotated into the body frame; gravity enters as an upward acceleration -g.
  The quadratic term is polarized alike:
  (w+ w+^T - w- w-^T) / 4 = (w_v w_z^T + w_z w_v^T) / 2 with w_v = J_B,w q'
  and w_z = J_B,w zeta (w+- = w_v +- w_z); G's w-rows are built on symmetrized
  unit matrices, so vec(w_v w_z^T) is fed as is.
* The kinematics (poses, Jacobians J_W, body accelerations) come from one
  recursive pass over the plant's joint tree, from the root outwards:
  X_WB = X_WP X_PF X_FM(q) X_MB for each joint (F on the parent P, M on the
  child B, poses read from the plant), and the relative-motion formulas
      w_B = w_P + s,  alpha_B = alpha_P + s' + w_P x s,
      a_B = a_P + alpha_P x r + w_P x (w_P x r) + 2 w_P x v_rel + a_rel,
  with r = p_B - p_P, s = h q'_k the joint's angular velocity about its
  world axis h (revolute; v_rel = s x (p_B - p_M),
  a_rel = s' x (p_B - p_M) + s x v_rel) or v_rel = h q'_k, a_rel = h q''_k
  (prismatic); weld joints are fixed poses. Revolute, prismatic and weld
  joints are supported (any other joint type is refused; see
  ``backend="drake"`` below). The pass and the
  assembly are one function compiled with numba, so that a regressor
  evaluation (at every outer tick) costs a few microseconds instead of a
  few dozen Python calls into Drake; the oracle tests check it against the
  plant's own mass matrix, bias term, gravity, damping and inverse dynamics.
* Columns for the reflected rotor inertia (zeta'_j on joint j) and viscous
  damping (zeta_j) are appended, then optionally Coulomb columns sgn(zeta_j).
* A second implementation, ``backend="drake"``, computes the same inertial
  columns through Drake alone, for any joint type Drake has (q and v of
  equal size): inverse dynamics is linear in the bodies' parameters, so on
  an AutoDiffXd copy of the plant whose body inertias are the parameters
  themselves (derivative e_k on parameter k; any valid values, here m = 1,
  c = 0, I = 1) the gradients of
      (ID(q, q' + zeta, 4 zeta') - ID(q, q' - zeta, 0)) / 4 - g_D(q)
  are the columns (ID without applied forces: no gravity, no damping, and
  the rotor inertia a constant; g_D Drake's gravity generalized force). It
  is the reference the compiled kernel is tested against and a fallback
  (about 1 ms an evaluation instead of a few microseconds); the layout of
  the columns (_Columns), the parameters and the base reduction are shared.
* The base (identifiable) set is found numerically once, from the regressor at
  random states: columns that are zero or linear combinations of earlier
  columns are dropped and their parameters folded into the kept ones
  (a_base = a_kept + beta a_dropped with Y_dropped = Y_kept beta). The
  normalized columns are scanned once (massive bodies' columns first) with
  incremental Gram-Schmidt: a column is kept iff its residual off the span of
  the columns kept so far is not negligible, i.e. iff it increases the rank.
"""
import contextlib
import threading

import numba
import numpy as np
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient
from pydrake.multibody.tree import BodyIndex, MultibodyForces_, SpatialInertia_, UnitInertia_
from threadpoolctl import threadpool_limits

from ..validation import checked_flag
from . import kernel_cache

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
    """Where each entry of a subset ``columns`` (sorted) of full()'s columns
    comes from: its index in src = [vec of the (bodies, n, 10) array of the
    J_B^T Y_B, zeta', zeta, (sgn zeta,) 0] (the kernel's output vector)."""

    def __init__(self, reg, columns):
        n, nb = reg.n, 10 * len(reg._bodies)
        columns = np.asarray(columns, dtype=int)
        inertial, extra = columns[columns < nb], columns[columns >= nb] - nb
        n_inertial_src = n * nb
        zero = n_inertial_src + (3 if reg._coulomb else 2) * n
        self.source = np.full((n, len(columns)), zero, dtype=np.int64)
        self.source[:, :len(inertial)] = (10 * n * (inertial // 10) + 10 * np.arange(n)[:, None]
                                          + inertial % 10)
        # Extra column: entry ``extra`` of [zeta', zeta, sgn zeta] on row extra % n.
        self.source[extra % n, len(inertial) + np.arange(len(extra))] = n_inertial_src + extra


_WELD, _REVOLUTE, _PRISMATIC = 0, 1, 2


class _JointTree:
    """The plant's joint tree as arrays for the compiled kernel: bodies in
    the order of the regressor's columns, ``order`` a topological order
    (parents first), for each body its parent (-1: the world), its inboard
    joint's kind, velocity/position index, axis (in F), X_PF, X_FM (welds)
    and X_MB."""

    def __init__(self, plant, bodies):
        index = {int(b.index()): k for k, b in enumerate(bodies)}
        nb = len(bodies)
        self.parent = np.full(nb, -1, dtype=np.int64)
        self.kind = np.zeros(nb, dtype=np.int64)
        self.vel, self.pos = np.zeros(nb, dtype=np.int64), np.zeros(nb, dtype=np.int64)
        self.axis = np.zeros((nb, 3))
        self.R_PF, self.p_PF = np.tile(np.eye(3), (nb, 1, 1)), np.zeros((nb, 3))
        self.R_FM, self.p_FM = np.tile(np.eye(3), (nb, 1, 1)), np.zeros((nb, 3))
        self.R_MB, self.p_MB = np.tile(np.eye(3), (nb, 1, 1)), np.zeros((nb, 3))
        inboard = {}
        for joint_index in plant.GetJointIndices():
            joint = plant.get_joint(joint_index)
            child = int(joint.child_body().index())
            if child in index:
                inboard[index[child]] = joint
        for k, body in enumerate(bodies):
            joint = inboard.get(k)
            if joint is None:
                raise ValueError(f"body {body.name()!r} is not the child of any joint (a joint "
                                 f"modelled from the tip towards the world?); DynamicRegressor "
                                 f"needs every joint's parent body on the world side")
            kind = joint.type_name()
            if kind == "revolute":
                self.kind[k], self.axis[k] = _REVOLUTE, joint.revolute_axis()
            elif kind == "prismatic":
                self.kind[k], self.axis[k] = _PRISMATIC, joint.translation_axis()
            elif kind == "weld":
                X_FM = joint.X_FM()
                self.R_FM[k], self.p_FM[k] = X_FM.rotation().matrix(), X_FM.translation()
            else:
                raise ValueError(f"DynamicRegressor supports revolute, prismatic and weld joints; "
                                 f"joint {joint.name()!r} is {kind!r} (backend='drake' takes any "
                                 f"joint type)")
            if joint.num_velocities():
                self.vel[k], self.pos[k] = joint.velocity_start(), joint.position_start()
            parent = int(joint.parent_body().index())
            self.parent[k] = index.get(parent, -1)       # -1: the world
            X_PF = joint.frame_on_parent().GetFixedPoseInBodyFrame()
            X_MB = joint.frame_on_child().GetFixedPoseInBodyFrame().inverse()
            self.R_PF[k], self.p_PF[k] = X_PF.rotation().matrix(), X_PF.translation()
            self.R_MB[k], self.p_MB[k] = X_MB.rotation().matrix(), X_MB.translation()
        # Topological order: a body after its parent.
        depth = np.zeros(nb, dtype=int)
        for k in range(nb):
            b, d = k, 0
            while self.parent[b] >= 0:
                b, d = self.parent[b], d + 1
                if d > nb:
                    raise ValueError("the joint tree has a loop")
            depth[k] = d
        self.order = np.argsort(depth, kind="stable").astype(np.int64)

    def arrays(self):
        """The kernel's first three arguments: [order, parent, kind, vel, pos]
        (5 x nb), [R_PF, R_FM, R_MB] (3 x nb x 3 x 3), [axis, p_PF, p_FM, p_MB]
        (4 x nb x 3)."""
        return (np.array([self.order, self.parent, self.kind, self.vel, self.pos], dtype=np.int64),
                np.array([self.R_PF, self.R_FM, self.R_MB], dtype=float),
                np.array([self.axis, self.p_PF, self.p_FM, self.p_MB], dtype=float))


# The kernel works in place on preallocated arrays (small temporaries would
# cost a heap allocation each); numba's @ would also need SciPy's BLAS.
#
# Written for a short compile (a fresh checkout compiles it once, about
# 2.5 s, then numba's cache in dynmod_drake/__pycache__ is used; to measure,
# delete the *.nbi / *.nbc files there and time a run, or record numba's
# "numba:compile" events with numba.core.event): each helper is called with one
# type signature (C-contiguous arrays, no literal flags); no array-to-array
# slice assignment ``a[i:j] = b`` (numba compiles its shape-mismatch error
# message, a string formatter, for about 2 s), no array expressions (each
# compiles a ufunc loop), no np.zeros, and all scratch space from np.empty
# with 2- or 3-tuples; the world is an extra row (index -1 = nb) of the
# pose and velocity arrays, at rest at the origin, so that few branches treat
# a root body apart (those that would use its position: as before, a root
# body's position, e.g. nan for a slider at q = inf, does not enter Y_d).
# The kernel has one explicit signature
# (_KERNEL_SIGNATURE), compiled (or loaded from the cache) when the first
# DynamicRegressor is built and never again; its inputs q, v, zeta, zeta'
# are typed read-only so that read-only and writable arrays share it.
_helper = numba.njit(cache=True, no_cpython_wrapper=True, no_cfunc_wrapper=True)


@_helper
def _cross_into(a, b, out):
    """out = a x b (out may not alias a or b)."""
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@_helper
def _mv_into(A, x, y):
    """y = A x for a 3 x 3 matrix (y may not alias x)."""
    for i in range(3):
        y[i] = A[i, 0] * x[0] + A[i, 1] * x[1] + A[i, 2] * x[2]


@_helper
def _mtv_into(A, x, y):
    """y = A^T x for a 3 x 3 matrix (y may not alias x)."""
    for i in range(3):
        y[i] = A[0, i] * x[0] + A[1, i] * x[1] + A[2, i] * x[2]


@_helper
def _pose_into(R_A, p_A, R_B, p_B, R, p):
    """(R, p) = (R_A, p_A) (R_B, p_B): R = R_A R_B, p = p_A + R_A p_B
    (R, p may not alias the inputs)."""
    for i in range(3):
        p[i] = p_A[i] + R_A[i, 0] * p_B[0] + R_A[i, 1] * p_B[1] + R_A[i, 2] * p_B[2]
        for j in range(3):
            R[i, j] = R_A[i, 0] * R_B[0, j] + R_A[i, 1] * R_B[1, j] + R_A[i, 2] * R_B[2, j]


@_helper
def _joint_pose_into(kind, u, x, R_FM0, p_FM0, R, p):
    """X_FM of a joint at position x: rotation by x about the unit axis u
    (revolute, Rodrigues), translation x u (prismatic), or (R_FM0, p_FM0)."""
    if kind == _REVOLUTE:
        c, s = np.cos(x), np.sin(x)
        t = 1.0 - c
        R[0, 0], R[0, 1], R[0, 2] = c + t * u[0] * u[0], t * u[0] * u[1] - s * u[2], t * u[0] * u[2] + s * u[1]
        R[1, 0], R[1, 1], R[1, 2] = t * u[0] * u[1] + s * u[2], c + t * u[1] * u[1], t * u[1] * u[2] - s * u[0]
        R[2, 0], R[2, 1], R[2, 2] = t * u[0] * u[2] - s * u[1], t * u[1] * u[2] + s * u[0], c + t * u[2] * u[2]
        for i in range(3):
            p[i] = 0.0
    else:
        for i in range(3):
            for j in range(3):
                R[i, j] = R_FM0[i, j]
            p[i] = x * u[i] if kind == _PRISMATIC else p_FM0[i]


@_helper
def _accelerations(order, parent, kind, vel, p, p_M, h, v, zeta, sign, zeta_dot, scale, w, al, a):
    """(w, alpha, a) of every body origin in the world frame, written into
    w, al, a (row -1: the world, at rest), for joint velocities
    v + sign zeta and accelerations scale zeta_dot (relative-motion formulas,
    module docstring)."""
    tmp = np.empty((7, 3))
    r, t1, t2, s, sd, v_rel, a_rel = tmp[0], tmp[1], tmp[2], tmp[3], tmp[4], tmp[5], tmp[6]
    for i in range(3):
        w[-1, i], al[-1, i], a[-1, i] = 0.0, 0.0, 0.0
    for b in order:
        P = parent[b]
        if P >= 0:                                     # (a root's position is not used)
            for i in range(3):
                r[i] = p[b, i] - p[P, i]
            _cross_into(al[P], r, t1)                  # alpha_P x r
            _cross_into(w[P], r, t2)
            _cross_into(w[P], t2, r)                   # w_P x (w_P x r)
            for i in range(3):
                a[b, i] = a[P, i] + t1[i] + r[i]
        else:
            for i in range(3):
                a[b, i] = 0.0
        k = vel[b]
        qd, qdd = 0.0, 0.0                             # a weld, or no acceleration term
        if kind[b] != _WELD:
            qd = v[k] + sign * zeta[k]
            if scale != 0.0:
                qdd = scale * zeta_dot[k]
        for i in range(3):
            s[i], sd[i] = h[b, i] * qd, h[b, i] * qdd
        if kind[b] == _REVOLUTE:
            for i in range(3):
                r[i] = p[b, i] - p_M[b, i]
            _cross_into(s, r, v_rel)                   # s x (p_B - p_M)
            _cross_into(sd, r, a_rel)
            _cross_into(s, v_rel, t1)
            _cross_into(w[P], s, t2)
            for i in range(3):
                a_rel[i] += t1[i]
                w[b, i] = w[P, i] + s[i]
                al[b, i] = al[P, i] + sd[i] + t2[i]
        else:                                          # prismatic (weld: zeros)
            for i in range(3):
                v_rel[i], a_rel[i] = s[i], sd[i]
                w[b, i], al[b, i] = w[P, i], al[P, i]
        _cross_into(w[P], v_rel, t1)
        for i in range(3):
            a[b, i] += a_rel[i] + 2.0 * t1[i]


@numba.njit(cache=True)
def regressor_kernel(tree_ints, tree_rotations, tree_vectors, g_W, G, source, coulomb,
                     q, v, zeta, zeta_dot):
    """The regressor's columns ``source`` at (q, v, zeta, zeta_dot): the
    kinematic pass, the body blocks J_B^T Y_B and the extra columns (the
    joint tree: _JointTree.arrays()). Compiled code calls it with
    ``DynamicRegressor.kernel_arguments()`` followed by q, v, zeta, zeta_dot
    (C-contiguous float arrays of n entries each)."""
    order, parent, kind, vel, pos = tree_ints[0], tree_ints[1], tree_ints[2], tree_ints[3], tree_ints[4]
    R_PF, R_FM0, R_MB = tree_rotations[0], tree_rotations[1], tree_rotations[2]
    axis, p_PF, p_FM0, p_MB = tree_vectors[0], tree_vectors[1], tree_vectors[2], tree_vectors[3]
    nb, n = parent.shape[0], v.shape[0]
    R, p = np.empty((nb + 1, 3, 3)), np.empty((nb + 1, 3))    # row -1: the world
    p_M, h = np.empty((nb, 3)), np.empty((nb, 3))
    J = np.empty((nb, n, 6))                       # J_W^T: [w; v] of the body origin, world frame
    mats, vecs = np.empty((3, 3, 3)), np.empty((3, 3))
    R_WF, R_WM, X = mats[0], mats[1], mats[2]
    p_WF, t1, r = vecs[0], vecs[1], vecs[2]
    for i in range(3):
        p[-1, i] = 0.0
        for j in range(3):
            R[-1, i, j] = 1.0 if i == j else 0.0
    for b in order:
        P = parent[b]
        _pose_into(R[P], p[P], R_PF[b], p_PF[b], R_WF, p_WF)            # X_WF = X_WP X_PF
        _joint_pose_into(kind[b], axis[b], q[pos[b]], R_FM0[b], p_FM0[b], X, t1)
        _pose_into(R_WF, p_WF, X, t1, R_WM, p_M[b])                      # X_WM = X_WF X_FM
        _pose_into(R_WM, p_M[b], R_MB[b], p_MB[b], R[b], p[b])           # X_WB = X_WM X_MB
        _mv_into(R_WF, axis[b], h[b])                                    # (axis = 0 for a weld)
        if P >= 0:                                     # (a root's position is not used)
            for i in range(3):
                r[i] = p[b, i] - p[P, i]
            for j in range(n):
                _cross_into(J[P, j, :3], r, t1)
                for i in range(3):
                    J[b, j, i] = J[P, j, i]
                    J[b, j, 3 + i] = J[P, j, 3 + i] + t1[i]
        else:
            for j in range(n):
                for c in range(6):
                    J[b, j, c] = 0.0
        k = vel[b]
        if kind[b] == _REVOLUTE:
            for i in range(3):
                r[i] = p[b, i] - p_M[b, i]
            _cross_into(h[b], r, t1)
            for i in range(3):
                J[b, k, i], J[b, k, 3 + i] = h[b, i], t1[i]
        elif kind[b] == _PRISMATIC:
            for i in range(3):
                J[b, k, 3 + i] = h[b, i]
    # Polarization: (A(q' + zeta, 4 zeta') - A(q' - zeta, 0)) / 4 = [alpha; a] in W.
    acc = np.empty((6, nb + 1, 3))
    _accelerations(order, parent, kind, vel, p, p_M, h, v, zeta, 1.0, zeta_dot, 4.0,
                   acc[0], acc[1], acc[2])
    _accelerations(order, parent, kind, vel, p, p_M, h, v, zeta, -1.0, zeta_dot, 0.0,
                   acc[3], acc[4], acc[5])
    al_p, a_p, al_m, a_m = acc[1], acc[2], acc[4], acc[5]
    m = 10 * n * nb
    src = np.empty((1, m + 3 * n + 1))[0]
    phi = np.empty((1, 15))[0]
    J_B = np.empty((n, 6))                                     # J_B^T, body frame
    Y_B = np.empty((1, G.shape[1]))[0]                         # vec of the 6 x 10 Y_B
    w_v, w_z = vecs[0], vecs[2]
    for b in range(nb):
        for i in range(3):
            t1[i] = 0.25 * (al_p[b, i] - al_m[b, i])
        _mtv_into(R[b], t1, phi[0:3])
        for i in range(3):
            t1[i] = 0.25 * (a_p[b, i] - a_m[b, i]) - g_W[i]   # gravity as an upward acceleration
        _mtv_into(R[b], t1, phi[3:6])
        for j in range(n):
            _mtv_into(R[b], J[b, j, :3], J_B[j, :3])
            _mtv_into(R[b], J[b, j, 3:], J_B[j, 3:])
        for i in range(3):
            w_v[i], w_z[i] = 0.0, 0.0
            for j in range(n):
                w_v[i] += J_B[j, i] * v[j]
                w_z[i] += J_B[j, i] * zeta[j]
        for i in range(3):
            for j in range(3):
                phi[6 + 3 * i + j] = w_v[i] * w_z[j]
        # Body-frame wrench [n; f] = reshape(phi^T G) as one flat loop over G's
        # row, then J_B^T Y_B (measured faster than 6 x 10 loops of constant length).
        for e in range(Y_B.shape[0]):
            Y_B[e] = 0.0
        for f in range(G.shape[0]):
            if phi[f] != 0.0:
                for e in range(Y_B.shape[0]):
                    Y_B[e] += phi[f] * G[f, e]
        for j in range(n):
            for c in range(10):
                x = 0.0
                for rr in range(J_B.shape[1]):
                    x += J_B[j, rr] * Y_B[10 * rr + c]
                src[10 * n * b + 10 * j + c] = x
    for i in range(n):
        src[m + i] = zeta_dot[i]
        src[m + n + i] = zeta[i]
        z = zeta[i]                                            # np.sign (nan stays nan)
        src[m + 2 * n + i] = (1.0 if z > 0.0 else (-1.0 if z < 0.0 else z)) if coulomb else 0.0
    src[m + 3 * n] = 0.0
    out = np.empty((source.shape[0], source.shape[1]))
    for i in range(source.shape[0]):
        for c in range(source.shape[1]):
            out[i, c] = src[source[i, c]]
    return out


_INPUT = numba.types.Array(numba.float64, 1, "C", readonly=True)
_KERNEL_SIGNATURE = numba.float64[:, ::1](
    numba.int64[:, ::1], numba.float64[:, :, :, ::1], numba.float64[:, :, ::1],   # the tree
    numba.float64[::1], numba.float64[:, ::1], numba.int64[:, ::1], numba.boolean,  # g_W, G, source
    _INPUT, _INPUT, _INPUT, _INPUT)                           # q, v, zeta, zeta_dot


#: what a helper process runs to compile the kernel into the cache (kernel_cache.in_a_helper)
_COMPILE_ELSEWHERE = ("from dynmod_drake.control.regressors import regressor_kernel, _KERNEL_SIGNATURE; "
                      "regressor_kernel.compile(_KERNEL_SIGNATURE)")


def _compile_kernel():
    """Compile (or load from numba's cache) the kernel for its one signature,
    and forbid any other (a call with other types raises TypeError). With a
    cache that does not hold it, a helper process compiles it while this
    one compiles the laws of the tick, which comes next; this one then
    loads it (kernel_cache)."""
    if not regressor_kernel.signatures:
        with kernel_cache.compiling():
            if not kernel_cache.cached("regressors", "regressor_kernel"):
                from .laws import compile_tick_laws
                helper = kernel_cache.in_a_helper(_COMPILE_ELSEWHERE)
                try:
                    compile_tick_laws()
                    kernel_cache.wait_for(helper)
                finally:
                    kernel_cache.end(helper)
            regressor_kernel.compile(_KERNEL_SIGNATURE)
        regressor_kernel.disable_compile()


class _DrakeSource:
    """The kernel's output vector src (see _Columns) computed through Drake
    alone (module docstring, ``backend="drake"``): an AutoDiffXd copy of
    the plant (the regressor keeps that copy, not the plant) whose body
    inertias carry the derivatives of the 10 parameters of each body."""

    def __init__(self, plant, num_bodies, coulomb):
        self._plant = ad = plant.ToAutoDiffXd()
        self._context = ad.CreateDefaultContext()
        self._forces = MultibodyForces_[AutoDiffXd](ad)       # none: no gravity, no damping
        self._nb, self._coulomb = num_bodies, coulomb
        N = 10 * num_bodies
        for k in range(num_bodies):
            def param(value, i):
                d = np.zeros(N)
                d[10 * k + i] = 1.0
                return AutoDiffXd(value, d)
            m = param(1.0, 0)
            mc = [param(0.0, 1 + i) for i in range(3)]
            # [Ixx, Ixy, Ixz, Iyy, Iyz, Izz] about Bo (_BODY_PARAM_NAMES) at the unit inertia
            Ixx, Ixy, Ixz, Iyy, Iyz, Izz = (param(1.0 if i in (0, 3, 5) else 0.0, 4 + i)
                                            for i in range(6))
            # Drake's parametrization (m, c, G = I / m); its I = m G and m c are the parameters.
            G = UnitInertia_[AutoDiffXd](Ixx / m, Iyy / m, Izz / m, Ixy / m, Ixz / m, Iyz / m)
            M = SpatialInertia_[AutoDiffXd](m, np.array([x / m for x in mc]), G,
                                            skip_validity_check=True)
            ad.get_body(BodyIndex(1 + k)).SetSpatialInertiaInBodyFrame(self._context, M)

    def __call__(self, q, v, zeta, zeta_dot):
        ad, ctx, n = self._plant, self._context, v.shape[0]
        ad.SetPositions(ctx, q)
        ad.SetVelocities(ctx, v + zeta)
        plus = ExtractGradient(ad.CalcInverseDynamics(ctx, 4.0 * zeta_dot, self._forces))
        ad.SetVelocities(ctx, v - zeta)
        minus = ExtractGradient(ad.CalcInverseDynamics(ctx, np.zeros(n), self._forces))
        gravity = ExtractGradient(ad.CalcGravityGeneralizedForces(ctx))   # = -g(q) a
        Y = 0.25 * (plus - minus) - gravity                   # n x 10 nb, body-major columns
        extra = [zeta_dot, zeta] + ([np.sign(zeta)] if self._coulomb else [])
        return np.concatenate([Y.reshape(n, self._nb, 10).transpose(1, 0, 2).ravel(), *extra, [0.0]])


_SERIAL_BLAS = threading.RLock()


@contextlib.contextmanager
def serial_blas():
    """A context of one BLAS thread, for the numbers of a model that enter a run's
    configuration (its base parameters, the sized gains): a multithreaded BLAS sums
    in an order that depends on its thread count, so that a process of two threads
    and a Dask worker of one (``engine``) gave base parameters that differed in
    their last bits, and so runs of other identities (docs/reliability.md, section 2).
    The limit is the process's: a lock keeps two threads from undoing each other's."""
    with _SERIAL_BLAS, threadpool_limits(limits=1, user_api="blas"):
        yield


class DynamicRegressor:
    """Dynamic regressor Y_d(q, q', zeta, zeta') of a fixed-base MultibodyPlant.

    Parameters
    ----------
    plant : MultibodyPlant (double), finalized, fixed base, q and v of equal size,
        revolute, prismatic and weld joints (read once; the regressor does
        not keep it); any joint type with ``backend="drake"``.
    backend : "compiled" (default) or "drake"
        "compiled": the numba kernel (a few microseconds an evaluation).
        "drake": the same columns through Drake's AutoDiffXd inverse dynamics
        (module docstring; about a millisecond), the reference the kernel is
        tested against and a fallback for joints the kernel does not know.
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
                 n_samples=40, seed=0, backend="compiled"):
        if plant.num_positions() != plant.num_velocities():
            raise ValueError("DynamicRegressor needs a fixed-base plant with q and v of equal size")
        if backend not in ("compiled", "drake"):
            raise ValueError(f"backend must be 'compiled' or 'drake', got {backend!r}")
        self.backend = backend
        coulomb, base = checked_flag("coulomb", coulomb), checked_flag("base", base)
        context = plant.CreateDefaultContext()
        self.n = n = plant.num_velocities()
        self._g_W = np.asarray(plant.gravity_field().gravity_vector(), dtype=float)
        self._bodies = [plant.get_body(BodyIndex(i)) for i in range(1, plant.num_bodies())]
        self._coulomb = bool(coulomb)
        if backend == "compiled":
            self._tree, self._drake = _JointTree(plant, self._bodies).arrays(), None
            _compile_kernel()
        else:
            self._tree, self._drake = None, _DrakeSource(plant, len(self._bodies), self._coulomb)

        # The model's own parameters, in the column order of full().
        names, values = [], []
        for b in self._bodies:
            M = b.CalcSpatialInertiaInBodyFrame(context)
            m = M.get_mass()
            mc = m * np.asarray(M.get_com())
            I = M.CalcRotationalInertia().CopyToFullMatrix3()
            values += [m, *mc, I[0, 0], I[0, 1], I[0, 2], I[1, 1], I[1, 2], I[2, 2]]
            names += [f"{b.name()}.{p}" for p in _BODY_PARAM_NAMES]
        rotor = np.zeros(n)
        for index in plant.GetJointActuatorIndices():
            act = plant.get_joint_actuator(index)
            j = act.joint().velocity_start()
            rotor[j] += act.calc_reflected_inertia(context)
        damping = np.zeros(n)
        self._dof_names = [f"v{i}" for i in range(n)]
        for index in plant.GetJointIndices():
            joint = plant.get_joint(index)
            k, nv = joint.velocity_start(), joint.num_velocities()
            if nv:
                damping[k:k + nv] = joint.GetDampingVector(context)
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
            with serial_blas():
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
        # (C-contiguous float arrays: the kernel's one signature)
        q, v = np.ascontiguousarray(q, dtype=float), np.ascontiguousarray(v, dtype=float)
        zeta, zeta_dot = np.ascontiguousarray(zeta, dtype=float), np.ascontiguousarray(zeta_dot, dtype=float)
        if not q.shape == v.shape == zeta.shape == zeta_dot.shape == (self.n,):
            raise ValueError(f"q, v, zeta, zeta_dot must have {self.n} entries each, got shapes "
                             f"{q.shape}, {v.shape}, {zeta.shape}, {zeta_dot.shape}")
        if self._drake is not None:
            return self._drake(q, v, zeta, zeta_dot)[cols.source]
        return regressor_kernel(*self._tree, self._g_W, self._G, cols.source, self._coulomb,
                                q, v, zeta, zeta_dot)

    def kernel_arguments(self):
        """The arguments of :func:`regressor_kernel` before (q, v, zeta,
        zeta_dot) that give this regressor (base parameters), for compiled
        code that evaluates Y_d itself; None with ``backend="drake"``."""
        if self._drake is not None:
            return None
        return (*self._tree, self._g_W, self._G, self._base_cols.source, self._coulomb)

    def full(self, q, v, zeta, zeta_dot):
        """Regressor over the full (non-reduced) parameter list, n x num_full."""
        return self._evaluate(self._full_cols, q, v, zeta, zeta_dot)

    def __call__(self, q, v, zeta, zeta_dot):
        """Y_d(q, q', zeta, zeta') over the base parameters, n x num_params (eq. (5))."""
        return self._evaluate(self._base_cols, q, v, zeta, zeta_dot)


kernel_cache.check(regressor_kernel)      # numba's cache holds the kernels of these sources (kernel_cache)
