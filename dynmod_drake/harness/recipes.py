"""Recipes: a Scenario's closed robot and its outer-loop controller, connected
in one DiagramBuilder. :func:`build` returns a ``Built`` with the diagram, the
robot (for setting the initial state), the controller and the SignalLog of
the signals the experiment plots (:mod:`dynmod_drake.harness.recording`: a
system of the diagram that keeps its samples in the Context and stops a run
that diverges).

Every controller of the paper (``Scenario.controller``) is one
:class:`~dynmod_drake.control.controller.OuterLoopController`; a recipe adds
its systems straight into the robot's builder
(:class:`~dynmod_drake.control.controller.OuterLoop`, the same construction
without the Diagram around it), because a nested Diagram costs time at every
integrator step (``dynmod bench``, ``diagram_level_us_per_step``); a run gives the
same log bit for bit either way (tests/test_controller_forms.py):

* ``joint_direct``: joint-space direct adaptive control, Sec. IV-A
  (eq. (60) with (23), (12), (25), (16), (17));
* ``joint_composite``, ``joint_composite_cf``: the same with composite
  adaptation (eqs. 61-67) and CF composite adaptation with time-varying gains
  (after eq. 70), Sec. IV-B;
* ``filter_regulation``, ``observer_regulation``, ``observer_tracking``:
  the task-space loops of Sec. III-A to III-C.

With ``kinematic_baseline: true`` the vendor gets q_r' only (or q_r, over a
PID position vendor). Every controller runs over either vendor type: with a
``pid_position`` vendor the dynamic loop takes the form of Sec. III-D
(eqs. 43-52), e.g. ``taskspace_pid`` is ``filter_regulation`` over a PID
position vendor and ``joint_pid`` is ``joint_direct`` over one.
"""
import copy
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from ..control.controller import CONTROLLERS, TASK_CONTROLLERS, OuterLoop, OuterLoopController, controller_arguments
from ..robot.flexible import FlexibleJointRobot
from ..models import RobotModel, load_model, load_plant, model_packages, scaled_model
from ..robot.faults import CommandFaults, JointSensorFaults, SampleDelay, TaskSensorFaults, add_point_mass
from .recording import SignalLog, add_signal_log
from ..robot.closed import ClosedArchitectureRobot, IdealInnerLoopRobot
from ..validation import per_joint
from .scenarios import validate


@dataclass
class Built:
    diagram: object
    robot: object                                 # ClosedArchitectureRobot (or flexible, ideal)
    controller: object                            # OuterLoop (or OuterLoopController, nested)
    signals: SignalLog                            # the logged signals, per Context: signals.log(context)

    @property
    def dynamic_loop(self):
        return self.controller.dynamic_loop

    @property
    def schedule(self):
        return self.controller.schedule


def vendor_arguments(cfg, n, outer_period):
    """Keyword arguments of the vendor system from a VendorConfig (with
    ``bandwidth`` in place of the gains when they are sized from the model)."""
    gains = (dict(bandwidth=cfg.bandwidth) if cfg.bandwidth else
             dict(K_P=per_joint("vendor.K_P", cfg.K_P, n), K_I=per_joint("vendor.K_I", cfg.K_I, n)))
    args = dict(type=cfg.type, period=cfg.period, **gains,
                command_delay_steps=cfg.command_delay_steps,
                voltage_limit=per_joint("vendor.voltage_limit", cfg.voltage_limit, n)
                if cfg.voltage_limit else None)
    if cfg.type == "pid_position":
        if not cfg.bandwidth:
            args["K_D"] = per_joint("vendor.K_D", cfg.K_D, n)
        args["velocity_reference"] = cfg.velocity_reference
        if cfg.velocity_reference == "interpolate":
            args["command_period"] = cfg.command_period or outer_period
    return args


def run_configurations(scn, samples=40):
    """The joint positions a run of ``scn`` is meant to visit: q0 and, for a
    joint-space controller, its desired trajectory over one period (or
    10 s): where hand-given vendor gains must keep the vendor loop stable."""
    rows = [np.asarray(scn.q0, float)]
    if scn.controller not in TASK_CONTROLLERS and scn.desired.size == len(scn.q0):
        span = scn.desired.period() or 10.0
        rows += [scn.desired(t)[0] for t in np.linspace(0.0, span, samples, endpoint=False)]
    return np.array(rows)


def add_robot(builder, scn, outer_period, *, task_sensor=False, checked=False):
    """Add the closed-architecture robot of a scenario to ``builder``; with
    ``task_sensor`` it carries the task-space sensor (x_measured) of the
    scenario's task frame (left out otherwise: every system in the diagram
    costs time at each integrator step). For the same reason the split
    joint sensors (position_measured, velocity_measured) are left out: the
    controller reads state_measured. The scenario is checked first
    (``scenarios.validate``: what the loader checks), unless ``checked``."""
    if not checked:
        validate(scn, resolved=True)
    plant, info = load_model(RobotModel.from_config(scn.robot))
    n = plant.num_velocities()
    task_frame = (scn.robot.task_frame or None) if task_sensor else None
    motor_gain = per_joint("robot.motor_gain", scn.robot.motor_gain, n)
    vendor = vendor_arguments(scn.robot.vendor, n, outer_period)
    flex = scn.robot.flexible
    if scn.robot.ideal_inner_loop:
        # no plant dynamics: the motor gain, the friction, the vendor's gains and voltage limit are not used
        robot = IdealInnerLoopRobot(plant, period=vendor["period"], command_period=vendor["command_period"],
                                    command_delay_steps=vendor["command_delay_steps"], task_frame=task_frame)
    elif flex.stiffness:
        reflected = np.array([plant.get_joint_actuator(i).default_reflected_inertia()
                              for i in plant.GetJointActuatorIndices()])
        rotor_inertia = flex.rotor_inertia_scale * (plant.MakeActuationMatrix() @ reflected)
        robot = FlexibleJointRobot(
            plant, motor_gain=motor_gain, vendor=vendor, task_frame=task_frame,
            stiffness=per_joint("robot.flexible.stiffness", flex.stiffness, n),
            rotor_damping=per_joint("robot.flexible.rotor_damping", flex.rotor_damping or [0.0], n),
            rotor_inertia=rotor_inertia, joint_sensors=False, limits=scn.robot.limits)
    else:
        robot = ClosedArchitectureRobot(
            plant, motor_gain=motor_gain, vendor=vendor, task_frame=task_frame,
            coulomb=per_joint("robot.coulomb", scn.robot.coulomb, n) if scn.robot.coulomb else None,
            coulomb_smoothing=scn.robot.coulomb_smoothing, joint_sensors=False, limits=scn.robot.limits,
            check_at=run_configurations(scn))
    robot.model_info = info             # what loading the model did beyond the file (the run's metrics)
    builder.AddNamedSystem("robot", robot)
    return robot



LOG_PERIOD = 0.02    # the signals are logged at the outer period, or every 20 ms if that is slower


def controller_model(scn):
    """The plant of the scenario's model file as the outer loop knows it (for
    its regressor and, with known kinematics, its J and x): a plant of its
    own, never the simulated robot's."""
    return load_plant(RobotModel.from_config(scn.robot))


def build(scn, *, nested=False):
    """The scenario's robot and controller, connected; the SignalLog records
    the controller's outputs (error, the desired trajectory, the estimates)
    and the measured state (and x in task space). The controller's systems
    are added to the diagram itself (:class:`OuterLoop`), or with ``nested``
    as one :class:`OuterLoopController` Diagram named "controller" (the same
    run, one Diagram level slower). The scenario is checked first, as
    the loader checks a file."""
    validate(scn, resolved=True)
    builder = DiagramBuilder()
    task = scn.controller in TASK_CONTROLLERS
    robot = add_robot(builder, scn, scn.schedule.period, task_sensor=task, checked=True)
    faults = scn.faults if scn.faults.any() else None
    # the SignalLog checks the scenario's divergence limit at its samples (no ErrorMonitor in the diagram)
    arguments = fault_controller_arguments(scn) if faults else controller_arguments(scn, error_limit=None)
    controller = (builder.AddNamedSystem("controller", OuterLoopController(**arguments)) if nested
                  else OuterLoop(builder=builder, **arguments))
    if controller.n != robot.n:
        raise ValueError(f"the controller's model has {controller.n} joints, the robot {robot.n}")
    state = robot.GetOutputPort("state_measured")
    sensed = fault_blocks(builder, scn, robot, controller) if faults else {}
    controller.connect_input(builder, "state_measured", sensed.get("state", state))
    if task:
        controller.connect_input(builder, "x_measured", sensed.get("x", robot.GetOutputPort("x_measured")))
    if "command" in sensed:
        builder.Connect(controller.GetOutputPort("command"), sensed["command"][0])
        builder.Connect(sensed["command"][1], robot.GetInputPort("command"))
    else:
        builder.Connect(controller.GetOutputPort("command"), robot.GetInputPort("command"))
    ports = {name: controller.GetOutputPort(name) for name in controller.log_outputs()}
    ports["state"] = state
    if scn.robot.vendor.voltage_limit and not scn.robot.ideal_inner_loop:   # the saturated u, for the metrics
        ports["voltage"] = robot.GetOutputPort("voltage")
    if task:
        ports["x"] = robot.GetOutputPort("x_measured")
    signals = add_signal_log(builder, ports, period=min(scn.schedule.period, LOG_PERIOD),
                             limit=scn.divergence_limit, splitters=controller.log_splitters)
    return Built(diagram=builder.Build(), robot=robot, controller=controller, signals=signals)


def fault_controller_arguments(scn):
    """The OuterLoopController's arguments for a scenario with faults: its own model
    (``faults.controller_model``, masses and inertias x
    ``faults.controller_mass_scale``, lengths x ``controller_length_scale``:
    the regressor's structure and, with known kinematics, J and x; the
    adaptive parameters' true values are never read) and missed ticks."""
    f = scn.faults
    own = scn
    scaled = f.controller_mass_scale != 1.0 or f.controller_length_scale != 1.0
    if f.controller_model or scaled:
        own = copy.deepcopy(scn)
        own.robot.model = f.controller_model or scn.robot.model
        if scaled:      # the copy is written elsewhere: its package:// URIs resolve as the original's
            own.robot.packages = model_packages(RobotModel.from_config(own.robot))
            own.robot.model = str(scaled_model(own.robot.model, f.controller_mass_scale,
                                               f.controller_length_scale))
    options = dict(error_limit=None)
    if f.missed_tick_probability:
        options.update(missed_tick_probability=f.missed_tick_probability, missed_seed=f.seed)
    return controller_arguments(own, **options)


def fault_blocks(builder, scn, robot, controller):
    """Add the sensor and command fault blocks of ``scn.faults``
    (dynmod_drake/robot/faults.py) that are on; returns the ports that
    replace the robot's: "state" and "x" (outputs), "command" (the
    block's input and output)."""
    f, n = scn.faults, robot.n
    h = scn.robot.vendor.period
    sample = f.sample_period or h
    out = {}
    if f.joint_position_noise or f.joint_velocity_noise or f.encoder_quantization:
        block = builder.AddNamedSystem("joint_sensor_faults", JointSensorFaults(
            n, sample_period=sample, position_noise=f.joint_position_noise,
            velocity_noise=f.joint_velocity_noise, quantization=f.encoder_quantization, seed=f.seed))
        builder.Connect(robot.GetOutputPort("state_measured"), block.get_input_port())
        out["state"] = block.get_output_port()
    if scn.controller in TASK_CONTROLLERS:
        x = robot.GetOutputPort("x_measured")
        if f.task_noise:
            block = builder.AddNamedSystem("task_sensor_faults", TaskSensorFaults(
                3, sample_period=sample, noise=f.task_noise, seed=f.seed))
            builder.Connect(x, block.get_input_port())
            x = block.get_output_port()
        if f.task_delay:
            steps = round(f.task_delay / sample)        # a whole number >= 1 (validate)
            block = builder.AddNamedSystem("task_delay", SampleDelay(3, period=sample, steps=steps))
            builder.Connect(x, block.get_input_port())
            x = block.get_output_port()
        out["x"] = x
    if f.drop_probability or f.command_delay_max:
        schedule = controller.schedule       # command_delay_max is below its shortest period (validate)
        block = builder.AddNamedSystem("command_faults", CommandFaults(
            n, sample_period=h if f.command_delay_max else schedule.event_period, offset=h / 2,
            drop_probability=f.drop_probability, burst=f.drop_burst, delay_max=f.command_delay_max,
            seed=f.seed))
        out["command"] = (block.get_input_port(), block.get_output_port())
    return out


def apply_payload(scn, built, context):
    """Add ``faults.payload_mass`` to the payload body (default: the body of
    the task frame) in the root ``context``: a point mass at the task frame
    (or at the body's origin for another body)."""
    f = scn.faults
    plant = built.robot.plant()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    if f.payload_body:
        body, p = plant.GetBodyByName(f.payload_body), np.zeros(3)
    else:
        frame = plant.GetFrameByName(scn.robot.task_frame)
        body, p = frame.body(), frame.CalcPoseInBodyFrame(plant_context).translation()
    add_point_mass(plant, plant_context, body, f.payload_mass, p)


ERROR_KIND = {name: "task" if name in TASK_CONTROLLERS else "joint" for name in CONTROLLERS}
