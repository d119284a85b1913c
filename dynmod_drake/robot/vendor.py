"""The robot vendor's closed joint servo loops as discrete Drake systems.

A commercial robot closes its joint loops itself, at a fast fixed rate (here
0.5 ms by default), and only accepts a velocity command (PI velocity mode,
paper eq. (6)) or a position command (PID position mode, paper eq. (42)).
This module models those loops as Drake diagrams built from C++ primitives
(:class:`~pydrake.systems.primitives.LinearSystem`,
:class:`~pydrake.systems.primitives.DiscreteTimeDelay`,
:class:`~pydrake.systems.primitives.Saturation`,
:class:`~pydrake.systems.primitives.Multiplexer`), so that no Python code runs
at the vendor rate.

Common port layout of every vendor system::

    command         (n)   velocity command q_c' (PI) or position command q_c (PID)
    measured_state  (2n)  [q; q'], Drake's plant state order
    voltage         (n)   armature voltage u (output)

Sampling semantics (all vendor updates are periodic with offset 0, i.e. at
t_k = k * period, k = 0, 1, 2, ...):

* at t_k the vendor samples ``command`` and ``measured_state``, computes u_k
  and updates its internal states;
* u_k is stored in a discrete state, so ``voltage`` is a zero-order hold: it
  equals u_k for t in (t_k, t_{k+1}] (and at t_k after the update). Before the
  first tick it equals the initial held voltage (0, or the holding voltage
  given to ``set_initial_command_position``). The output never depends
  directly on the inputs (no direct feedthrough), so the vendor can be wired in
  a feedback loop with a continuous plant without an algebraic loop;
* with ``command_delay_steps = d`` the law at t_k uses the command sampled at
  t_{k-d} (the command sampled before t_0 is taken to be its initial value:
  0 for a velocity command, the position set by
  ``set_initial_command_position`` for a position command).

There is no anti-windup: with ``voltage_limit`` the held voltage is saturated
on its way to the output, while the vendor's integrators keep integrating the
unsaturated error.

:class:`PythonPIVelocityVendor` is the same PI law written as a pure-Python
LeafSystem; it exists only as the slow reference for the benchmark in
``experiments/bench_vendor.py``.
"""
import numpy as np

from pydrake.systems.framework import (
    Diagram,
    DiagramBuilder,
    LeafSystem,
)
from pydrake.systems.primitives import (
    DiscreteTimeDelay,
    LinearSystem,
    MatrixGain,
    Multiplexer,
    Saturation,
)

from ..validation import count, finite_matrix, finite_vector, gains_of_one_length, limit_vector, positive_scalar

__all__ = [
    "PIVelocityVendor",
    "PIDPositionVendor",
    "PythonPIVelocityVendor",
    "VELOCITY_REFERENCES",
]

#: Valid values of ``PIDPositionVendor(velocity_reference=...)``.
VELOCITY_REFERENCES = ("difference", "interpolate", "zero")


def _own_context(system, context):
    """Return ``system``'s (mutable) context from its own context or from the
    root context of a diagram that contains it."""
    try:
        system.ValidateContext(context)
        return context
    except RuntimeError:  # not our context; try it as a root context
        return system.GetMyMutableContextFromRoot(context)


def _law_output(C, D, output_gain, voltage_limit):
    """The output matrices of the law's LinearSystem: (C, D), or (M C, M D)
    with ``output_gain`` M and no voltage limit (the output is then the
    torque M u itself: a MatrixGain after the law would be one system more at
    every integrator step; with the selection C = [I 0], D = 0 and a diagonal
    M both give M u to the last bit)."""
    if output_gain is None or voltage_limit is not None:
        return C, D
    return output_gain @ C, output_gain @ D


def _finish_vendor(builder, *, core, mux, n, command_sink, voltage_limit, output_gain=None):
    """Export the three vendor ports. ``command_sink`` is the list of input
    ports that receive the (raw) command; the measured state goes to the
    multiplexer's port 1; the output is ``voltage``, or with ``output_gain``
    M ``torque`` = M (saturated) voltage (folded into the law's output
    matrices by :func:`_law_output` when there is no voltage limit; with a
    limit ``voltage`` is exported too). Returns the Saturation block (or None)."""
    index = builder.ExportInput(command_sink[0], "command")
    for port in command_sink[1:]:
        builder.ConnectInput(index, port)  # one exported port, several sinks
    builder.ExportInput(mux.get_input_port(1), "measured_state")
    saturation = None
    output = core.get_output_port()
    if voltage_limit is not None:
        saturation = builder.AddNamedSystem(
            "voltage_saturation", Saturation(min_value=-voltage_limit, max_value=voltage_limit)
        )
        builder.Connect(output, saturation.get_input_port())
        output = saturation.get_output_port()
        if output_gain is not None:
            builder.ExportOutput(output, "voltage")      # the saturated voltage, for the metrics
            gain = builder.AddNamedSystem("output_gain", MatrixGain(output_gain))
            builder.Connect(output, gain.get_input_port())
            output = gain.get_output_port()
    builder.ExportOutput(output, "voltage" if output_gain is None else "torque")
    return saturation


def fill_delays(diagram, context, delays, q0):
    """Set every DiscreteTimeDelay in ``delays`` (None entries skipped), a
    subsystem of ``diagram`` (``context`` its own), to hold ``q0`` in each slot."""
    for delay in delays:
        if delay is not None:
            dctx = diagram.GetMutableSubsystemContext(delay, context)
            size = dctx.get_discrete_state_vector().size()
            dctx.SetDiscreteState(np.tile(q0, size // len(q0)))


def _delay_block(builder, name, *, period, ticks, n):
    """A DiscreteTimeDelay that, seen by a system updating at the same ticks,
    delays its input by ``ticks`` >= 1 vendor ticks.

    Drake's DiscreteTimeDelay(delay_time_steps=m) samples its input at every
    tick and outputs the sample taken m ticks earlier; a system that updates at
    the same tick reads the output from before the update, i.e. the sample of
    m + 1 ticks earlier. Hence m = ticks - 1.
    """
    return builder.AddNamedSystem(
        name, DiscreteTimeDelay(update_sec=period, delay_time_steps=ticks - 1, vector_size=n)
    )


class _Vendor(Diagram):
    """What both vendor diagrams share: their read-only configuration and the
    held voltage."""

    # -- read-only configuration -------------------------------------------
    @property
    def num_joints(self):
        """Number of joints n."""
        return self._n

    @property
    def period(self):
        """Vendor sample period (s)."""
        return self._period

    @property
    def K_P(self):
        """Copy of the proportional gains."""
        return self._K_P.copy()

    @property
    def K_I(self):
        """Copy of the integral gains."""
        return self._K_I.copy()

    @property
    def command_delay_steps(self):
        """Command delay in vendor ticks."""
        return self._command_delay_steps

    @property
    def voltage_limit(self):
        """Per-joint voltage limit, or None."""
        return None if self._voltage_limit is None else self._voltage_limit.copy()

    def get_held_voltage(self, context):
        """The held (unsaturated) voltage u (the first n entries of the law's state)."""
        ctx = self.GetSubsystemContext(self._core, _own_context(self, context))
        return ctx.get_discrete_state_vector().value()[: self._n].copy()


# ---------------------------------------------------------------------------
# PI velocity mode, eq. (6)
# ---------------------------------------------------------------------------
class PIVelocityVendor(_Vendor):
    r"""Vendor PI joint *velocity* loop, paper eq. (6), discrete at ``period``.

    .. pydrake_system::

        name: PIVelocityVendor
        input_ports:
        - command
        - measured_state
        output_ports:
        - voltage (with output_gain: only with voltage_limit)
        - torque (with output_gain)

    At each tick t_k = k h (h = ``period``) with the (possibly delayed)
    velocity command :math:`\dot q_{c,k}` and the measured state
    :math:`[q_k; \dot q_k]`:

    .. math::

        u_k &= -K_P(\dot q_k - \dot q_{c,k}) - K_I (q_k - q_{c,k})
             \qquad \text{eq. (6)} \\
        q_{c,k+1} &= q_{c,k} + h\,\dot q_{c,k}

    (the vendor integrates the held velocity command itself, forward Euler),
    and ``voltage`` holds :math:`u_k` until the next tick (optionally
    saturated to :math:`\pm` ``voltage_limit``).

    The vendor's integral :math:`q_c` starts at 0; call
    :meth:`set_initial_command_position` with the robot's initial position
    :math:`q(0)` so that the robot at rest at :math:`q(0)` with zero command
    gets :math:`u = 0`.

    Parameters
    ----------
    K_P : array_like, shape (n,)
        Proportional (velocity) gains, the diagonal of :math:`K_P`; positive.
    K_I : array_like, shape (n,)
        Integral gains, the diagonal of :math:`K_I`; positive.
    period : float, optional
        Vendor sample period h in seconds (default 0.5 ms).
    command_delay_steps : int, optional
        The law at t_k uses the velocity command sampled at t_{k-d}
        (default 0: no delay block). Samples before t_0 are 0.
    voltage_limit : None, float or array_like, optional
        If given, ``voltage`` is clipped to [-limit, limit] (per joint).
    output_gain : None or array_like, shape (n, n), optional
        If given, a matrix M: the output is ``torque`` = M times the
        (clipped) voltage (the robot's motor map), and ``voltage`` is
        exported only with a voltage limit; without one M is folded into
        the law's output matrices.

    Raises
    ------
    ValueError
        If a gain is not a positive finite 1-D array, the gains differ in
        length, ``period`` is not positive, ``command_delay_steps`` is not a
        non-negative integer, or ``voltage_limit`` is not positive.

    Notes
    -----
    Internals: one discrete ``LinearSystem`` (named ``"pi_law"``) with state
    :math:`[u; q_c]` and input :math:`[\dot q_c; q; \dot q]`, optionally
    preceded by a ``DiscreteTimeDelay`` (``"command_delay"``) and followed by
    a ``Saturation`` (``"voltage_saturation"``).
    """

    def __init__(self, *, K_P, K_I, period=5e-4, command_delay_steps=0, voltage_limit=None, output_gain=None):
        Diagram.__init__(self)
        gains, n = gains_of_one_length(K_P=K_P, K_I=K_I)
        output_gain = None if output_gain is None else finite_matrix("output_gain", output_gain, n)
        self._K_P, self._K_I = gains["K_P"], gains["K_I"]
        self._n = n
        self._period = h = positive_scalar("period", period)
        self._command_delay_steps = count("command_delay_steps", command_delay_steps)
        self._voltage_limit = limit_vector("voltage_limit", voltage_limit, n)

        I, Z = np.eye(n), np.zeros((n, n))
        KP, KI = np.diag(self._K_P), np.diag(self._K_I)
        # state x = [u; q_c], input w = [qc'; q; q']
        # eq. (6): u_k = K_P qc'_k - K_I q_k - K_P q'_k + K_I q_c,k
        # vendor integral: q_c,k+1 = q_c,k + h qc'_k
        A = np.block([[Z, KI], [Z, I]])
        B = np.block([[KP, -KI, -KP], [h * I, Z, Z]])
        C = np.block([[I, Z]])
        D = np.zeros((n, 3 * n))

        builder = DiagramBuilder()
        C, D = _law_output(C, D, output_gain, self._voltage_limit)
        core = builder.AddNamedSystem("pi_law", LinearSystem(A=A, B=B, C=C, D=D, time_period=h))
        mux = builder.AddNamedSystem("input_mux", Multiplexer(input_sizes=[n, 2 * n]))
        builder.Connect(mux.get_output_port(), core.get_input_port())
        self._command_delay = None
        if self._command_delay_steps > 0:
            self._command_delay = _delay_block(
                builder, "command_delay", period=h, ticks=self._command_delay_steps, n=n
            )
            builder.Connect(self._command_delay.get_output_port(), mux.get_input_port(0))
            sinks = [self._command_delay.get_input_port()]
        else:
            sinks = [mux.get_input_port(0)]
        self._saturation = _finish_vendor(
            builder, core=core, mux=mux, n=n, command_sink=sinks, voltage_limit=self._voltage_limit,
            output_gain=output_gain,
        )
        self._core = core
        builder.BuildInto(self)
        self.set_name("PIVelocityVendor")

    # -- state access --------------------------------------------------------
    def set_initial_command_position(self, context, q0, holding_voltage=None):
        """Start the vendor's command integral at ``q0`` and the held
        voltage at 0; or, with ``holding_voltage`` u0, in the state the loop
        reaches after holding the robot at rest at q0 against a constant load:
        held voltage u0 and integral q_c = q0 + K_I^-1 u0, so that at rest at
        q0 with zero command eq. (6) gives u = u0 at every tick.

        Parameters
        ----------
        context : Context
            This diagram's context, or the root context of a diagram that
            contains this vendor.
        q0 : array_like, shape (n,)
            The robot's initial joint position q(0).
        holding_voltage : array_like, shape (n,), optional
            The voltage that holds the robot at q0 (default: none, u0 = 0).
        """
        q0 = finite_vector("q0", q0, self._n)
        u0 = np.zeros(self._n) if holding_voltage is None else finite_vector("holding_voltage", holding_voltage,
                                                                              self._n)
        ctx = self.GetMutableSubsystemContext(self._core, _own_context(self, context))
        ctx.SetDiscreteState(np.concatenate([u0, q0 + u0 / self._K_I]))

    def get_command_position(self, context):
        """The vendor's current integral q_c (the position it servos to)."""
        ctx = self.GetSubsystemContext(self._core, _own_context(self, context))
        return ctx.get_discrete_state_vector().value()[self._n:].copy()


# ---------------------------------------------------------------------------
# PID position mode, eq. (42)
# ---------------------------------------------------------------------------
class PIDPositionVendor(_Vendor):
    r"""Vendor PID joint *position* loop, paper eq. (42), discrete at ``period``.

    .. pydrake_system::

        name: PIDPositionVendor
        input_ports:
        - command
        - measured_state
        output_ports:
        - voltage (with output_gain: only with voltage_limit)
        - torque (with output_gain)

    At each tick t_k = k h (h = ``period``), with the (possibly delayed)
    position command :math:`c_k`, the measured state :math:`[q_k; \dot q_k]`
    and the vendor's reference :math:`r_k`, :math:`\dot r_k`:

    .. math::

        u_k &= -K_D(\dot q_k - \dot r_k) - K_P (q_k - r_k) - K_I S_k
             \qquad \text{eq. (42)} \\
        S_{k+1} &= S_k + h\,(q_k - r_k)

    (:math:`S_k = h\sum_{j<k}(q_j - r_j)` is the forward-Euler integral of
    eq. (42)), and ``voltage`` holds :math:`u_k` until the next tick
    (optionally saturated to :math:`\pm` ``voltage_limit``). The reference
    depends on ``velocity_reference``:

    ``"difference"``
        :math:`r_k = c_k`, :math:`\dot r_k = (c_k - c_{k-1})/h`.
    ``"interpolate"``
        servoj-like linear interpolation over :math:`T_c` =
        ``command_period`` (N = T_c / h ticks):
        :math:`\dot r_k = (c_k - c_{k-N})/T_c`, :math:`r_{k+1} = r_k +
        h\,\dot r_k`. A command step from a to b at tick m makes r ramp
        linearly from a (at tick m) to b (at tick m + N): the reference lags
        the command by one command period.
    ``"zero"``
        :math:`r_k = c_k`, :math:`\dot r_k = 0`.

    Call :meth:`set_initial_command_position` with q(0): it sets every
    previous-command, delay and reference state to q(0) and S, u to 0 (S_0 =
    0), so that at rest at q(0) with command q(0) the vendor outputs u = 0 and
    its integral stays 0; with a holding voltage u0, S_0 = -K_I^-1 u0 and u =
    u0 instead. (Without it these states start at 0, i.e. as if the previous
    command had been q = 0.)

    Parameters
    ----------
    K_D, K_P, K_I : array_like, shape (n,)
        Derivative, proportional and integral gains (diagonals); positive.
    period : float, optional
        Vendor sample period h in seconds (default 0.5 ms).
    velocity_reference : {"difference", "interpolate", "zero"}, optional
        How the vendor builds r and r' from the position command.
    command_period : float, optional
        T_c, required for ``"interpolate"`` (an integer multiple of
        ``period``); ignored by the other modes.
    command_delay_steps : int, optional
        The law at t_k uses the command sampled at t_{k-d} (default 0).
    voltage_limit : None, float or array_like, optional
        If given, ``voltage`` is clipped to [-limit, limit] (per joint).
    output_gain : None or array_like, shape (n, n), optional
        If given, a matrix M: the output is ``torque`` = M times the
        (clipped) voltage (the robot's motor map), and ``voltage`` is
        exported only with a voltage limit; without one M is folded into
        the law's output matrices.

    Raises
    ------
    ValueError
        Bad gains, period, mode (the message lists the valid modes), missing
        or non-multiple ``command_period``, bad delay or voltage limit.

    Notes
    -----
    Internals: a ``Multiplexer`` ``"input_mux"`` of :math:`[c; q; \dot q]`
    plus the mode's extra signals (the previous command from a one-tick
    ``DiscreteTimeDelay`` ``"previous_command"`` in "difference" mode;
    :math:`c_{k-N}` from ``DiscreteTimeDelay`` ``"interpolation_delay"`` and
    r from the discrete ``LinearSystem`` ``"interpolator"`` in "interpolate"
    mode) feeds a ``MatrixGain`` ``"error_signals"`` with entries 0 and
    :math:`\pm 1` that forms :math:`w = [q - r;\ \Delta c;\ \dot q]`
    (:math:`\dot r = \Delta c / h` or :math:`\Delta c / T_c`; no
    :math:`\Delta c` in "zero" mode). The differences are therefore exact
    in floating point: at rest at the command, w = 0 and u = 0 exactly. The
    law itself is the discrete ``LinearSystem`` ``"pid_law"`` with state
    :math:`[u; S]` and input w;
    optional ``"command_delay"`` and ``"voltage_saturation"`` blocks.
    """

    def __init__(
        self,
        *,
        K_D,
        K_P,
        K_I,
        period=5e-4,
        velocity_reference="difference",
        command_period=None,
        command_delay_steps=0,
        voltage_limit=None,
        output_gain=None,
    ):
        Diagram.__init__(self)
        gains, n = gains_of_one_length(K_D=K_D, K_P=K_P, K_I=K_I)
        output_gain = None if output_gain is None else finite_matrix("output_gain", output_gain, n)
        self._K_D, self._K_P, self._K_I = gains["K_D"], gains["K_P"], gains["K_I"]
        self._n = n
        self._period = h = positive_scalar("period", period)
        if velocity_reference not in VELOCITY_REFERENCES:
            raise ValueError(
                f"velocity_reference must be one of {', '.join(map(repr, VELOCITY_REFERENCES))}; "
                f"got {velocity_reference!r}"
            )
        self._mode = velocity_reference
        self._command_delay_steps = count("command_delay_steps", command_delay_steps)
        self._voltage_limit = limit_vector("voltage_limit", voltage_limit, n)
        self._interp_steps = None
        self._command_period = None
        if self._mode == "interpolate":
            if command_period is None:
                raise ValueError('command_period is required with velocity_reference="interpolate"')
            Tc = positive_scalar("command_period", command_period)
            ratio = Tc / h
            N = int(round(ratio))
            if N < 1 or abs(ratio - N) > 1e-9 * max(1.0, ratio):
                raise ValueError(
                    f"command_period ({Tc!r}) must be an integer multiple of period ({h!r}); "
                    f"ratio is {ratio!r}"
                )
            self._interp_steps = N
            self._command_period = Tc

        I, Z = np.eye(n), np.zeros((n, n))
        KD, KP, KI = np.diag(self._K_D), np.diag(self._K_P), np.diag(self._K_I)
        mode = self._mode
        builder = DiagramBuilder()

        # (1) the command as the law sees it, c_k (after the optional delay)
        self._command_delay = None
        if self._command_delay_steps > 0:
            self._command_delay = _delay_block(
                builder, "command_delay", period=h, ticks=self._command_delay_steps, n=n
            )
            command_sinks = [self._command_delay.get_input_port()]
            c_out = self._command_delay.get_output_port()
        else:
            command_sinks = []
            c_out = None

        # (2) the error signals w = [q - r; dc; q'] with r' = g * dc, formed by
        # a MatrixGain of +-1 entries from mux = [c; q; q'; extra...], so that
        # every difference is exact (at rest at the command, w = 0 exactly):
        #   "difference":  extra = [p]            r = c, dc = c - p, g = 1/h
        #   "interpolate": extra = [c_{k-N}; r]   dc = c - c_{k-N}, g = 1/Tc
        #   "zero":        no extra, no dc        r = c, r' = 0
        self._previous_command = None
        self._interp_delay = None
        self._interpolator = None
        if mode == "difference":
            sizes = [n, 2 * n, n]
            E = np.block([[-I, I, Z, Z], [I, Z, Z, -I], [Z, Z, I, Z]])
            g = 1.0 / h
        elif mode == "interpolate":
            sizes = [n, 2 * n, n, n]
            E = np.block([[Z, I, Z, Z, -I], [I, Z, Z, -I, Z], [Z, Z, I, Z, Z]])
            g = 1.0 / self._command_period
        else:  # zero
            sizes = [n, 2 * n]
            E = np.block([[-I, I, Z], [Z, Z, I]])
            g = None
        mux = builder.AddNamedSystem("input_mux", Multiplexer(input_sizes=sizes))
        errors = builder.AddNamedSystem("error_signals", MatrixGain(E))
        builder.Connect(mux.get_output_port(), errors.get_input_port())
        w_size = E.shape[0]

        def connect_command(port):
            if c_out is not None:
                builder.Connect(c_out, port)
            else:
                command_sinks.append(port)

        connect_command(mux.get_input_port(0))
        if mode == "difference":
            # previous command p = c_{k-1}
            self._previous_command = _delay_block(builder, "previous_command", period=h, ticks=1, n=n)
            connect_command(self._previous_command.get_input_port())
            builder.Connect(self._previous_command.get_output_port(), mux.get_input_port(2))
        elif mode == "interpolate":
            # c_{k-N}, N = Tc / h, and the vendor's integral r_{k+1} = r_k + h r'_k
            self._interp_delay = _delay_block(
                builder, "interpolation_delay", period=h, ticks=self._interp_steps, n=n
            )
            connect_command(self._interp_delay.get_input_port())
            builder.Connect(self._interp_delay.get_output_port(), mux.get_input_port(2))
            Bi = np.hstack([Z, h * g * I, Z])  # input w = [q - r; dc; q']
            self._interpolator = builder.AddNamedSystem(
                "interpolator",
                LinearSystem(A=I, B=Bi, C=I, D=np.zeros((n, w_size)), time_period=h),
            )
            builder.Connect(errors.get_output_port(), self._interpolator.get_input_port())
            builder.Connect(self._interpolator.get_output_port(), mux.get_input_port(3))

        # (3) the PID law, state x = [u; S], input w
        # eq. (42): u_k = -K_D (q' - r') - K_P (q - r) - K_I S_k,  r' = g dc
        #           S_{k+1} = S_k + h (q - r)
        A = np.block([[Z, -KI], [Z, I]])
        if g is None:
            B = np.block([[-KP, -KD], [h * I, Z]])
        else:
            B = np.block([[-KP, g * KD, -KD], [h * I, Z, Z]])
        C, D = _law_output(np.hstack([I, Z]), np.zeros((n, w_size)), output_gain, self._voltage_limit)
        core = builder.AddNamedSystem(
            "pid_law", LinearSystem(A=A, B=B, C=C, D=D, time_period=h)
        )
        builder.Connect(errors.get_output_port(), core.get_input_port())

        self._saturation = _finish_vendor(
            builder, core=core, mux=mux, n=n, command_sink=command_sinks, voltage_limit=self._voltage_limit,
            output_gain=output_gain,
        )
        self._core = core
        builder.BuildInto(self)
        self.set_name("PIDPositionVendor")

    # -- read-only configuration (besides _Vendor's) -----------------------
    @property
    def velocity_reference(self):
        """The velocity-reference mode."""
        return self._mode

    @property
    def command_period(self):
        """T_c of the "interpolate" mode, else None."""
        return self._command_period

    @property
    def K_D(self):
        """Copy of the derivative gains."""
        return self._K_D.copy()

    # -- state access --------------------------------------------------------
    def set_initial_command_position(self, context, q0, holding_voltage=None):
        """Start every reference / delay / previous-command state at ``q0``
        and the integral S and held voltage u at 0; or, with
        ``holding_voltage`` u0, in the state the loop reaches after holding
        the robot at rest at q0 against a constant load: held voltage u0 and
        integral S = -K_I^-1 u0, so that at rest at q0 with command q0
        eq. (42) gives u = u0 at every tick.

        Parameters
        ----------
        context : Context
            This diagram's context, or the root context of a diagram that
            contains this vendor.
        q0 : array_like, shape (n,)
            The robot's initial joint position q(0) (= the first command).
        holding_voltage : array_like, shape (n,), optional
            The voltage that holds the robot at q0 (default: none, u0 = 0).
        """
        n = self._n
        q0 = finite_vector("q0", q0, n)
        u0 = np.zeros(n) if holding_voltage is None else finite_vector("holding_voltage", holding_voltage, n)
        ctx = _own_context(self, context)
        self.GetMutableSubsystemContext(self._core, ctx).SetDiscreteState(
            np.concatenate([u0, -u0 / self._K_I]))
        if self._interpolator is not None:
            self.GetMutableSubsystemContext(self._interpolator, ctx).SetDiscreteState(q0)
        fill_delays(self, ctx, (self._command_delay, self._previous_command, self._interp_delay), q0)

    def get_reference_position(self, context):
        """The vendor's internal position state that the next tick uses:
        r ("interpolate"), the previous command c_{k-1} ("difference"), or
        None ("zero")."""
        ctx = _own_context(self, context)
        if self._interpolator is not None:
            sub = self._interpolator
        elif self._previous_command is not None:
            sub = self._previous_command
        else:
            return None
        return self.GetSubsystemContext(sub, ctx).get_discrete_state_vector().value()[-self._n:].copy()

    def get_integral(self, context):
        """The integral S = h * sum_{j<k} (q_j - r_j)."""
        ctx = self.GetSubsystemContext(self._core, _own_context(self, context))
        return ctx.get_discrete_state_vector().value()[self._n:].copy()


# ---------------------------------------------------------------------------
# Pure-Python reference (benchmark only)
# ---------------------------------------------------------------------------
class PythonPIVelocityVendor(LeafSystem):
    r"""Pure-Python version of :class:`PIVelocityVendor` (no delay, no limit).

    .. pydrake_system::

        name: PythonPIVelocityVendor
        input_ports:
        - command
        - measured_state
        output_ports:
        - voltage

    Same discrete law as :class:`PIVelocityVendor`, eq. (6), evaluated by a
    Python periodic discrete-update callback at every tick. By default the
    held voltage is its own discrete state group and the output port is a
    state output port, so Python runs only in the update event (the cheapest
    possible Python version); with ``python_output=True`` the output is also
    computed by a Python callback (declared to depend on the discrete state
    only, so it is cached between ticks and there is no direct feedthrough).
    It exists to measure the cost of
    Python callbacks at the vendor rate; use :class:`PIVelocityVendor` in
    simulations.

    Parameters
    ----------
    K_P, K_I : array_like, shape (n,)
        Positive gains (diagonals).
    period : float
        Vendor sample period in seconds.
    python_output : bool, optional
        Compute ``voltage`` in a Python output callback (default False).
    """

    def __init__(self, *, K_P, K_I, period, python_output=False):
        LeafSystem.__init__(self)
        gains, n = gains_of_one_length(K_P=K_P, K_I=K_I)
        self._K_P, self._K_I = gains["K_P"], gains["K_I"]
        self._n = n
        self._period = positive_scalar("period", period)
        self._cmd = self.DeclareVectorInputPort("command", n)
        self._x = self.DeclareVectorInputPort("measured_state", 2 * n)
        self._u_index = self.DeclareDiscreteState(n)
        self._qc_index = self.DeclareDiscreteState(n)
        if python_output:
            self.DeclareVectorOutputPort(
                "voltage",
                n,
                lambda context, output: output.SetFromVector(
                    context.get_discrete_state(self._u_index).value()
                ),
                prerequisites_of_calc={self.xd_ticket()},
            )
        else:
            self.DeclareStateOutputPort("voltage", self._u_index)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._period, offset_sec=0.0, update=self._update
        )
        self.set_name("PythonPIVelocityVendor")

    @property
    def num_joints(self):
        """Number of joints n."""
        return self._n

    @property
    def period(self):
        """Vendor sample period (s)."""
        return self._period

    def _update(self, context, discrete_state):
        n = self._n
        qc_dot = self._cmd.Eval(context)
        x = self._x.Eval(context)
        qc = context.get_discrete_state(self._qc_index).value()
        # eq. (6)
        u = -self._K_P * (x[n:] - qc_dot) - self._K_I * (x[:n] - qc)
        discrete_state.set_value(self._u_index, u)
        discrete_state.set_value(self._qc_index, qc + self._period * qc_dot)

    def set_initial_command_position(self, context, q0):
        """Start the command integral at ``q0`` and the held voltage at 0
        (``context``: this system's context or a root context)."""
        q0 = finite_vector("q0", q0, self._n)
        ctx = _own_context(self, context)
        ctx.SetDiscreteState(self._qc_index, q0)
        ctx.SetDiscreteState(self._u_index, np.zeros(self._n))
