"""The conventional kinematic controller: the vendor gets the kinematic
loop's q_r' (velocity vendor) or q_r = q(0) + int q_r' (position vendor),
sampled at the outer ticks. With an exactly periodic outer loop this is a
C++ ZeroOrderHold / discrete AffineSystem; with a jittered tick schedule it
is the Python block ``KinematicCommand``.

Over a position vendor, ``K_c`` selects the q_r of Sec. III-D instead:
q_r' = q_r*' + K_c (q - q_r) (eq. (45), q_r*' the kinematic loop's
reference), the q_r on which the proposed controller builds its q_c, sent
without the dynamic compensation (a second reading of "q_r as the joint
position command", paper Sec. VI).
"""
import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem
from pydrake.systems.primitives import AffineSystem, Multiplexer, ZeroOrderHold

from .dynamic import _diag_gain


class KinematicCommand(LeafSystem):
    """q_r' held (``mode="velocity"``) or q_r integrated by Euler over the
    actual tick interval (``mode="position"``; the output is the target for
    the end of the interval, like the adaptive loop's q_c), at the ticks of a
    TickSchedule. With ``K_c`` (position mode only) the integrand is
    q_r' + K_c (q - q_r) (eq. (45)), q read from the ``q`` input.

    .. pydrake_system::

        name: KinematicCommand
        input_ports:
        - q_r_dot
        - q (with K_c only)
        output_ports:
        - command
    """

    def __init__(self, *, n, schedule, mode, q0, K_c=None):
        super().__init__()
        if mode not in ("velocity", "position"):
            raise ValueError(f"mode must be 'velocity' or 'position', got {mode!r}")
        if K_c is not None and mode != "position":
            raise ValueError("K_c (eq. 45) applies to a position command only")
        self._schedule, self._position = schedule, mode == "position"
        x0 = np.asarray(q0, float) if self._position else np.zeros(n)
        self._x = self.DeclareDiscreteState(BasicVector(x0))
        self._u = self.DeclareVectorInputPort("q_r_dot", n)
        self._K_c = None if K_c is None else _diag_gain(K_c, n, "K_c")
        self._q = None if K_c is None else self.DeclareVectorInputPort("q", n)
        self.DeclareStateOutputPort("command", self._x)
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=schedule.event_period, offset_sec=0.0,
                                                update=self._update)

    def _update(self, context, discrete_state):
        T = self._schedule.step_at(context.get_time())
        if T is None:
            return
        u = self._u.Eval(context)
        x = context.get_discrete_state(self._x).value()
        if self._K_c is not None:
            u = u + self._K_c * (self._q.Eval(context) - x)                  # eq. (45)
        discrete_state.get_mutable_vector(self._x).SetFromVector(x + T * u if self._position else u)


def add_kinematic_baseline(builder, *, n, schedule, position, q0, K_c=None):
    """Add the baseline command block; returns (its q_r' input, its command
    output, its q input or None). ``K_c`` (position vendor only) selects the
    q_r of eq. (45), which needs the measured joint position on the q input."""
    T = schedule.period
    if K_c is not None:
        if not position:
            raise ValueError("K_c (eq. 45) applies to a position command only")
        K_c = _diag_gain(K_c, n, "K_c")              # positive definite (eq. 45)
    if not schedule.periodic:
        block = builder.AddNamedSystem("kinematic_baseline", KinematicCommand(
            n=n, schedule=schedule, mode="position" if position else "velocity", q0=q0, K_c=K_c))
        return (block.GetInputPort("q_r_dot"), block.get_output_port(0),
                block.GetInputPort("q") if K_c is not None else None)
    I = np.eye(n)
    if position and K_c is not None:
        # state x = q_r - q(0) (zero initially), output q_r = x + q(0), input [u; q]:
        # x+ = x + T (u + K_c (q - q(0) - x))
        Kc, q0 = np.diag(K_c), np.asarray(q0, float)
        block = builder.AddNamedSystem("kinematic_baseline", AffineSystem(
            A=I - T * Kc, B=np.hstack([T * I, T * Kc]), f0=-T * Kc @ q0, C=I, D=np.zeros((n, 2 * n)),
            y0=q0, time_period=T))
        inputs = builder.AddNamedSystem("kinematic_baseline_inputs", Multiplexer([n, n]))
        builder.Connect(inputs.get_output_port(), block.get_input_port())
        return inputs.get_input_port(0), block.get_output_port(), inputs.get_input_port(1)
    if position:
        block = AffineSystem(A=I, B=T * I, f0=np.zeros(n), C=I, D=np.zeros((n, n)),
                             y0=np.asarray(q0, float), time_period=T)
    else:
        block = ZeroOrderHold(T, n)
    builder.AddNamedSystem("kinematic_baseline", block)
    return block.get_input_port(0), block.get_output_port(0), None
