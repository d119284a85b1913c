r"""The closed-architecture robot with flexible joints (paper Sec. IV-C, eq. (72)).

Same user interface as :class:`~dynmod_drake.robot.closed.ClosedArchitectureRobot`
(``command`` in; ``state_measured`` = link :math:`[q; \dot q]`,
``position_measured`` and ``velocity_measured`` (with ``joint_sensors``),
``x_measured`` (with a task frame) out; methods
``plant()``, ``set_initial_state()``, ``hidden_truth()``; attributes ``n``,
``vendor_type``), so a recipe can swap it in. Inside, each joint is a spring
between a rotor and its link, paper eq. (72):

.. math::

    M_0(q)\ddot q + C(q,\dot q)\dot q + B\dot q + g(q) &= K_s(\theta - q)
        \qquad\text{(link: the MultibodyPlant, rotor inertia removed)} \\
    D_r\ddot\theta + B_r\dot\theta &= K u - K_s(\theta - q)
        \qquad\text{(rotor: a continuous LinearSystem)}

and the vendor's servo loop acts on the *motor* (eq. (78)): its
``measured_state`` is the rotor state :math:`[\theta; \dot\theta]`, e.g.
:math:`u = -K_P(\dot\theta - \dot q_c) - K_I(\theta - q_c)` for the PI
velocity vendor. The controller still measures the link state (eq. (73) uses
q and q').

Everything inside is C++-evaluated (MultibodyPlant, LinearSystem,
Multiplexer, Demultiplexer, MatrixGain and the vendor's discrete
LinearSystem); only the optional task-space sensor is Python, and it is an
output computed on demand, not part of the loop.

Integration and stability: the spring makes the dynamics stiff and the
vendor's sampled loop on the rotor can be unstable whatever the integrator
(docs/flexible_joints.md, with the measurements). :func:`fastest_mode`
gives the fastest mode, :func:`vendor_loop_spectral_radius` the sampled
loop's spectral radius per vendor tick, :func:`recommended_simulator_config`
an explicit RK5 configuration with omega_max h <= 1.
"""
import math

import numpy as np
from pydrake.systems.analysis import DiscreteTimeApproximation, SimulatorConfig
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Demultiplexer, LinearSystem, MatrixGain, Multiplexer, Saturation

from ..models import ARM3_SDF, load_plant
from .closed import (check_plant, drive_limits, export_user_ports, make_vendor, motor_gains, per_joint_gains,
                     velocity_limit, vendor_settings)
from ..validation import checked_flag, diagonal, finite_vector

__all__ = [
    "FlexibleJointRobot",
    "fastest_mode",
    "recommended_simulator_config",
    "vendor_loop_spectral_radius",
    "EXPLICIT_STEP_LIMITS",
]


class FlexibleJointRobot(Diagram):
    r"""Flexible-joint plant + rotors + vendor loop on the motor + sensors.

    .. pydrake_system::

        name: FlexibleJointRobot
        input_ports:
        - command
        output_ports:
        - position_measured (with joint_sensors)
        - velocity_measured (with joint_sensors)
        - state_measured
        - x_measured (with task_frame)
        - voltage (with a voltage limit)

    Parameters
    ----------
    plant : a finalized continuous MultibodyPlant (not changed: the robot
        simulates a copy). The actuators' rotor inertia is moved out of the
        link plant: unless ``rotor_inertia`` is given, :math:`D_r` is read as
        each actuator's reflected inertia :math:`\rho^2 I_r` (arm3:
        diag[0.6, 0.3, 0.1]); the copy has every actuator's rotor inertia at
        0, so its mass matrix is the link inertia :math:`M_0` (``plant()``).
        The plant's joint damping is the link damping B.
    motor_gain : K, one entry per joint (torque on the rotor = K u).
    stiffness : K_s, the diagonal of the joint stiffness (N m / rad).
    rotor_damping : B_r, the diagonal of the rotor damping (may be 0).
    vendor : dict with ``type`` ("pi_velocity" or "pid_position") and the
        vendor's keyword arguments, as for ClosedArchitectureRobot. The
        vendor measures the rotor state [theta; theta'].
    rotor_inertia : D_r (link side), or None to take it from the plant.
    task_frame : name of the frame whose position is x, or None.
    joint_sensors : export ``position_measured`` and ``velocity_measured``
        (default True; ``state_measured`` is always there), as in
        ClosedArchitectureRobot.
    limits : the drive applies the model's limits to the motor (default
        True): the motor's torque K u is saturated at each actuator's effort
        limit (``"torque_limit"``, a Saturation of u at the limit / K) and,
        over a PI velocity vendor, the velocity command at each joint's
        velocity limit, each only where the model has finite limits. Never
        the springs' torque on the link. False: neither. ``self.limits``
        holds them (effort in actuator order), as ClosedArchitectureRobot's.
        The ``voltage`` output is the vendor's, before the torque limit.

    Notes
    -----
    Internals: ``"rotor"`` is a continuous LinearSystem with state
    :math:`[\theta; \dot\theta]`, input :math:`[u; q; \dot q]` (u from the
    vendor, through the torque limit; the link state from the plant) and output
    :math:`[\theta; \dot\theta; K_s(\theta - q)]`; a Demultiplexer sends the
    first 2n outputs to the vendor's ``measured_state`` and the spring torque,
    through ``MatrixGain`` :math:`B_u^{-1}` (joint -> actuator order), to the
    plant's actuation input. The output depends on q directly but the plant's
    state output does not depend on its actuation, so there is no algebraic
    loop.
    """

    def __init__(self, plant, *, motor_gain, stiffness, rotor_damping, vendor,
                 rotor_inertia=None, task_frame=None, joint_sensors=True, limits=True):
        super().__init__()
        check_plant(plant, simulated=True)             # (its diagram holds a copy of it: below)
        joint_sensors, limits = checked_flag("joint_sensors", joint_sensors), checked_flag("limits", limits)
        n = plant.num_velocities()
        if plant.num_positions() != n:
            raise ValueError("FlexibleJointRobot needs q and q' of the same size (revolute/prismatic joints)")
        K = motor_gains(motor_gain, n)
        B_u = plant.MakeActuationMatrix()
        if B_u.shape != (n, n):
            raise ValueError("FlexibleJointRobot needs one actuator per joint")
        if rotor_inertia is None:
            # reflected inertia rho^2 I_r per actuator, mapped to joint order
            reflected = np.array([plant.get_joint_actuator(i).default_reflected_inertia()
                                  for i in plant.GetJointActuatorIndices()])
            rotor_inertia = B_u @ reflected
        D_r = diagonal("rotor_inertia", rotor_inertia, n)
        K_s = diagonal("stiffness", stiffness, n)
        B_r = diagonal("rotor_damping", rotor_damping, n, allow_zero=True)
        # the drive's limits, in joint order: the motor's torque K u (each actuator's effort limit) and,
        # over a PI velocity vendor, the velocity command (each joint's velocity limit)
        kind, vendor_system, vendor = make_vendor(per_joint_gains(vendor_settings(vendor), n))  # (one gain: all's)
        self.limits = drive_limits(plant, limits, kind)
        joint_effort = self.limits["effort"][np.argmax(np.abs(B_u), axis=1)]     # B_u: each joint's one actuator
        # the link plant: a copy without rotor inertia (the rotors are states of their own) and
        # without effort limits (its actuation input is the springs' torque, which Drake's plant
        # would clamp at the motors' limits); the plant given is left as it is
        plant = plant.Clone()
        for i in plant.GetJointActuatorIndices():
            plant.get_mutable_joint_actuator(i).set_default_rotor_inertia(0.0)
            plant.get_mutable_joint_actuator(i).set_effort_limit(np.inf)
        self.vendor_type = kind
        self.n = n
        self._K, self._K_s, self._D_r, self._B_r = K, K_s, D_r, B_r
        self._vendor_args = vendor

        # Rotor, eq. (72) second line: state [theta; theta'], input [u; q; q'].
        I, Z = np.eye(n), np.zeros((n, n))
        Dinv = np.diag(1.0 / D_r)
        A = np.block([[Z, I], [-Dinv @ np.diag(K_s), -Dinv @ np.diag(B_r)]])
        B = np.block([[Z, Z, Z], [Dinv @ np.diag(K), Dinv @ np.diag(K_s), Z]])
        C = np.block([[I, Z], [Z, I], [np.diag(K_s), Z]])
        D = np.block([[Z, Z, Z], [Z, Z, Z], [Z, -np.diag(K_s), Z]])

        builder = DiagramBuilder()
        builder.AddSystem(plant)
        plant.set_name("plant")
        self._plant = plant
        self._vendor = builder.AddNamedSystem("vendor", vendor_system)
        self._rotor = builder.AddNamedSystem("rotor", LinearSystem(A=A, B=B, C=C, D=D))
        rotor_in = builder.AddNamedSystem("rotor_inputs", Multiplexer(input_sizes=[n, 2 * n]))
        rotor_out = builder.AddNamedSystem("rotor_outputs", Demultiplexer([2 * n, n]))
        spring = builder.AddNamedSystem("spring_to_actuators", MatrixGain(np.linalg.inv(B_u)))
        voltage = self._vendor.GetOutputPort("voltage")
        if np.any(np.isfinite(joint_effort)):      # the motor's torque limit
            u_max = joint_effort / K
            torque_limit = builder.AddNamedSystem("torque_limit", Saturation(min_value=-u_max, max_value=u_max))
            builder.Connect(voltage, torque_limit.get_input_port())
            voltage = torque_limit.get_output_port()
        builder.Connect(voltage, rotor_in.get_input_port(0))
        builder.Connect(plant.get_state_output_port(), rotor_in.get_input_port(1))
        builder.Connect(rotor_in.get_output_port(), self._rotor.get_input_port())
        builder.Connect(self._rotor.get_output_port(), rotor_out.get_input_port())
        builder.Connect(rotor_out.get_output_port(0), self._vendor.GetInputPort("measured_state"))
        builder.Connect(rotor_out.get_output_port(1), spring.get_input_port())
        builder.Connect(spring.get_output_port(), plant.get_actuation_input_port())

        command = velocity_limit(builder, self._vendor, self.limits["velocity"])
        export_user_ports(builder, plant, self._vendor, task_frame, joint_sensors, command)
        builder.BuildInto(self)

    # -- parts -------------------------------------------------------------
    def plant(self):
        """The simulated link plant (rotor inertia 0; for regressors and tests)."""
        return self._plant

    def rotor(self):
        """The rotor LinearSystem (state [theta; theta'])."""
        return self._rotor

    def vendor(self):
        """The vendor system (tests only; a controller never sees it)."""
        return self._vendor

    # -- state -------------------------------------------------------------
    def gravity(self, q):
        """Paper g(q) (= minus Drake's gravity generalized force) at q."""
        ctx = self._plant.CreateDefaultContext()
        self._plant.SetPositions(ctx, np.asarray(q, float))
        return -self._plant.CalcGravityGeneralizedForces(ctx)

    def set_initial_state(self, context, q0, v0=None, *, preload=True, holding=False):
        r"""Put the link at (q0, v0), the rotor at :math:`\theta = q_0 +
        K_s^{-1} g(q_0)`, :math:`\dot\theta = v_0`, and the vendor's command
        integral at q0 (held voltage 0).

        With ``preload`` (default) the spring is deflected by the static
        amount that holds the link against gravity, so at rest (v0 = 0) the
        link starts in equilibrium: :math:`\ddot q(0) = 0`. The rotor is not
        in equilibrium (its spring pulls with g(q0) while the held voltage is
        0, as on the rigid robot where gravity is unbalanced at t = 0 too),
        so the vendor loop starts with the same transient as on the rigid
        robot. With ``preload=False`` the spring starts relaxed
        (:math:`\theta = q_0`) and the link starts to fall.

        ``context``: this diagram's context or the root context of a diagram
        containing it. ``holding`` (a vendor that already holds the robot, as
        on the rigid robot) is not modelled for flexible joints: ValueError.
        """
        preload = checked_flag("preload", preload)
        if checked_flag("holding", holding):
            raise ValueError("robot.start_holding is not supported with flexible joints")
        n = self.n
        q0 = finite_vector("q0", q0, n)
        v0 = np.zeros(n) if v0 is None else finite_vector("v0", v0, n)
        ctx = self._own(context)
        plant_context = self.GetMutableSubsystemContext(self._plant, ctx)
        self._plant.SetPositions(plant_context, q0)
        self._plant.SetVelocities(plant_context, v0)
        theta0 = q0 + (self.gravity(q0) / self._K_s if preload else 0.0)
        self.GetMutableSubsystemContext(self._rotor, ctx).SetContinuousState(
            np.concatenate([theta0, v0]))
        self._vendor.set_initial_command_position(
            self.GetMutableSubsystemContext(self._vendor, ctx), q0)

    def get_rotor_state(self, context):
        """[theta; theta'] from this diagram's or a root context."""
        ctx = self.GetSubsystemContext(self._rotor, self._own(context))
        return ctx.get_continuous_state_vector().CopyToVector()

    def _own(self, context):
        try:
            self.ValidateContext(context)
            return context
        except RuntimeError:
            return self.GetMyMutableContextFromRoot(context)

    def hidden_truth(self):
        """Vendor gains, motor gain and the drive's K_s, D_r, B_r (tests only)."""
        return dict(type=self.vendor_type, motor_gain=self._K.copy(), stiffness=self._K_s.copy(),
                    rotor_inertia=self._D_r.copy(), rotor_damping=self._B_r.copy(),
                    **self._vendor_args)


# ---------------------------------------------------------------------------
# Integration and sampled-data stability helpers
# ---------------------------------------------------------------------------
#: Largest omega_max * h (fastest mode times integration step) at which each
#: fixed-step explicit scheme is used by :func:`recommended_simulator_config`.
#: Measured, not textbook limits: runge_kutta5 is non-dissipative up to about
#: 1 (|R(i y)| = 1.0000 at y = 1, 1.003 at 1.5, 1.03 at 2: Drake's RK5 is
#: not stable on the imaginary axis beyond y ~ 1.2). runge_kutta3 alone is
#: stable up to sqrt(3), but its phase error destabilizes the lightly damped
#: spring mode inside the sampled vendor loop: in case (a) 2 steps per
#: 0.5 ms tick (y = 0.94) diverge in simulation, 3 (y = 0.63) are slightly
#: unstable in the linearized analysis, 4 or more are stable; hence 0.4.
EXPLICIT_STEP_LIMITS = {"runge_kutta5": 1.0, "runge_kutta3": 0.4}


def fastest_mode(K_s, D_r, plant=None, *, configurations=None, samples=256, seed=0):
    r"""The highest natural frequency (rad/s) of the spring/rotor/link system,

    .. math:: \omega_{max}^2 = \max_q \lambda_{max}\big(K_s^{1/2}
              (D_r^{-1} + M_0(q)^{-1}) K_s^{1/2}\big),

    the two inertias in series on each spring (the relative coordinate
    theta - q when K_s dominates gravity; at q = 0 it gives 3771.5 rad/s for
    case (a), the linearization's eigenvalues 3772).

    ``plant``: the link model (default: the package's arm3; its rotor
    inertia is ignored). ``configurations``: the q to take the max over
    (e.g. samples of the planned trajectory); by default q = 0, ``samples``
    uniformly random q in [-pi, pi]^n and a pattern-search refinement of the
    four worst, i.e. an estimate of the max over all configurations (the
    figures for arm3: docs/flexible_joints.md).
    """
    if plant is None:
        plant = load_plant(ARM3_SDF)
    n = plant.num_velocities()
    K_s = diagonal("K_s", K_s, n)
    D_r = diagonal("D_r", D_r, n)
    ctx = plant.CreateDefaultContext()
    for i in plant.GetJointActuatorIndices():
        plant.get_joint_actuator(i).SetRotorInertia(ctx, 0.0)
    sq = np.sqrt(K_s)

    def omega2(q):
        plant.SetPositions(ctx, q)
        W = sq[:, None] * (np.diag(1.0 / D_r) + np.linalg.inv(plant.CalcMassMatrix(ctx))) * sq[None, :]
        return float(np.max(np.linalg.eigvalsh(0.5 * (W + W.T))))

    if configurations is not None:
        return math.sqrt(max(omega2(np.asarray(q, float)) for q in configurations))
    rng = np.random.default_rng(seed)
    starts = [np.zeros(n)] + list(rng.uniform(-np.pi, np.pi, (samples, n)))
    values = [omega2(q) for q in starts]
    best = max(values)
    for i in np.argsort(values)[-4:]:
        q, value, step = starts[i].copy(), values[i], 0.5
        while step > 1e-4:
            improved = False
            for j in range(n):
                for sign in (1.0, -1.0):
                    trial = q.copy()
                    trial[j] += sign * step
                    v = omega2(trial)
                    if v > value:
                        q, value, improved = trial, v, True
            if not improved:
                step /= 2
        best = max(best, value)
    return math.sqrt(best)


def recommended_simulator_config(K_s, D_r, *, vendor_period=5e-4, plant=None,
                                 configurations=None, scheme="runge_kutta5"):
    """A fixed-step SimulatorConfig for a FlexibleJointRobot, from the
    measurements in this module's docstring: ``scheme`` with
    h = vendor_period / N, N the smallest integer with
    omega_max h <= EXPLICIT_STEP_LIMITS[scheme] (omega_max from
    :func:`fastest_mode` over ``configurations``, default: all), so every
    vendor tick is N whole steps. arm3, 0.5 ms vendor: 5 steps per tick for
    (a), 1 for (b); 0.05 ms vendor: 1 for (c), 5 for (d).

    This only makes the *integration* stable and accurate; whether the
    sampled-data system itself is stable is a property of the vendor period
    (see :func:`vendor_loop_spectral_radius`): with a 0.5 ms vendor the
    cases D_r / 2 at K_s = 1e6 and 1e8 x diag[6, 3, 1] diverge at any step.
    """
    if scheme not in EXPLICIT_STEP_LIMITS:
        raise ValueError(f"scheme must be one of {sorted(EXPLICIT_STEP_LIMITS)}, got {scheme!r}")
    if not vendor_period > 0:
        raise ValueError(f"vendor_period must be positive, got {vendor_period!r}")
    omega = fastest_mode(K_s, D_r, plant, configurations=configurations)
    N = max(1, math.ceil(omega * vendor_period / EXPLICIT_STEP_LIMITS[scheme] - 1e-9))
    return SimulatorConfig(integration_scheme=scheme, max_step_size=vendor_period / N,
                           use_error_control=False, target_realtime_rate=0.0,
                           publish_every_time_step=False)


def vendor_loop_spectral_radius(robot, q=None, *, eps=1e-6):
    r"""Spectral radius, per vendor tick, of the sampled-data loop (exact
    zero-order hold) of ``robot`` linearized at rest at the static-preload
    equilibrium q (default 0): vendor PI law eq. (78) at the vendor period
    acting on the continuous link/spring/rotor system, zero velocity command.

    The vendor's command integral (an eigenvalue 1 that a zero command does
    not excite) is left out, so a value > 1 means the closed loop diverges
    from that equilibrium whatever the integrator. Linearization of the link
    by central differences (step ``eps``) of the plant's time derivatives.
    Only for a ``pi_velocity`` vendor without command delay (a voltage limit
    is ignored).
    """
    truth = robot.hidden_truth()
    if truth["type"] != "pi_velocity" or truth.get("command_delay_steps", 0):
        raise ValueError("vendor_loop_spectral_radius handles a pi_velocity vendor without delay only")
    n = robot.n
    plant = robot.plant()
    q = np.zeros(n) if q is None else np.asarray(q, float)
    K_s = truth["stiffness"]
    h = robot.vendor().period
    KP, KI = robot.vendor().K_P, robot.vendor().K_I
    B_u_inv = np.linalg.inv(plant.MakeActuationMatrix())
    ctx = plant.CreateDefaultContext()
    port = plant.get_actuation_input_port()

    def f(x, tau):
        plant.SetPositionsAndVelocities(ctx, x)
        port.FixValue(ctx, B_u_inv @ tau)
        return plant.EvalTimeDerivatives(ctx).CopyToVector()

    x0 = np.concatenate([q, np.zeros(n)])
    tau0 = robot.gravity(q)                   # the preloaded spring holds the link
    A_x = np.column_stack([(f(x0 + e, tau0) - f(x0 - e, tau0)) / (2 * eps) for e in eps * np.eye(2 * n)])
    A_t = np.column_stack([(f(x0, tau0 + e) - f(x0, tau0 - e)) / (2 * eps) for e in eps * np.eye(n)])
    S = np.hstack([np.diag(K_s), np.zeros((n, n))])   # tau = K_s (theta - q) = S (x_r - x_l)
    rotor = robot.rotor()
    A_r, B_r = rotor.A(), rotor.B()
    A = np.block([[A_x - A_t @ S, A_t @ S],
                  [B_r[:, n:], A_r]])
    B = np.vstack([np.zeros((2 * n, n)), B_r[:, :n]])
    dt = DiscreteTimeApproximation(
        LinearSystem(A=A, B=B, C=np.eye(4 * n), D=np.zeros((4 * n, n))), h)
    L = np.hstack([np.zeros((n, 2 * n)), -np.diag(KI), -np.diag(KP)])   # u_k at q_c = q
    return float(np.max(np.abs(np.linalg.eigvals(dt.A() + dt.B() @ L))))
