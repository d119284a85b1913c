"""The adaptive filter (eq. (7)) and the task-space observer (eq. (21)):
sampled blocks of the outer loop, each with its own state integrated by
forward Euler at the outer period."""
import warnings

import numpy as np
from pydrake.systems.framework import BasicVector

from ..validation import DivergedError, GainConditionWarning, diagonal, positive_scalar
from .gain_parameter import GainParameter
from .laws import filter_rate, normalized_gain, observer_rate
from .schedule import SampledBlock, as_schedule


class AdaptiveFilter(SampledBlock):
    """Adaptive passive filter, eq. (7): y' = -K1 y + K1 u with u = J_hat^T Delta x.

    .. pydrake_system::

        name: AdaptiveFilter
        input_ports:
        - filter_input
        - jitter_seed (jittered schedules)
        output_ports:
        - y
        - y_dot

    ``y_dot`` is the right-hand side at the current sample (it gives
    q_r'' = -K2 y' without any task-space velocity, Remark 3).
    Euler over each tick interval T of ``schedule`` (a TickSchedule, or a
    period) is stable for T K1 < 2 (checked at the nominal period, a warning
    otherwise). y starts at ``y0`` (default 0). K1 is a numeric parameter of
    the Context (:meth:`set_gains`).
    """

    def __init__(self, *, n, K1, schedule, y0=None):
        super().__init__(as_schedule(schedule))
        self.n = n
        self._gains = GainParameter(self, K1=self._checked_K1(K1, stacklevel=3))
        y0 = np.zeros(n) if y0 is None else np.asarray(y0, float)
        self._y = self.DeclareDiscreteState(BasicVector(y0))
        self._u = self.DeclareVectorInputPort("filter_input", n)
        self.DeclareStateOutputPort("y", self._y)
        # the rate at this sample, computed once for the port and the tick (Drake caches a port's value)
        self._y_dot = self.DeclareVectorOutputPort("y_dot", n, self._calc_y_dot)

    def _checked_K1(self, K1, stacklevel):
        K1 = diagonal("K1", K1, self.n)
        if np.any(self.period * K1 >= 2.0):
            warnings.warn(f"AdaptiveFilter: T K1 = {self.period * K1.max():.3g} >= 2, "
                          "the sampled filter is unstable", GainConditionWarning, stacklevel=stacklevel)
        return K1

    def gains(self, context):
        """{K1} in this block's ``context``."""
        return {"K1": np.array(self._gains.vector(context, "K1"))}

    def set_gains(self, context, *, K1):
        """K1 (scalar or one per joint) in this block's ``context``."""
        self._gains.set(context, K1=self._checked_K1(K1, stacklevel=3))

    def _rhs(self, context):
        y = context.get_discrete_state(self._y).value()
        return filter_rate(y, self._u.Eval(context), self._gains.vector(context, "K1"))     # eq. (7)

    def _calc_y_dot(self, context, out):
        out.SetFromVector(self._rhs(context))

    def _tick(self, context, discrete_state, T):
        y = context.get_discrete_state(self._y).value()
        new = y + T * self._y_dot.Eval(context)
        if not np.all(np.isfinite(new)):
            raise DivergedError(context.get_time(), "non-finite adaptive filter state")
        discrete_state.get_mutable_vector(self._y).SetFromVector(new)


class TaskSpaceObserver(SampledBlock):
    """Task-space observer, eq. (21):

        x_o' = J_hat q_r' - beta J_hat J_hat^T (x_o - x)

    .. pydrake_system::

        name: TaskSpaceObserver
        input_ports:
        - J_hat
        - q_r_dot
        - x
        - jitter_seed (jittered schedules)
        output_ports:
        - x_o
        - x_o_dot

    ``J_hat`` is the m x n estimate, flattened row-major. The joint velocity is
    not used (the point of eq. (21)). Under Euler sampling the correction is
    stable for T beta lambda_max(J_hat J_hat^T) < 2; the loop through eq. (22)
    adds gamma: ``sampled_data_check`` tests T (beta + gamma) lambda_max < 2.
    With ``normalized`` (the robust law) beta is replaced at every tick by
    :func:`normalized_gain` (T beta_eff lambda_max < 1, T the nominal period).
    Euler over each tick interval of ``schedule`` (a TickSchedule, or a
    period); x_o starts at the measured x (initialization event). beta is a
    numeric parameter of the Context (:meth:`set_gains`).
    """

    def __init__(self, *, m, n, beta, schedule, normalized=False):
        super().__init__(as_schedule(schedule))
        self.m, self.n = m, n
        self._gains = GainParameter(self, beta=positive_scalar("beta", beta))
        self._normalized = bool(normalized)
        self._x_o = self.DeclareDiscreteState(m)
        self._J = self.DeclareVectorInputPort("J_hat", m * n)
        self._q_r_dot = self.DeclareVectorInputPort("q_r_dot", n)
        self._x = self.DeclareVectorInputPort("x", m)
        self.DeclareStateOutputPort("x_o", self._x_o)
        # the rate at this sample, computed once for the port and the tick (Drake caches a port's value)
        self._x_o_dot = self.DeclareVectorOutputPort("x_o_dot", m, self._calc_x_o_dot)

    def _initialize(self, context, discrete_state):
        discrete_state.get_mutable_vector(self._x_o).SetFromVector(self._x.Eval(context))

    def gains(self, context):
        """{beta} in this block's ``context``."""
        return {"beta": self._gains.scalar(context, "beta")}

    def set_gains(self, context, *, beta):
        """beta in this block's ``context``."""
        self._gains.set(context, beta=positive_scalar("beta", beta))

    def _rhs(self, context):
        J = self._J.Eval(context).reshape(self.m, self.n)
        x_o = context.get_discrete_state(self._x_o).value()
        beta = self._gains.scalar(context, "beta")
        if self._normalized:
            beta = normalized_gain(beta, self.period, J)
        return observer_rate(J, self._q_r_dot.Eval(context), x_o, self._x.Eval(context), beta)   # eq. (21)

    def _calc_x_o_dot(self, context, out):
        out.SetFromVector(self._rhs(context))

    def _tick(self, context, discrete_state, T):
        x_o = context.get_discrete_state(self._x_o).value()
        new = x_o + T * self._x_o_dot.Eval(context)                          # eq. (21)
        if not np.all(np.isfinite(new)):
            raise DivergedError(context.get_time(), "non-finite observer state")
        discrete_state.get_mutable_vector(self._x_o).SetFromVector(new)


def sampled_data_check(*, period, beta, gamma, J_hat, warn=True, stacklevel=2):
    """The observer's sampled-data condition T (beta + gamma) lambda_max(J_hat J_hat^T) < 2
    (docs/sampled_data.md). Returns the index; warns (``warn``) when it is not met."""
    lam = float(np.linalg.eigvalsh(J_hat @ J_hat.T).max())
    index = period * (beta + gamma) * lam
    if index >= 2.0 and warn:
        warnings.warn(f"observer sampled-data condition violated: T (beta + gamma) "
                      f"lambda_max(J_hat J_hat^T) = {index:.3g} >= 2 (T = {period}, "
                      f"beta = {beta}, gamma = {gamma}, lambda_max = {lam:.3g})",
                      GainConditionWarning, stacklevel=stacklevel)
    return index


def filter_sampled_data_check(*, period, K1, K2, J_hat, warn=True, stacklevel=2):
    """The filter-based kinematic loop's sampled-data condition (Sec. III-A at
    an outer period T, docs/sampled_data.md). With the vendor settled
    within a tick (q' ~ q_r' = -K2 y), the loop y' = -K1 y + K1 J_hat^T Dx,
    Dx' = -J K2 y has the poles s^2 + K1 s + K1 K2 lambda = 0 for each
    eigenvalue lambda of J_hat J_hat^T (J_hat standing in for the unknown J);
    forward Euler maps them to 1 + T s. Returns max |1 + T s| (stable below
    1; for complex poles the condition is T K2 lambda < 1) and warns
    (``warn``) when it is not met."""
    K1, K2 = float(np.max(K1)), float(np.max(K2))
    lam = float(np.linalg.eigvalsh(J_hat @ J_hat.T).max())
    roots = np.roots([1.0, K1, K1 * K2 * lam])
    index = float(np.max(np.abs(1.0 + period * roots)))
    if index >= 1.0 and warn:
        warnings.warn(f"filter sampled-data condition violated: max |1 + T s| = {index:.3g} >= 1 "
                      f"(T = {period}, K1 = {K1}, K2 = {K2}, lambda_max(J_hat J_hat^T) = {lam:.3g}; "
                      f"for complex poles it needs T K2 lambda < 1)", GainConditionWarning, stacklevel=stacklevel)
    return index
