"""Kinematic loops: reference generators producing q_r', q_r'' for the dynamic
loop (or, in the conventional kinematic controller, for the vendor directly)."""
import numpy as np
from pydrake.systems.framework import LeafSystem


class JointReference(LeafSystem):
    """Joint-space reference velocity, eq. (60):

        q_r'  = q_d' - alpha_bar (q - q_d)
        q_r'' = q_d'' - alpha_bar (q' - q_d')

    Stateless; the outputs are evaluated from the measured state when the
    outer loop samples them.

    .. pydrake_system::

        name: JointReference
        input_ports:
        - state
        output_ports:
        - q_r_dot
        - q_r_ddot
        - q_d
        - error

    ``error`` is q - q_d (the joint tracking error that the paper plots).
    """

    def __init__(self, *, n, alpha_bar, trajectory):
        super().__init__()
        if not (np.isfinite(alpha_bar) and alpha_bar > 0):
            raise ValueError(f"alpha_bar must be positive, got {alpha_bar!r}")
        if trajectory.size != n:
            raise ValueError(f"the desired trajectory has {trajectory.size} joints, the robot {n}")
        self.n = n
        self._alpha_bar = float(alpha_bar)
        self._trajectory = trajectory
        self._state = self.DeclareVectorInputPort("state", 2 * n)
        self.DeclareVectorOutputPort("q_r_dot", n, self._calc_q_r_dot)
        self.DeclareVectorOutputPort("q_r_ddot", n, self._calc_q_r_ddot)
        self.DeclareVectorOutputPort("q_d", n, self._calc_q_d)
        self.DeclareVectorOutputPort("error", n, self._calc_error)

    def _sample(self, context):
        qv = self._state.Eval(context)
        return qv[: self.n], qv[self.n:], self._trajectory(context.get_time())

    def _calc_q_r_dot(self, context, out):
        q, _, (q_d, q_d_dot, _) = self._sample(context)
        out.SetFromVector(q_d_dot - self._alpha_bar * (q - q_d))            # eq. (60)

    def _calc_q_r_ddot(self, context, out):
        _, v, (_, q_d_dot, q_d_ddot) = self._sample(context)
        out.SetFromVector(q_d_ddot - self._alpha_bar * (v - q_d_dot))       # d/dt of eq. (60)

    def _calc_q_d(self, context, out):
        out.SetFromVector(self._trajectory(context.get_time())[0])

    def _calc_error(self, context, out):
        q, _, (q_d, _, _) = self._sample(context)
        out.SetFromVector(q - q_d)
