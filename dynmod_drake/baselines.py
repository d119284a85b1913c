"""The conventional kinematic controller: the vendor gets the kinematic
loop's q_r' (velocity vendor) or q_r = q(0) + int q_r' (position vendor),
sampled at the outer ticks. With an exactly periodic outer loop this is a
C++ ZeroOrderHold / discrete AffineSystem; with a jittered tick schedule it
is the Python block ``KinematicCommand``."""
import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem
from pydrake.systems.primitives import AffineSystem, ZeroOrderHold


class KinematicCommand(LeafSystem):
    """q_r' held (``mode="velocity"``) or q_r integrated by Euler over the
    actual tick interval (``mode="position"``; the output is the target for
    the end of the interval, like the adaptive loop's q_c), at the ticks of a
    TickSchedule.

    .. pydrake_system::

        name: KinematicCommand
        input_ports:
        - q_r_dot
        output_ports:
        - command
    """

    def __init__(self, *, n, schedule, mode, q0):
        super().__init__()
        if mode not in ("velocity", "position"):
            raise ValueError(f"mode must be 'velocity' or 'position', got {mode!r}")
        self._schedule, self._position = schedule, mode == "position"
        x0 = np.asarray(q0, float) if self._position else np.zeros(n)
        self._x = self.DeclareDiscreteState(BasicVector(x0))
        self._u = self.DeclareVectorInputPort("q_r_dot", n)
        self.DeclareStateOutputPort("command", self._x)
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=schedule.event_period, offset_sec=0.0,
                                                update=self._update)

    def _update(self, context, discrete_state):
        T = self._schedule.step_at(context.get_time())
        if T is None:
            return
        u = self._u.Eval(context)
        x = context.get_discrete_state(self._x).value()
        discrete_state.get_mutable_vector(self._x).SetFromVector(x + T * u if self._position else u)


def add_kinematic_baseline(builder, *, n, schedule, position, q0):
    """Add the baseline command block; returns (its q_r' input, its command output)."""
    T = schedule.period
    if not schedule.periodic:
        block = KinematicCommand(n=n, schedule=schedule, mode="position" if position else "velocity", q0=q0)
    elif position:
        I = np.eye(n)
        block = AffineSystem(A=I, B=T * I, f0=np.zeros(n), C=I, D=np.zeros((n, n)),
                             y0=np.asarray(q0, float), time_period=T)
    else:
        block = ZeroOrderHold(T, n)
    builder.AddNamedSystem("kinematic_baseline", block)
    return block.get_input_port(0), block.get_output_port(0)
