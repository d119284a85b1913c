"""The conventional kinematic controller: the vendor gets the kinematic
loop's q_r' (velocity vendor) or q_r = q(0) + int q_r' (position vendor),
sampled at the outer ticks (``KinematicCommand``, on any TickSchedule).

Over a position vendor, ``K_c`` selects the q_r of Sec. III-D instead:
q_r' = q_r*' + K_c (q - q_r) (eq. (45), q_r*' the kinematic loop's
reference), the q_r on which the proposed controller builds its q_c, sent
without the dynamic compensation (a second reading of "q_r as the joint
position command", paper Sec. VI).
"""

from ..validation import diagonal
from .references import JointReferencePorts
from .schedule import SampledBlock


class KinematicCommand(SampledBlock):
    """q_r' held (``mode="velocity"``) or q_r integrated by Euler over the
    actual tick interval (``mode="position"``; the output is the target for
    the end of the interval, like the adaptive loop's q_c), at the ticks of a
    TickSchedule. In position mode q_r starts at the measured q (from the
    ``state`` input, at initialization); with ``K_c`` the integrand is
    q_r' + K_c (q - q_r) (eq. (45)).

    .. pydrake_system::

        name: KinematicCommand
        input_ports:
        - q_r_dot (without alpha_bar)
        - state (position mode or alpha_bar: [q; q'])
        - desired (with alpha_bar)
        - jitter_seed (jittered schedules)
        output_ports:
        - command
        - q_d (with alpha_bar)
        - error (with alpha_bar)

    With ``alpha_bar`` the block computes q_r' itself by the joint-space
    reference eq. (60) (``references.JointReferencePorts``) from ``state``
    and ``desired`` = [q_d; q_d'; q_d''], and outputs q_d and q - q_d.
    """

    def __init__(self, *, n, schedule, mode, K_c=None, alpha_bar=None):
        super().__init__(schedule)
        if mode not in ("velocity", "position"):
            raise ValueError(f"mode must be 'velocity' or 'position', got {mode!r}")
        if K_c is not None and mode != "position":
            raise ValueError("K_c (eq. 45) applies to a position command only")
        self._position, self._n = mode == "position", n
        self._x = self.DeclareDiscreteState(n)
        self._u = self.DeclareVectorInputPort("q_r_dot", n) if alpha_bar is None else None
        self._K_c = None if K_c is None else diagonal("K_c", K_c, n)   # positive definite (eq. 45)
        self._state = self.DeclareVectorInputPort("state", 2 * n) \
            if self._position or alpha_bar is not None else None
        self.DeclareStateOutputPort("command", self._x)
        self._reference = None
        if alpha_bar is not None:     # the joint-space kinematic loop, eq. (60), inside this block
            self._reference = JointReferencePorts(self, n=n, alpha_bar=alpha_bar, state=self._state)
            self._reference.declare_outputs(self, ("q_d", "error"))

    def _initialize(self, context, discrete_state):
        if self._position:
            discrete_state.get_mutable_vector(self._x).SetFromVector(self._state.Eval(context)[: self._n])

    def _tick(self, context, discrete_state, T):
        u = self._u.Eval(context) if self._reference is None else self._reference.q_r(context)[0]
        x = context.get_discrete_state(self._x).value()
        if self._K_c is not None:
            u = u + self._K_c * (self._state.Eval(context)[: self._n] - x)   # eq. (45)
        discrete_state.get_mutable_vector(self._x).SetFromVector(x + T * u if self._position else u)
