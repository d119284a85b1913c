"""Recipes: one function per controller family, wiring the blocks in a
DiagramBuilder from a Scenario. Each returns a ``Built`` with the diagram, the
robot (for setting the initial state) and the loggers of the signals the
experiment plots.

Registered recipes (``Scenario.controller``):

* ``joint_direct``: joint-space direct adaptive control, Sec. IV-A
  (eq. (60) with (23), (12), (25), (16), (17)); with
  ``kinematic_baseline: true`` the vendor gets q_r' only.
"""
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LogVectorOutput, ZeroOrderHold

from .dynamic import DivergedError, DynamicLoop
from .kinematic import JointReference
from .models import load_plant
from .regressors import DynamicRegressor
from .robot import ClosedArchitectureRobot


class DivergenceMonitor(LeafSystem):
    """Stops a run (raises DivergedError) when the tracking error is not
    finite or its norm exceeds ``limit``; checked every ``period``.

    .. pydrake_system::

        name: DivergenceMonitor
        input_ports:
        - error
    """

    def __init__(self, *, size, period, limit):
        super().__init__()
        self._limit = float(limit)
        self._error = self.DeclareVectorInputPort("error", size)
        self.DeclarePeriodicPublishEvent(period_sec=period, offset_sec=0.0, publish=self._check)

    def _check(self, context):
        e = self._error.Eval(context)
        if not np.all(np.isfinite(e)):
            raise DivergedError(context.get_time(), "non-finite tracking error")
        if np.linalg.norm(e) > self._limit:
            raise DivergedError(context.get_time(),
                                f"|error| = {np.linalg.norm(e):.3g} > limit {self._limit:g}")


@dataclass
class Built:
    diagram: object
    robot: ClosedArchitectureRobot
    logs: dict = field(default_factory=dict)      # name -> VectorLogSink
    controller: object = None                     # the DynamicLoop, if any
    regressor: object = None
    period: float = 0.0


def _per_joint(values, n, name):
    v = np.asarray(values, float).ravel()
    if v.size == 1:
        v = np.full(n, v[0])
    if v.shape != (n,):
        raise ValueError(f"{name} must have 1 or {n} entries, got {list(values)}")
    return v


def vendor_arguments(cfg, n, outer_period):
    """Keyword arguments of the vendor system from a VendorConfig."""
    args = dict(type=cfg.type, period=cfg.period,
                K_P=_per_joint(cfg.K_P, n, "vendor.K_P"),
                K_I=_per_joint(cfg.K_I, n, "vendor.K_I"),
                command_delay_steps=cfg.command_delay_steps,
                voltage_limit=_per_joint(cfg.voltage_limit, n, "vendor.voltage_limit")
                if cfg.voltage_limit else None)
    if cfg.type == "pid_position":
        args["K_D"] = _per_joint(cfg.K_D, n, "vendor.K_D")
        args["velocity_reference"] = cfg.velocity_reference
        if cfg.velocity_reference == "interpolate":
            args["command_period"] = cfg.command_period or outer_period
    elif cfg.K_D:
        raise ValueError("vendor.K_D is only used by a pid_position vendor")
    return args


def add_robot(builder, scn, outer_period):
    """Add the closed-architecture robot of a scenario to ``builder``."""
    plant = load_plant(scn.robot.model)
    n = plant.num_velocities()
    robot = ClosedArchitectureRobot(
        plant, motor_gain=_per_joint(scn.robot.motor_gain, n, "robot.motor_gain"),
        vendor=vendor_arguments(scn.robot.vendor, n, outer_period),
        task_frame=scn.robot.task_frame or None)
    builder.AddNamedSystem("robot", robot)
    if len(scn.q0) != n:
        raise ValueError(f"q0 must have {n} entries for {scn.robot.model}, got {len(scn.q0)}")
    return robot


def joint_direct(scn):
    """Joint-space direct adaptive outer loop (paper Sec. IV-A) or its
    kinematic baseline."""
    g = scn.gains
    T = g.period
    if scn.robot.vendor.type != "pi_velocity":
        raise ValueError("joint_direct needs a pi_velocity vendor")
    builder = DiagramBuilder()
    robot = add_robot(builder, scn, T)
    n = robot.n
    state = robot.GetOutputPort("state_measured")
    ref = builder.AddNamedSystem("kinematic_loop", JointReference(
        n=n, alpha_bar=g.alpha_bar, trajectory=scn.desired))
    builder.Connect(state, ref.GetInputPort("state"))
    built = Built(diagram=None, robot=robot, period=T)
    if scn.kinematic_baseline:
        hold = builder.AddNamedSystem("kinematic_baseline", ZeroOrderHold(T, n))
        builder.Connect(ref.GetOutputPort("q_r_dot"), hold.get_input_port())
        builder.Connect(hold.get_output_port(), robot.GetInputPort("command"))
    else:
        # The controller's own model: same file, a separate plant (it reads the
        # structure, never the simulated robot's state or its true parameters).
        regressor = DynamicRegressor(load_plant(scn.robot.model))
        dyn = builder.AddNamedSystem("dynamic_loop", DynamicLoop(
            regressor=regressor, period=T, Lambda=g.Lambda, Gamma_d=g.Gamma_d,
            Lambda_I=g.Lambda_I, q0=scn.q0, w0=_per_joint(g.w0, n, "gains.w0"),
            w_I0=_per_joint(g.w_I0, n, "gains.w_I0"), w_I_floor=g.w_I_floor))
        builder.Connect(state, dyn.GetInputPort("state"))
        builder.Connect(ref.GetOutputPort("q_r_dot"), dyn.GetInputPort("q_r_dot"))
        builder.Connect(ref.GetOutputPort("q_r_ddot"), dyn.GetInputPort("q_r_ddot"))
        builder.Connect(dyn.GetOutputPort("velocity_command"), robot.GetInputPort("command"))
        for name in ("q_c", "q_r", "w_hat", "w_I_hat", "a_d_hat", "tau_hat"):
            built.logs[name] = LogVectorOutput(dyn.GetOutputPort(name), builder, T)
        built.controller, built.regressor = dyn, regressor
    monitor = builder.AddNamedSystem("divergence_monitor", DivergenceMonitor(
        size=n, period=T, limit=scn.divergence_limit))
    builder.Connect(ref.GetOutputPort("error"), monitor.get_input_port())
    built.logs["error"] = LogVectorOutput(ref.GetOutputPort("error"), builder, T)
    built.logs["q_d"] = LogVectorOutput(ref.GetOutputPort("q_d"), builder, T)
    built.logs["state"] = LogVectorOutput(state, builder, T)
    built.diagram = builder.Build()
    return built


RECIPES = {"joint_direct": joint_direct}
ERROR_KIND = {"joint_direct": "joint"}
