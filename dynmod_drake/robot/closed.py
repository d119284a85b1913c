"""The closed-architecture robot: what a user of a commercial robot gets.

A Diagram holding the MultibodyPlant, the vendor's joint servo loop, the motor
gain K (u = armature voltage, torque = K u, eq. (3)) and the sensors. It
exports only the command input and the measurements; the vendor gains and K
stay inside (tests may read them through ``hidden_truth()`` to check
estimates, controllers never do).
"""
import inspect
import math
import numbers
import warnings
import weakref
from collections.abc import Mapping

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem, ValueProducer
from pydrake.symbolic import Variable, tanh
from pydrake.systems.primitives import (Demultiplexer, LinearSystem, MatrixGain, Multiplexer, Saturation,
                                        SymbolicVectorSystem)

from ..models import PlantKinematics, joint_names
from ..validation import (NON_NEGATIVE, POSITIVE, InputError, checked_flag, checked_numbers, finite_vector,
                          positive_scalar, shown)
from .vendor import PIDPositionVendor, PIVelocityVendor, _delay_block, fill_delays
from .vendor_sizing import size_vendor, vendor_stability


class TaskSpaceSensor(LeafSystem):
    """Task-space sensor (a camera in practice): the world position of a frame
    of the plant, read from the true plant state.

    .. pydrake_system::

        name: TaskSpaceSensor
        input_ports:
        - state
        output_ports:
        - x_measured
    """

    def __init__(self, plant, frame_name):
        super().__init__()
        self._kinematics = PlantKinematics(plant, frame_name)
        self._nq = plant.num_positions()
        self._state = self.DeclareVectorInputPort("state", plant.num_multibody_states())
        # the plant context the kinematics are computed in: a cache entry, one per Context
        self._scratch = self.DeclareCacheEntry(
            "plant_scratch", ValueProducer(allocate=lambda: AbstractValue.Make(self._kinematics.new_scratch()),
                                           calc=lambda context, value: None),
            prerequisites_of_calc={self.nothing_ticket()})
        self.DeclareVectorOutputPort("x_measured", 3, self._calc_x)

    def _calc_x(self, context, output):
        q = self._state.Eval(context)[: self._nq]
        output.SetFromVector(self._kinematics.position(q, self._scratch.Eval(context)))


VENDORS = {"pi_velocity": PIVelocityVendor, "pid_position": PIDPositionVendor}


#: the plants that are a simulated robot's (a system belongs to one diagram)
_SIMULATED = weakref.WeakSet()


def check_plant(plant, *, simulated=False, owned=False):
    """A TypeError unless ``plant`` is a finalized MultibodyPlant (what
    ``load_plant(model)`` returns); ``simulated`` (the plant a robot
    simulates): a ValueError if it is discrete (the robot's integrator and
    vendor step a continuous one); ``owned`` (the robot's diagram holds this
    very plant, not a copy): a ValueError if it is another robot's already."""
    if not isinstance(plant, MultibodyPlant) or not plant.is_finalized():
        what = "an unfinalized MultibodyPlant" if isinstance(plant, MultibodyPlant) else repr(plant)[:100]
        raise TypeError(f"plant must be a finalized MultibodyPlant (load_plant(model) makes one), got {what}")
    if simulated and plant.time_step() > 0:
        raise ValueError(f"plant must be continuous (load_plant(model), time_step 0): this one is discrete, "
                         f"time_step {plant.time_step():g} s (the robot's integrator steps it, and its vendor "
                         "loop runs at its own period)")
    if owned and plant in _SIMULATED:
        raise ValueError("plant is the plant of another robot already (a system belongs to one diagram): "
                         "load_plant(model) once for each robot")


def simulating(plant):
    """Record that a robot's diagram holds ``plant`` (after it was built)."""
    _SIMULATED.add(plant)


def make_vendor(vendor, **extra):
    """(type, the vendor system, its keyword arguments) from a dict with
    ``type`` and the vendor's keyword arguments (``extra``: more keyword
    arguments of the system, left out of the returned ones)."""
    args = dict(vendor)
    kind = args.pop("type", None)
    if kind not in VENDORS:
        raise ValueError(f"unknown vendor type {kind!r}; valid: {sorted(VENDORS)}")
    return kind, VENDORS[kind](**args, **extra), args


def plant_limits(plant):
    """The model's limits the simulated drive applies: the effort limit of
    each actuator (actuator order) and the velocity limit of each joint
    (velocity order; the symmetric part, min(-lower, upper)); inf where
    the model has none."""
    effort = np.array([plant.get_joint_actuator(i).effort_limit() for i in plant.GetJointActuatorIndices()])
    velocity = np.minimum(-np.asarray(plant.GetVelocityLowerLimits()), np.asarray(plant.GetVelocityUpperLimits()))
    return effort, velocity


def drive_limits(plant, limits, kind):
    """The limits a simulated drive applies (a robot's ``limits``): each
    actuator's effort limit (actuator order) and, over a PI velocity vendor
    (``kind``), each joint's velocity limit; inf where there is none, and
    everywhere without ``limits``."""
    n = plant.num_velocities()
    effort, velocity = plant_limits(plant) if limits else (np.full(n, np.inf), np.full(n, np.inf))
    return dict(effort=effort, velocity=velocity if kind == "pi_velocity" else np.full(n, np.inf))


def velocity_limit(builder, vendor, velocity):
    """The drive's speed limit: where ``velocity`` (per joint, from
    :func:`drive_limits`) is finite, a Saturation in front of the vendor's
    ``command``; returns its input port (the robot's command), else None."""
    if not np.any(np.isfinite(velocity)):
        return None
    saturation = builder.AddNamedSystem("velocity_limit", Saturation(min_value=-velocity, max_value=velocity))
    builder.Connect(saturation.get_output_port(), vendor.GetInputPort("command"))
    return saturation.get_input_port()


def motor_gains(motor_gain, n):
    """The motor gains K of n joints: n finite numbers > 0 (an InputError naming motor_gain)."""
    return np.asarray(checked_numbers("motor_gain", motor_gain, lengths=(n,), low=0.0, low_open=True), float)


def _configurations(plant, configurations):
    """``check_at`` as rows of q of the plant (one q, or rows of them), finite; else a ValueError
    (Drake's SetPositions of a q of another size ends the interpreter)."""
    n = plant.num_positions()
    try:
        q = np.array(configurations, dtype=float)
    except (TypeError, ValueError):
        q = None
    if q is None or q.ndim not in (1, 2) or q.size == 0 or q.shape[-1] != n or not np.all(np.isfinite(q)):
        raise InputError(f"check_at must be a configuration of the {n} joints, or rows of them, of finite numbers; "
                         f"got {shown(configurations)}")
    return np.atleast_2d(q)


def vendor_settings(vendor):
    """A vendor's settings as a dict of its own (a TypeError unless ``vendor`` is a mapping)."""
    if not isinstance(vendor, Mapping):
        raise TypeError(f"vendor must be a dict with 'type' ({' or '.join(map(repr, sorted(VENDORS)))}) and the "
                        f"vendor's settings, got {vendor!r}")
    return dict(vendor)


def per_joint_gains(vendor, n):
    """The vendor's settings with its gains K_P, K_I, K_D (those given) as n
    positive numbers each (one value: every joint's), checked."""
    args = dict(vendor)
    for name in ("K_P", "K_I", "K_D"):
        value = args.get(name)
        if value is not None and len(np.atleast_1d(value)):
            checked_numbers(f"vendor {name}", np.atleast_1d(value).tolist(), lengths=(1, n), **POSITIVE)
            args[name] = np.resize(np.asarray(value, float), n)        # one value: every joint's
    return args


class PeriodTooShort(ValueError):
    """A vendor period too short for its loop's growth per tick to be told from 1."""


class GainsTooSmall(ValueError):
    """Vendor gains too small for its loop's growth per tick to be told from 1."""


#: a real servo loop's period (s): the one a too short period is compared with (PeriodTooShort)
REAL_PERIOD = 5e-4


def sized_vendor(plant, vendor, motor_gain, configurations=None):
    """The vendor's keyword arguments with its gains: sized from the plant
    for ``vendor["bandwidth"]`` (Hz; :func:`~dynmod_drake.robot.vendor_sizing.size_vendor`,
    over the workspace), or the hand-given ones, checked on the plant at
    ``configurations`` (default: spread over the workspace; a ValueError
    naming the joints whose gains make the discrete loop unstable there,
    with the largest stable value). Returns (arguments, sizing report or None)."""
    args = vendor_settings(vendor)
    kind, period = args.get("type"), args.get("period", 5e-4)
    if kind not in VENDORS:
        raise ValueError(f"unknown vendor type {kind!r}; valid: {sorted(VENDORS)}")
    _check_vendor_settings(kind, args)
    positive_scalar("vendor period", period)
    if configurations is not None:          # (checked also where a bandwidth sizes the gains: not used there)
        configurations = _configurations(plant, configurations)
    n = plant.num_velocities()
    args = per_joint_gains(args, n)
    if args.get("bandwidth"):
        given = [k for k in ("K_P", "K_I", "K_D") if args.get(k) is not None and len(np.atleast_1d(args[k]))]
        if given:
            raise ValueError(f"vendor: give either bandwidth or the gains, not both (got bandwidth and {given})")
        gains, report = size_vendor(plant, kind=kind, bandwidth=float(args.pop("bandwidth")), period=period,
                                    motor_gain=motor_gain)
        args.update(gains)
        return args, report
    args.pop("bandwidth", None)
    check = vendor_stability(plant, args, motor_gain, configurations=configurations)
    if 1.0 <= check["radius"] < 1.0 + 1e-12:
        # growth 1 to rounding (every gain > 0: the loop decays, by less than the resolution per tick):
        # the period's if the same gains at a real servo loop's period are told from 1, else the gains'
        if period < REAL_PERIOD and vendor_stability(plant, dict(args, period=REAL_PERIOD), motor_gain,
                                                     configurations=configurations)["radius"] < 1.0 - 1e-12:
            raise PeriodTooShort(f"vendor period {period:g} s: the vendor loop's growth per tick rounds to 1 at so "
                                 "short a period (its decay per tick is below the floating-point resolution); give "
                                 f"the period of a real servo loop (most run at 0.1-1 ms; at {REAL_PERIOD:g} s these "
                                 "gains are told from 1)")
        gains = ", ".join(f"{k} {np.asarray(args[k]).tolist()}" for k in ("K_P", "K_I", "K_D") if k in args)
        raise GainsTooSmall(f"the vendor's {period * 1e3:g} ms loop does not decay within the floating-point "
                            f"resolution (growth per tick 1 to rounding): a gain too small to act in a tick ({gains})")
    if check["radius"] >= 1.0:
        names, first = joint_names(plant), "K_P" if kind == "pi_velocity" else "K_D"
        given = np.resize(np.asarray(args[first], float), len(names))
        joints = "; ".join(f"joint {names[i]!r}: {first} {given[i]:.4g}, the largest stable {factor * given[i]:.3g}"
                           for i, factor in check["unstable"])
        raise ValueError(f"the vendor's gains make its {period * 1e3:g} ms loop unstable for this model (growth "
                         f"{check['radius']:.3g} per tick): "
                         + (joints or f"all joints together (at most {check['margin']:.3g} times these gains)")
                         + " (with its other gains scaled alike and the motor gain as given)")
    return args, None


def _check_vendor_settings(kind, args):
    """A vendor's settings as a dict: known keys, a bandwidth that is a
    number of Hz (> 0; 0 or None: the gains are given), and the gains where
    there is no bandwidth; else a ValueError naming the setting."""
    allowed = (set(inspect.signature(VENDORS[kind].__init__).parameters) - {"self", "output_gain"}) \
        | {"type", "bandwidth"}
    unknown = sorted(set(args) - allowed)
    if unknown:
        raise ValueError(f"vendor: unknown settings {unknown} of a {kind} vendor; valid: {sorted(allowed)}")
    bandwidth = args.get("bandwidth")
    if bandwidth is not None and (isinstance(bandwidth, bool) or not isinstance(bandwidth, numbers.Real)
                                  or not (bandwidth == 0 or math.isfinite(bandwidth) and bandwidth > 0)):
        raise ValueError(f"vendor bandwidth must be a finite number of Hz > 0 (0 or none: the gains are given), "
                         f"got {bandwidth!r}")
    if not bandwidth:
        needed = ["K_D", "K_P", "K_I"] if kind == "pid_position" else ["K_P", "K_I"]
        missing = [k for k in needed if args.get(k) is None or not len(np.atleast_1d(args[k]))]
        if missing:
            raise ValueError(f"vendor: give its bandwidth (Hz: the gains sized from the model) or its gains "
                             f"{', '.join(needed)}; missing {', '.join(missing)}")


def export_user_ports(builder, plant, vendor, task_frame, joint_sensors=True, command=None):
    """Export what a user of the robot gets: the command input (the vendor's,
    or ``command``, an input port that feeds it), the joint sensors
    (``state_measured`` = [q; q'], and with ``joint_sensors`` also
    ``position_measured`` and ``velocity_measured``, split by a
    Demultiplexer), (with ``task_frame``) the task-space sensor and, with a
    voltage limit, the vendor's saturated ``voltage``."""
    n = plant.num_velocities()
    builder.ExportInput(vendor.GetInputPort("command") if command is None else command, "command")
    if joint_sensors:
        demux = builder.AddNamedSystem("joint_sensors", Demultiplexer([n, n]))
        builder.Connect(plant.get_state_output_port(), demux.get_input_port())
        builder.ExportOutput(demux.get_output_port(0), "position_measured")
        builder.ExportOutput(demux.get_output_port(1), "velocity_measured")
    builder.ExportOutput(plant.get_state_output_port(), "state_measured")
    if task_frame is not None:
        sensor = builder.AddNamedSystem("task_space_sensor", TaskSpaceSensor(plant, task_frame))
        builder.Connect(plant.get_state_output_port(), sensor.get_input_port())
        builder.ExportOutput(sensor.get_output_port(), "x_measured")
    if vendor.voltage_limit is not None:
        builder.ExportOutput(vendor.GetOutputPort("voltage"), "voltage")


class ClosedArchitectureRobot(Diagram):
    """Plant + vendor loop + motor gain + sensors, with only the user's ports.

    .. pydrake_system::

        name: ClosedArchitectureRobot
        input_ports:
        - command
        output_ports:
        - position_measured (with joint_sensors)
        - velocity_measured (with joint_sensors)
        - state_measured
        - x_measured (with task_frame)
        - voltage (with a voltage limit)

    ``command`` is the joint velocity command q_c' (vendor type
    ``pi_velocity``, eq. (6)) or the joint position command q_c (vendor type
    ``pid_position``, eq. (42)), held by the sender between outer ticks.

    Parameters
    ----------
    plant : a finalized continuous MultibodyPlant, not yet in a builder (the
        robot takes ownership).
    motor_gain : K, one entry per joint (default: 1, torque = u).
    vendor : dict with ``type`` ("pi_velocity" or "pid_position") and the
        vendor's keyword arguments (K_P, K_I[, K_D], period, ...), or with
        ``bandwidth`` (Hz) in place of the gains: gains sized from the
        plant's inertia over the workspace
        (:mod:`~dynmod_drake.robot.vendor_sizing`). Default: a PI velocity
        loop of 10 Hz at 0.5 ms. Hand-given gains that make the discrete
        loop unstable for the plant at ``check_at`` are refused (a
        ValueError naming the joints and the largest stable gain).
    check_at : the configurations (rows of q) at which hand-given vendor
        gains are checked (default: spread over the workspace; a scenario's
        run checks q0 and its desired trajectory).
    limits : the drive applies the model's limits, as a real arm's does
        (default True): each actuator's effort limit saturates its torque
        (the plant's own clamp of its actuation input), and over a PI
        velocity vendor each joint's velocity limit saturates its velocity
        command (a Saturation block, only where the model has finite
        limits). False: neither (the plant's actuators lose their effort
        limits).
    task_frame : name of the frame whose position is x, or None.
    coulomb : Coulomb friction levels D (one per joint) or None. The plant gets
        the friction torque -D tanh(q' / coulomb_smoothing), a smoothed
        D sgn(q') (paper Sec. VI), evaluated in C++ (SymbolicVectorSystem).
    joint_sensors : export ``position_measured`` and ``velocity_measured``
        (default True). ``state_measured`` = [q; q'] is always there; without
        the split the robot has one system less, which costs time at every
        integrator step (``dynmod bench``).
    """

    def __init__(self, plant, *, motor_gain=None, vendor=None, task_frame=None, coulomb=None,
                 coulomb_smoothing=0.01, joint_sensors=True, limits=True, check_at=None):
        super().__init__()
        check_plant(plant, simulated=True, owned=True)
        joint_sensors, limits = checked_flag("joint_sensors", joint_sensors), checked_flag("limits", limits)
        n = plant.num_velocities()
        K = np.ones(n) if motor_gain is None else motor_gains(motor_gain, n)
        B_u = plant.MakeActuationMatrix()
        if B_u.shape != (n, n):
            raise ValueError("ClosedArchitectureRobot needs one actuator per joint")
        vendor, self.vendor_sizing = sized_vendor(
            plant, dict(type="pi_velocity", bandwidth=10.0) if vendor is None else vendor, K, check_at)
        # Motor: torque = K u, mapped from joints to actuators (B_u^-1), applied by the vendor
        # system to its voltage (its ``torque`` output; one system fewer at every integrator step).
        kind, vendor_system, self._vendor_args = make_vendor(vendor, output_gain=np.linalg.solve(B_u, np.diag(K)))
        coulomb_levels = None           # (checked before the plant is changed: limits=False below)
        if coulomb is not None:
            coulomb_levels = np.asarray(checked_numbers("coulomb", coulomb, lengths=(n,), **NON_NEGATIVE), float)
            positive_scalar("coulomb_smoothing", coulomb_smoothing)
        self.vendor_type = kind
        self.n = n
        self._K = K

        builder = DiagramBuilder()
        builder.AddSystem(plant)
        plant.set_name("plant")
        self._plant = plant
        self._vendor = builder.AddNamedSystem("vendor", vendor_system)
        self.limits = drive_limits(plant, limits, kind)
        # the drive's torque limit, per actuator: Drake's plant clamps its actuation input at each
        # actuator's effort limit itself, so without limits the actuators have none
        if not limits:
            for i in plant.GetJointActuatorIndices():
                plant.get_mutable_joint_actuator(i).set_effort_limit(np.inf)
        builder.Connect(self._vendor.GetOutputPort("torque"), plant.get_actuation_input_port())
        command = velocity_limit(builder, self._vendor, self.limits["velocity"])
        builder.Connect(plant.get_state_output_port(), self._vendor.GetInputPort("measured_state"))
        self._coulomb = D = coulomb_levels
        if D is not None:
            x = [Variable(f"x{i}") for i in range(2 * n)]
            unused = Variable("unused")    # SymbolicVectorSystem needs a state; it stays 0
            friction = builder.AddNamedSystem("coulomb_friction", SymbolicVectorSystem(
                state=[unused], dynamics=[0.0 * unused], input=x,
                output=[-D[i] * tanh(x[n + i] / coulomb_smoothing) for i in range(n)]))
            builder.Connect(plant.get_state_output_port(), friction.get_input_port())
            builder.Connect(friction.get_output_port(), plant.get_applied_generalized_force_input_port())
        export_user_ports(builder, plant, self._vendor, task_frame, joint_sensors, command)
        builder.BuildInto(self)
        simulating(plant)

    def plant(self):
        """The simulated plant (for building regressors and for tests)."""
        return self._plant

    def set_initial_state(self, context, q0, v0=None, *, holding=False):
        """Put the plant at (q0, v0) and the vendor's command integral at q0.

        With ``holding`` the robot was at rest at q0 under its own vendor loop
        before t = 0, as a real robot is when an experiment starts: the
        vendor's integral and held voltage are those that hold q0 against
        gravity (K u0 = g(q0), from the plant's own gravity; at rest the
        smoothed Coulomb friction is 0), so q''(0) = 0. (A PI velocity
        vendor's own integral then starts at q0 + K_I^-1 u0.) It needs v0 = 0;
        a voltage limit below |u0| is warned about (the robot cannot hold q0
        and starts to sag). Without it (default) the integral and the held
        voltage start at 0 and gravity is unbalanced at t = 0."""
        q0 = finite_vector("q0", q0, self.n)
        v0 = np.zeros(self.n) if v0 is None else finite_vector("v0", v0, self.n)
        if checked_flag("holding", holding) and np.any(v0 != 0):
            raise ValueError("holding starts the robot at rest: v0 must be 0")
        plant_context = self.GetMutableSubsystemContext(self._plant, context)
        self._plant.SetPositions(plant_context, q0)
        self._plant.SetVelocities(plant_context, v0)
        u0 = None
        if holding:
            # Gravity enters the plant as the generalized force tau_g = -g(q).
            u0 = -self._plant.CalcGravityGeneralizedForces(plant_context) / self._K
            limit = self._vendor.voltage_limit
            if limit is not None and np.any(np.abs(u0) > limit):
                joints = np.nonzero(np.abs(u0) > limit)[0].tolist()
                warnings.warn(f"the voltage that holds q0 against gravity, {np.round(u0, 3).tolist()}, "
                              f"exceeds the vendor's voltage limit on joints {joints}: the robot cannot "
                              "hold q0 and starts to sag", RuntimeWarning, stacklevel=2)
        self._vendor.set_initial_command_position(
            self.GetMutableSubsystemContext(self._vendor, context), q0, holding_voltage=u0)

    def hidden_truth(self):
        """The vendor gains and motor gain, for tests and Lyapunov checks only."""
        return dict(type=self.vendor_type, motor_gain=self._K.copy(), coulomb=self._coulomb,
                    **self._vendor_args)


class IdealInnerLoopRobot(Diagram):
    """The "fast enough inner loop" of the paper's introduction, made exact:
    the joints follow the position reference of a PID position vendor's
    servoj-like interpolation with no dynamics at all, q = r, q' = r'.

    .. pydrake_system::

        name: IdealInnerLoopRobot
        input_ports:
        - command
        output_ports:
        - position_measured
        - velocity_measured
        - state_measured
        - x_measured

    r is built exactly as in ``PIDPositionVendor(velocity_reference=
    "interpolate")``: r' = (c_k - c_{k-N}) / T_c, r_{k+1} = r_k + h r'_k
    (N = T_c / h), from the same C++ primitives, with the same optional
    command delay. ``position_measured`` is r; ``velocity_measured`` is r'
    computed from the command input directly (between vendor ticks it is the
    slope of the next tick; with a command held by the outer loop it equals
    the vendor's r' at every tick). A conventional kinematic controller on
    this robot shows the error its own sampling leaves when the inner loop is
    perfect (an analysis tool: there is no plant to control, and the result
    is a reference point, not a bound on what a compensation can reach).

    Parameters
    ----------
    plant : finalized MultibodyPlant of the robot (for the task-space sensor
        and the joint count; it is not simulated).
    period : vendor period h; command_period : T_c.
    command_delay_steps : the vendor's command delay (vendor ticks).
    task_frame : name of the frame whose position is x, or None.
    """

    def __init__(self, plant, *, period, command_period, command_delay_steps=0, task_frame=None):
        super().__init__()
        check_plant(plant)
        n = self.n = plant.num_velocities()
        h, Tc = float(period), float(command_period)
        N = int(round(Tc / h))
        if not (h > 0 and N >= 1 and abs(Tc / h - N) <= 1e-9 * max(1.0, Tc / h)):
            raise ValueError(f"command_period ({Tc!r}) must be a positive integer multiple of period ({h!r})")
        self._plant = plant
        builder = DiagramBuilder()
        I = np.eye(n)
        delay = self._delay = _delay_block(builder, "interpolation_delay", period=h, ticks=N, n=n)
        self._command_delay = None
        if int(command_delay_steps) != command_delay_steps or command_delay_steps < 0:
            raise ValueError(f"command_delay_steps must be a non-negative integer, got {command_delay_steps!r}")
        if command_delay_steps:
            self._command_delay = _delay_block(builder, "command_delay", period=h,
                                               ticks=int(command_delay_steps), n=n)
        pair = builder.AddNamedSystem("command_pair", Multiplexer([n, n]))
        rate = builder.AddNamedSystem("reference_rate", MatrixGain(np.hstack([I, -I]) / Tc))
        self._integrator = builder.AddNamedSystem("interpolator", LinearSystem(
            A=I, B=h * I, C=I, D=np.zeros((n, n)), time_period=h))
        state = builder.AddNamedSystem("state", Multiplexer([n, n]))
        if self._command_delay is None:
            command = builder.ExportInput(delay.get_input_port(), "command")
            builder.ConnectInput(command, pair.get_input_port(0))
        else:
            builder.ExportInput(self._command_delay.get_input_port(), "command")
            builder.Connect(self._command_delay.get_output_port(), delay.get_input_port())
            builder.Connect(self._command_delay.get_output_port(), pair.get_input_port(0))
        builder.Connect(delay.get_output_port(), pair.get_input_port(1))
        builder.Connect(pair.get_output_port(), rate.get_input_port())
        builder.Connect(rate.get_output_port(), self._integrator.get_input_port())
        builder.Connect(self._integrator.get_output_port(), state.get_input_port(0))
        builder.Connect(rate.get_output_port(), state.get_input_port(1))
        builder.ExportOutput(self._integrator.get_output_port(), "position_measured")
        builder.ExportOutput(rate.get_output_port(), "velocity_measured")
        builder.ExportOutput(state.get_output_port(), "state_measured")
        if task_frame is not None:
            sensor = builder.AddNamedSystem("task_space_sensor", TaskSpaceSensor(plant, task_frame))
            builder.Connect(state.get_output_port(), sensor.get_input_port())
            builder.ExportOutput(sensor.get_output_port(), "x_measured")
        builder.BuildInto(self)

    def plant(self):
        """The robot's model (not simulated)."""
        return self._plant

    def set_initial_state(self, context, q0, v0=None, *, holding=False):
        """Start at rest at q0: the reference and every delayed command at q0.
        (``holding`` changes nothing: without dynamics there is no load to hold.)"""
        checked_flag("holding", holding)
        q0 = finite_vector("q0", q0, self.n)
        if v0 is not None and np.any(finite_vector("v0", v0, self.n) != 0):
            raise ValueError("the ideal inner loop starts at rest (its velocity is r')")
        self.GetMutableSubsystemContext(self._integrator, context).SetDiscreteState(q0)
        fill_delays(self, context, (self._delay, self._command_delay), q0)
