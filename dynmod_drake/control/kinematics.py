"""Kinematic models used by the outer loop: x = f(q) (eq. (1)), J(q) (eq. (2))
and the kinematic regressor J(q) psi = Y_k(q, psi) a_k (Property 1, eq. (4)).

Two cases:

* ``Arm3Kinematics``: the 3-DOF arm with tool of the paper (Sec. V-A), with
  uncertain link lengths a_k = [l2, l3, lE]. With the tool angle delta known,
  J(q) psi is linear in a_k (docs/arm3_model.md). The column height
  l1 enters x but not J; it is a known constant of the estimate x_hat.
* known kinematics (paper Sec. VI): ``models.PlantKinematics``, x and J of
  a frame of the model's plant, behind ``references.KnownKinematics``.
"""
import numpy as np


# Y_k's dphi = [psi_1, psi_1 + psi_2, psi_1 + psi_2] and psi_0 at psi = e_0, e_1, e_2 (rows).
_DPHI = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [0.0, 1.0, 1.0]])
_PSI0 = np.array([[1.0], [0.0], [0.0]])


class Arm3Kinematics:
    """Kinematics of the 3-DOF arm with tool, linear in a_k = [l2, l3, lE].

    Forward kinematics (docs/arm3_model.md):
    r = l2 cos q2 + l3 cos(q2+q3) + lE cos(q2+q3+delta),
    z = l1 + l2 sin q2 + l3 sin(q2+q3) + lE sin(q2+q3+delta),
    x = [-r sin q1, r cos q1, z].
    """

    num_params = 3
    names = ("l2", "l3", "lE")

    def __init__(self, *, delta=np.pi / 6, l1=1.8):
        self.delta = float(delta)
        self.l1 = float(l1)
        self.a_true = np.array([1.8, 1.8, 1.2])

    def _angles(self, q):
        q = np.asarray(q, float)
        if q.shape != (3,):
            raise ValueError(f"Arm3Kinematics expects q of size 3, got shape {q.shape}")
        q23 = q[1] + q[2]
        return q, np.array([q[1], q23, q23 + self.delta])

    def Y_k(self, q, psi):
        """Kinematic regressor, 3 x 3, with J(q) psi = Y_k(q, psi) a_k (eq. (4))."""
        q, phi = self._angles(q)
        psi = np.asarray(psi, float)
        s1, c1 = np.sin(q[0]), np.cos(q[0])
        sp, cp = np.sin(phi), np.cos(phi)
        dphi = np.array([psi[1], psi[1] + psi[2], psi[1] + psi[2]])
        # d r / dt column-wise: -sin(phi) dphi ; d z / dt: cos(phi) dphi.
        dr, dz, r = -sp * dphi, cp * dphi, cp
        return np.vstack([-dr * s1 - r * c1 * psi[0], dr * c1 - r * s1 * psi[0], dz])

    def new_scratch(self):
        """Nothing: the arm's kinematics are closed-form."""
        return None

    def jacobian(self, q, a_k, scratch=None):
        """J(q; a_k), 3 x 3 (with a_k = a_k_hat this is J_hat): column j is
        Y_k(q, e_j) a_k, the three regressors built at once with the same
        operations as :meth:`Y_k` (so the same numbers, bit for bit)."""
        q, phi = self._angles(q)
        s1, c1 = np.sin(q[0]), np.cos(q[0])
        sp, cp = np.sin(phi), np.cos(phi)
        dr = -sp * _DPHI                                   # row j: Y_k's dr at psi = e_j
        Y = np.empty((3, 3, 3))                            # Y[j] = Y_k(q, e_j)
        Y[:, 0] = -dr * s1 - cp * c1 * _PSI0
        Y[:, 1] = dr * c1 - cp * s1 * _PSI0
        Y[:, 2] = cp * _DPHI
        return np.ascontiguousarray((Y @ np.asarray(a_k, float).reshape(3)).T)

    def position(self, q, a_k, scratch=None):
        """x(q; a_k) (with a_k = a_k_hat this is x_hat)."""
        q, phi = self._angles(q)
        a_k = np.asarray(a_k, float)
        r = np.cos(phi) @ a_k
        return np.array([-r * np.sin(q[0]), r * np.cos(q[0]), self.l1 + np.sin(phi) @ a_k])
