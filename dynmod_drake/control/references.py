"""Kinematic loops: reference generators producing q_r', q_r'' for the dynamic
loop (or, in the conventional kinematic controller, for the vendor directly)."""
import warnings

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from ..validation import DivergedError, checked_choice, diagonal, positive_scalar
from .config import TASK_FEEDBACK
from .gain_parameter import GainParameter
from .laws import joint_reference, kinematic_rate, normalized_gain
from .schedule import SampledBlock, as_schedule
from .trajectories import split_desired


JOINT_REFERENCE_OUTPUTS = ("q_r_dot", "q_r_ddot", "q_d", "error")


class JointReferencePorts:
    """The joint-space reference of eq. (60), declared on a host LeafSystem
    (the one implementation of eq. (60)):

        q_r'  = q_d' - alpha_bar (q - q_d)
        q_r'' = q_d'' - alpha_bar (q' - q_d')

    It declares on ``host`` the input port ``desired`` = [q_d; q_d'; q_d'']
    and one cache entry holding [q_r'; q_r''; q_d; q - q_d], computed once
    per new time, state or desired value from ``desired`` and the host's
    ``state`` port [q; q']. :class:`JointReference` is it alone; the sampled
    blocks of a joint-space controller (``DynamicLoop``, ``KinematicCommand``)
    carry it inside, so that the controller has one Python system fewer
    (every system of a Diagram costs time at each integrator step).
    """

    def __init__(self, host, *, n, alpha_bar, state):
        if not (np.isfinite(alpha_bar) and alpha_bar > 0):
            raise ValueError(f"alpha_bar must be positive, got {alpha_bar!r}")
        self.n = n
        self._alpha_bar = float(alpha_bar)
        self._state = state
        self.desired = host.DeclareVectorInputPort("desired", 3 * n)
        self._all = host.DeclareCacheEntry(
            "reference", ValueProducer(allocate=lambda: AbstractValue.Make(np.zeros(4 * n)), calc=self._calc),
            prerequisites_of_calc={state.ticket(), self.desired.ticket()})

    def declare_outputs(self, host, names=JOINT_REFERENCE_OUTPUTS):
        """Output ports ``names`` (of JOINT_REFERENCE_OUTPUTS) on ``host``."""
        n = self.n
        for i, name in enumerate(JOINT_REFERENCE_OUTPUTS):
            if name in names:
                sl = slice(i * n, (i + 1) * n)
                host.DeclareVectorOutputPort(name, n, lambda c, o, sl=sl: o.SetFromVector(self._all.Eval(c)[sl]),
                                             prerequisites_of_calc={self._all.ticket()})

    def q_r(self, context):
        """(q_r', q_r'') in the host's ``context``."""
        value = self._all.Eval(context)
        return value[:self.n], value[self.n:2 * self.n]

    def _calc(self, context, value):
        value.set_value(joint_reference(self._state.Eval(context), self.desired.Eval(context),
                                        self._alpha_bar))                               # eq. (60)


class JointReference(LeafSystem):
    """Joint-space reference velocity, eq. (60) (:class:`JointReferencePorts`
    as a system of its own, for a kinematic loop used alone).

    Stateless; the outputs are evaluated from the measured state when the
    outer loop samples them.

    .. pydrake_system::

        name: JointReference
        input_ports:
        - state
        - desired
        output_ports:
        - q_r_dot
        - q_r_ddot
        - q_d
        - error

    ``desired`` is [q_d; q_d'; q_d''] (a ``desired_source``, or a
    TrajectorySource with output_derivative_order=2). ``error`` is q - q_d
    (the joint tracking error that the paper plots).
    """

    def __init__(self, *, n, alpha_bar):
        super().__init__()
        self.n = n
        self._reference = JointReferencePorts(self, n=n, alpha_bar=alpha_bar,
                                              state=self.DeclareVectorInputPort("state", 2 * n))
        self._reference.declare_outputs(self)


# ---------------------------------------------------------------------------
# Task space (Sec. III): the kinematic parameter estimate and the reference
# generators fed by the filter (eq. 7) or the observer (eq. 21).
# ---------------------------------------------------------------------------
class KnownKinematics:
    """Known kinematics (paper Sec. VI) with the interface of Arm3Kinematics:
    the parameter vector is empty and J, x come from the plant itself."""

    num_params = 0
    names = ()
    a_true = np.zeros(0)

    def __init__(self, plant_kinematics):
        self._kin = plant_kinematics

    def new_scratch(self):
        return self._kin.new_scratch()

    def jacobian(self, q, a_k=None, scratch=None):
        return self._kin.jacobian(q, scratch)

    def position(self, q, a_k=None, scratch=None):
        return self._kin.position(q, scratch)


def jacobian_rate(kin, q, v, a_k, a_k_dot, h=1e-6, scratch=None):
    """d/dt J(q; a_k) = dJ/dq q' + J(q; a_k') (J is linear in a_k), the first
    term by a central difference along q' (the second term makes q_r''
    spike when a_k_hat moves fast: docs/sampled_data.md, section 7)."""
    scale = h / max(1.0, float(np.abs(v).max()))
    J_dot = (kin.jacobian(q + scale * v, a_k, scratch) - kin.jacobian(q - scale * v, a_k, scratch)) / (2 * scale)
    if kin.num_params:
        J_dot = J_dot + kin.jacobian(q, a_k_dot, scratch)
    return J_dot


class AdaptiveJacobian(SampledBlock):
    """Adaptation of the kinematic parameters with projection onto a box:

        a_k_hat' = Gamma_k Y_k^T(q, q') Delta x                  (eq. (14), filter)
        a_k_hat' = Gamma_k Y_k^T(q, q') (Delta x - Delta x_o)    (eq. (24), observer)

    with Delta x = x - x_d, Delta x_o = x_o - x. After each Euler step a_k_hat
    is clipped to [a_k_min, a_k_max] (Remark 2's projection; with a diagonal
    Gamma_k it is the projection in the Gamma_k^-1 metric, so it never
    increases the Lyapunov term of a_k). Euler over each tick interval of
    ``schedule`` (a TickSchedule, or a period). Gamma_k is a numeric
    parameter of the Context (:meth:`set_gains`).

    .. pydrake_system::

        name: AdaptiveJacobian
        input_ports:
        - state
        - x
        - x_d
        - x_o (optional)
        - jitter_seed (jittered schedules)
        output_ports:
        - a_k_hat
        - a_k_hat_dot
    """

    def __init__(self, *, kinematics, n, schedule, Gamma_k, a_k0, a_k_min=None, a_k_max=None):
        super().__init__(as_schedule(schedule))
        p = kinematics.num_params
        self._kin, self.n = kinematics, n
        self._gains = GainParameter(self, Gamma_k=diagonal("Gamma_k", Gamma_k, p))
        a_k0 = np.asarray(a_k0, float)
        if a_k0.shape != (p,):
            raise ValueError(f"a_k0 must have {p} entries, got {a_k0.tolist()}")
        self._lo = np.full(p, -np.inf) if a_k_min is None else np.asarray(a_k_min, float)
        self._hi = np.full(p, np.inf) if a_k_max is None else np.asarray(a_k_max, float)
        if self._lo.shape != (p,) or self._hi.shape != (p,) or np.any(self._lo > self._hi):
            raise ValueError(f"the a_k box must be two vectors of {p} entries with min <= max")
        self._a = self.DeclareDiscreteState(BasicVector(np.clip(a_k0, self._lo, self._hi)))
        self._state = self.DeclareVectorInputPort("state", 2 * n)
        self._x = self.DeclareVectorInputPort("x", 3)
        self._x_d = self.DeclareVectorInputPort("x_d", 3)
        self._x_o = self.DeclareVectorInputPort("x_o", 3)
        self.DeclareStateOutputPort("a_k_hat", self._a)
        # the rate at this sample, computed once for the port and the tick (Drake caches a port's value)
        self._a_dot = self.DeclareVectorOutputPort("a_k_hat_dot", p, self._calc_rate)

    def _rate(self, context):
        qv = self._state.Eval(context)
        x = self._x.Eval(context)
        e = x - self._x_d.Eval(context)                                      # Delta x
        if self._x_o.HasValue(context):
            e = e - (self._x_o.Eval(context) - x)                            # Delta x - Delta x_o
        return kinematic_rate(self._gains.vector(context, "Gamma_k"), self._kin.Y_k(qv[: self.n], qv[self.n:]),
                              e)                                                    # eqs. (14)/(24)

    def gains(self, context):
        """{Gamma_k} (its diagonal) in this block's ``context``."""
        return {"Gamma_k": np.array(self._gains.vector(context, "Gamma_k"))}

    def set_gains(self, context, *, Gamma_k):
        """Gamma_k (scalar or its diagonal) in this block's ``context``."""
        self._gains.set(context, Gamma_k=diagonal("Gamma_k", Gamma_k, self._kin.num_params))

    def _calc_rate(self, context, out):
        out.SetFromVector(self._rate(context))

    def _tick(self, context, discrete_state, T):
        a = context.get_discrete_state(self._a).value()
        new = np.clip(a + T * self._a_dot.Eval(context), self._lo, self._hi)
        if not np.all(np.isfinite(new)):
            raise DivergedError(context.get_time(), "non-finite kinematic estimate")
        discrete_state.get_mutable_vector(self._a).SetFromVector(new)


class _TaskReference(LeafSystem):
    """Common part of the task-space reference generators: J_hat from the
    measured q and a_k_hat, x_d from the ``desired`` input [x_d; x_d'; x_d'']
    (9 entries), the task error x - x_d."""

    def __init__(self, *, kinematics, n):
        super().__init__()
        self._kin, self.n = kinematics, n
        p = kinematics.num_params
        self._state = self.DeclareVectorInputPort("state", 2 * n)
        self._x = self.DeclareVectorInputPort("x", 3)
        self._a_k = self.DeclareVectorInputPort("a_k_hat", p)
        self._a_k_dot = self.DeclareVectorInputPort("a_k_hat_dot", p)
        self._desired = self.DeclareVectorInputPort("desired", 9)
        self._time = self._deps(self._desired)
        # the kinematic model's scratch (a plant context for known kinematics), one per Context
        self._scratch = self.DeclareCacheEntry(
            "kinematics_scratch", ValueProducer(allocate=lambda: AbstractValue.Make(kinematics.new_scratch()),
                                                calc=lambda context, value: None),
            prerequisites_of_calc={self.nothing_ticket()})
        # J_hat(q; a_k_hat), computed once per measurement for every port that reads it
        self._J_cache = self.DeclareCacheEntry(
            "J_hat", ValueProducer(allocate=lambda: AbstractValue.Make(np.zeros((3, n))),
                                   calc=lambda context, value: value.set_value(self._calc_J(context))),
            prerequisites_of_calc=self._deps(self._state, self._a_k))
        self.DeclareVectorOutputPort("x_d", 3, lambda c, o: o.SetFromVector(self._desired.Eval(c)[:3]),
                                     prerequisites_of_calc=self._time)
        self.DeclareVectorOutputPort("error", 3, self._calc_error,
                                     prerequisites_of_calc=self._deps(self._x) | self._time)
        self.DeclareVectorOutputPort("J_hat", 3 * n, lambda c, o: o.SetFromVector(self._J(c).ravel()),
                                     prerequisites_of_calc=self._deps(self._state, self._a_k))

    def _deps(self, *ports):
        return {self.input_port_ticket(p.get_index()) for p in ports}

    def _q_v(self, context):
        qv = self._state.Eval(context)
        if not np.isfinite(qv).all():
            raise DivergedError(context.get_time(), "non-finite joint measurement")
        return qv[: self.n], qv[self.n:]

    def _a(self, context, port):
        return port.Eval(context) if self._kin.num_params else None

    def _trajectory(self, context):
        """(x_d, x_d', x_d'') from the desired input."""
        return split_desired(self._desired.Eval(context), 3)

    def _J(self, context):
        return self._J_cache.Eval(context)

    def _calc_J(self, context):
        q, _ = self._q_v(context)
        return self._kin.jacobian(q, self._a(context, self._a_k), self._scratch.Eval(context))

    def _J_dot(self, context):
        q, v = self._q_v(context)
        return jacobian_rate(self._kin, q, v, self._a(context, self._a_k), self._a(context, self._a_k_dot),
                             scratch=self._scratch.Eval(context))

    def _calc_error(self, context, out):
        x = self._x.Eval(context)
        if not np.all(np.isfinite(x)):
            raise DivergedError(context.get_time(), "non-finite task-space measurement")
        out.SetFromVector(x - self._desired.Eval(context)[:3])


class FilterReference(_TaskReference):
    """Filter-based task-space regulation, Sec. III-A:

        filter_input = J_hat^T Delta x           (input of eq. (7))
        q_r'  = -K2 y                            (eq. (8))
        q_r'' = -K2 y'                           (Remark 3: no task-space velocity)
        tau_extra = -alpha J_hat^T Delta x       (the extra term of eqs. (11), (15))

    K2 and alpha are a numeric parameter of the Context (:meth:`set_gains`).

    .. pydrake_system::

        name: FilterReference
        input_ports:
        - state
        - x
        - a_k_hat
        - a_k_hat_dot
        - desired
        - y
        - y_dot
        output_ports:
        - x_d
        - error
        - J_hat
        - filter_input
        - q_r_dot
        - q_r_ddot
        - tau_extra
    """

    def __init__(self, *, kinematics, n, K2, alpha, normalize_period=None):
        super().__init__(kinematics=kinematics, n=n)
        self._gains = GainParameter(self, K2=diagonal("K2", K2, n), alpha=positive_scalar("alpha", alpha))
        self._normalize_period = normalize_period
        self._y = self.DeclareVectorInputPort("y", n)
        self._y_dot = self.DeclareVectorInputPort("y_dot", n)
        # J_hat^T Delta x (for filter_input and tau_extra) and K2 (normalized once per J_hat with the
        # robust law, for q_r' and q_r''): each computed once per sample
        self._JT_dx_cache = self.DeclareCacheEntry(
            "JT_dx", ValueProducer(allocate=lambda: AbstractValue.Make(np.zeros(n)),
                                   calc=lambda context, value: value.set_value(self._JT_dx(context))),
            prerequisites_of_calc={self._J_cache.ticket()} | self._deps(self._x) | self._time)
        self._K2_cache = self.DeclareCacheEntry(
            "K2", ValueProducer(allocate=lambda: AbstractValue.Make(np.zeros(n)),
                                calc=lambda context, value: value.set_value(self._K2_of(context))),
            prerequisites_of_calc={self._gains.ticket} | ({self._J_cache.ticket()} if normalize_period else set()))
        JTdx = {self._JT_dx_cache.ticket()}
        self.DeclareVectorOutputPort("filter_input", n, lambda c, o: o.SetFromVector(self._JT_dx_cache.Eval(c)),
                                     prerequisites_of_calc=JTdx)
        self.DeclareVectorOutputPort("tau_extra", n,
                                     lambda c, o: o.SetFromVector(-self._gains.scalar(c, "alpha")
                                                                  * self._JT_dx_cache.Eval(c)),
                                     prerequisites_of_calc=JTdx | {self._gains.ticket})
        K2 = {self._K2_cache.ticket()}
        self.DeclareVectorOutputPort("q_r_dot", n,
                                     lambda c, o: o.SetFromVector(-self._K2_cache.Eval(c) * self._y.Eval(c)),
                                     prerequisites_of_calc=self._deps(self._y) | K2)
        self.DeclareVectorOutputPort("q_r_ddot", n,
                                     lambda c, o: o.SetFromVector(-self._K2_cache.Eval(c) * self._y_dot.Eval(c)),
                                     prerequisites_of_calc=self._deps(self._y_dot) | K2)

    def gains(self, context):
        """{K2, alpha} in this block's ``context``."""
        return {"K2": np.array(self._gains.vector(context, "K2")), "alpha": self._gains.scalar(context, "alpha")}

    def set_gains(self, context, **gains):
        """K2 (scalar or one per joint) and/or alpha in this block's ``context``."""
        unknown = sorted(set(gains) - {"K2", "alpha"})
        if unknown:
            raise ValueError(f"unknown filter-reference gains {unknown}; valid: ['K2', 'alpha']")
        checked = {"K2": lambda v: diagonal("K2", v, self.n), "alpha": lambda v: positive_scalar("alpha", v)}
        self._gains.set(context, **{name: checked[name](value) for name, value in gains.items()})

    def _K2_of(self, context):
        """K2, or with the robust law its normalized value (held over the tick)."""
        K2 = np.array(self._gains.vector(context, "K2"))
        if not self._normalize_period:
            return K2
        return normalized_gain(K2, self._normalize_period, self._J(context))

    def _JT_dx(self, context):
        x = self._x.Eval(context)
        return self._J(context).T @ (x - self._desired.Eval(context)[:3])


class ObserverReference(_TaskReference):
    """Observer-based task-space reference, Secs. III-B and III-C:

        q_r' = J_hat^+ x_d' - gamma J_hat^T (x_o - x_d)          (eq. (39); eq. (22) when x_d' = 0)

    With ``feedback="measured"`` (known kinematics, paper Sec. VI) the
    measured x takes the place of x_o, x' = J q' that of x_o', and the ports
    x_o, x_o_dot are absent.

    with J_hat^+ = J_hat^T (J_hat J_hat^T + mu^2 I)^-1, a damped right inverse:
    mu = 0 while the smallest singular value of J_hat is above
    ``singular_threshold`` and mu^2 = mu_max^2 (1 - (sigma_min / threshold)^2)
    below it, so the feedforward stays bounded near a singular J_hat (a
    RuntimeWarning when the damping acts, one message that Python shows once). q_r'' is the
    exact time derivative, with J_hat' from ``jacobian_rate`` and x_o' from the
    observer (no task-space velocity is used). gamma is a numeric parameter
    of the Context (:meth:`set_gains`).

    .. pydrake_system::

        name: ObserverReference
        input_ports:
        - state
        - x
        - a_k_hat
        - a_k_hat_dot
        - desired
        - x_o
        - x_o_dot
        output_ports:
        - x_d
        - error
        - J_hat
        - q_r_dot
        - q_r_ddot
    """

    def __init__(self, *, kinematics, n, gamma, singular_threshold=0.05, mu_max=0.05,
                 feedback="observer", normalize_period=None):
        super().__init__(kinematics=kinematics, n=n)
        self._normalize_period = normalize_period
        self._gains = GainParameter(self, gamma=positive_scalar("gamma", gamma))
        checked_choice("feedback", feedback, TASK_FEEDBACK)
        if feedback == "measured" and kinematics.num_params:
            raise ValueError("feedback 'measured' (x in place of x_o) is the known-kinematics case")
        self._threshold, self._mu_max = float(singular_threshold), float(mu_max)
        self._measured = feedback == "measured"
        if self._measured:      # paper Sec. VI: x in place of x_o, and x' = J q'
            self._x_o = self._x
            self._x_o_dot = None
        else:
            self._x_o = self.DeclareVectorInputPort("x_o", 3)
            self._x_o_dot = self.DeclareVectorInputPort("x_o_dot", 3)
        # (J_hat J_hat^T + mu^2 I)^-1 and gamma (normalized with the robust law): once per J_hat
        self._gram = self.DeclareCacheEntry(
            "inverse_gram_and_gain", ValueProducer(
                allocate=lambda: AbstractValue.Make((np.eye(3), 0.0)),
                calc=lambda context, value: value.set_value((self._damped_inverse_gram(self._J(context)),
                                                            self._gamma_of(context)))),
            prerequisites_of_calc={self._J_cache.ticket(), self._gains.ticket})
        self.DeclareVectorOutputPort("q_r_dot", n, self._calc_q_r_dot,
                                     prerequisites_of_calc=self._deps(self._state, self._a_k, self._x_o)
                                     | self._time | {self._gains.ticket})
        self.DeclareVectorOutputPort("q_r_ddot", n, self._calc_q_r_ddot,
                                     prerequisites_of_calc=self._deps(
                                         *(p for p in (self._state, self._a_k, self._a_k_dot, self._x_o,
                                                       self._x_o_dot) if p is not None))
                                     | self._time | {self._gains.ticket})

    def _damped_inverse_gram(self, J):
        """(J J^T + mu^2 I)^-1 with the damping rule of the class docstring."""
        sigma_min = np.linalg.svd(J, compute_uv=False).min()
        mu2 = 0.0
        if sigma_min < self._threshold:
            mu2 = self._mu_max ** 2 * (1.0 - (sigma_min / self._threshold) ** 2)
            # one message (Python shows it once; a run's metrics list it once)
            warnings.warn(f"ObserverReference: J_hat is near singular (sigma_min < {self._threshold:g}); "
                          "using a damped inverse for the feedforward", RuntimeWarning)
        return np.linalg.inv(J @ J.T + mu2 * np.eye(J.shape[0]))

    def _calc_q_r_dot(self, context, out):
        J = self._J(context)
        G, gamma = self._gram.Eval(context)
        x_d, x_d_dot, _ = self._trajectory(context)
        e_o = self._x_o.Eval(context) - x_d
        out.SetFromVector(J.T @ (G @ x_d_dot) - gamma * J.T @ e_o)

    def gains(self, context):
        """{gamma} in this block's ``context``."""
        return {"gamma": self._gains.scalar(context, "gamma")}

    def set_gains(self, context, *, gamma):
        """gamma in this block's ``context``."""
        self._gains.set(context, gamma=positive_scalar("gamma", gamma))

    def _gamma_of(self, context):
        """gamma, or with the robust law its normalized value (held over the tick)."""
        gamma = self._gains.scalar(context, "gamma")
        if not self._normalize_period:
            return gamma
        return normalized_gain(gamma, self._normalize_period, self._J(context))

    def _calc_q_r_ddot(self, context, out):
        J, J_dot = self._J(context), self._J_dot(context)
        x_d, x_d_dot, x_d_ddot = self._trajectory(context)
        G, gamma = self._gram.Eval(context)
        # d/dt [J^T G x_d'] with G' = -G (J' J^T + J J'^T) G (damping held over the tick)
        ff = J_dot.T @ (G @ x_d_dot) - J.T @ (G @ ((J_dot @ J.T + J @ J_dot.T) @ (G @ x_d_dot))) \
            + J.T @ (G @ x_d_ddot)
        e_o = self._x_o.Eval(context) - x_d
        if self._measured:
            e_o_dot = J @ self._q_v(context)[1] - x_d_dot
        else:
            e_o_dot = self._x_o_dot.Eval(context) - x_d_dot
        out.SetFromVector(ff - gamma * (J_dot.T @ e_o + J.T @ e_o_dot))
