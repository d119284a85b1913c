"""The outer-loop controller as one Drake Diagram, for any robot that takes a
joint velocity or position command (paper Secs. III-IV, VI).

:class:`OuterLoopController` holds the kinematic loop (eq. (60), or the
task-space loops with the filter eq. (7) or the observer eq. (21)), the
dynamic loop (eqs. (11)/(23) with the laws (15)-(17), (24)-(25); (48)-(52)
over a PID position vendor), or for the conventional kinematic controller
the sampled q_r' / q_r, and the desired trajectory. Its ports are the same for
every variant: ``state_measured`` = [q; q'] in (and ``x_measured`` for the
task-space variants), ``command`` out. Connect it to a simulated robot
(``ClosedArchitectureRobot``), to another simulator or to a driver.

Every piece of state it changes is in its Context (discrete state); its
blocks take their initial state from the measured state at initialization,
so the controller starts wherever the robot is.

:class:`OuterLoop` is the same systems added straight into a builder of
yours, without a Diagram of their own (one construction, two packagings,
the same run bit for bit): a nested Diagram costs time at each integrator
step (``dynmod bench``, ``diagram_level_us_per_step``), which the project's
own runs (``harness.recipes``) do without.
"""
import dataclasses
import math

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem, System

from .baselines import KinematicCommand
from .composite import Composite
from .config import BASELINE_Q_R, KINEMATICS, TASK_FEEDBACK, VENDORS, DiagnosticsConfig, Gains, LawConfig, ScheduleConfig
from .dynamic import OUTER_GAINS, PID_GAINS, DiagnosticDynamicLoop, DynamicLoop
from .references import AdaptiveJacobian, FilterReference, KnownKinematics, ObserverReference
from .kinematics import Arm3Kinematics
from ..models import PlantKinematics, RobotModel, load_plant
from .observers import AdaptiveFilter, TaskSpaceObserver, filter_sampled_data_check, sampled_data_check
from .regressors import DynamicRegressor
from .schedule import SampledBlock, TickSchedule
from .trajectories import Sinusoid, desired_source
from ..validation import (DivergedError, check_diagnostics, check_gains, check_kinematics, check_law,
                          check_observer_gains, check_run_choices, check_schedule, check_sinusoid, checked_choice, checked_flag,
                          finite_vector, per_joint, positive_scalar)

JOINT_CONTROLLERS = ("joint_direct", "joint_composite", "joint_composite_cf")
TASK_CONTROLLERS = ("filter_regulation", "observer_regulation", "observer_tracking")
CONTROLLERS = JOINT_CONTROLLERS + TASK_CONTROLLERS
#: The error norm (rad, or m in task space) beyond which a controller stops a run as diverged.
DEFAULT_ERROR_LIMIT = 1.0


class ErrorMonitor(LeafSystem):
    """Stops a run whose tracking error has diverged: at every outer period
    it reads ``error`` and raises a DivergedError (out of the Simulator's
    AdvanceTo) if the error is not finite or its norm exceeds ``limit``.

    .. pydrake_system::

        name: ErrorMonitor
        input_ports:
        - error
    """

    def __init__(self, *, size, period, limit):
        super().__init__()
        self._limit = positive_scalar("error_limit", limit)
        self._error = self.DeclareVectorInputPort("error", size)
        self.DeclarePeriodicPublishEvent(period_sec=period, offset_sec=0.0, publish=self._check)

    def _check(self, context):
        error = self._error.Eval(context)
        norm = float(np.linalg.norm(error))
        if not math.isfinite(norm) or norm > self._limit:
            raise DivergedError(context.get_time(), f"the controller's |error| = {norm:.4g} exceeds its error_limit "
                                                    f"{self._limit:g} (a diverged run; error_limit= sets the limit)")


class RigidBodyColumns:
    """A regressor restricted to its rigid-body base parameters (no rotor
    inertia, damping or Coulomb columns): the paper's 15 parameters of the
    arm, for the parametrization diagnostic (diagnostics.regressor_columns)."""

    def __init__(self, regressor):
        self._regressor = regressor
        self._keep = np.array([i for i, name in enumerate(regressor.names)
                               if not any(k in name for k in ("rotor_inertia", "damping", "coulomb"))])
        self.n, self.num_params = regressor.n, len(self._keep)
        self.names = [regressor.names[i] for i in self._keep]
        self.a_true = regressor.a_true[self._keep]

    def __call__(self, q, v, zeta, zeta_dot):
        return np.ascontiguousarray(self._regressor(q, v, zeta, zeta_dot)[:, self._keep])


def controller_arguments(scn, *, kinematic_baseline=None, **options):
    """The keyword arguments of OuterLoopController (and OuterLoop) for a
    Scenario: its controller, gains, law, schedule and diagnostics, desired
    trajectory, the robot's model and vendor type, its ``divergence_limit``
    as the error limit; ``options``: further keyword arguments (e.g. missed
    ticks), or any of these in place of the scenario's (``desired=None``:
    the desired trajectory through the ``desired`` input port)."""
    if not hasattr(scn, "robot") or not hasattr(scn, "controller"):
        raise TypeError(f"from_scenario takes a Scenario (harness.scenarios.load_scenario(path) of a file), got "
                        f"{type(scn).__name__} {scn!r:.80}")
    arguments = dict(controller=scn.controller, gains=scn.gains, law=scn.law,
                     schedule=scn.schedule, diagnostics=scn.diagnostics, desired=scn.desired,
                     vendor=scn.robot.vendor.type,
                     task_frame=scn.robot.task_frame, kinematics=scn.kinematics, task_feedback=scn.task_feedback,
                     kinematic_baseline=scn.kinematic_baseline if kinematic_baseline is None else kinematic_baseline,
                     baseline_q_r=scn.baseline_q_r, check_at=scn.q0, error_limit=scn.divergence_limit)
    arguments.update(options)
    if "model" not in arguments:
        arguments["model"] = RobotModel.from_config(scn.robot)
    return arguments


def context_gains(*, controller, vendor="pi_velocity", kinematic_baseline=False, kinematics="arm3",
                  task_feedback="observer"):
    """The fields of ``config.Gains`` that a context of this controller
    takes (each block's ``set_gains``, a numeric parameter): the dynamic
    loop's (Lambda, Gamma_d, Lambda_I; over a PID position vendor also K_c
    and Lambda_P; none for the kinematic controller and for composite
    adaptation, whose gains are states) and the kinematic loop's (gamma and,
    with the observer, beta; or K2, alpha and K1 of the filter; Gamma_k where
    a_k is estimated)."""
    names = ()
    if not kinematic_baseline and controller not in ("joint_composite", "joint_composite_cf"):
        names = OUTER_GAINS + (PID_GAINS if vendor == "pid_position" else ())
    if controller in TASK_CONTROLLERS:
        if controller == "filter_regulation":
            names += ("K2", "alpha", "K1")
        else:
            names += ("gamma",) + (("beta",) if task_feedback != "measured" else ())
        if kinematics == "arm3":
            names += ("Gamma_k",)
    return names


class OuterLoop:
    """The systems of one outer-loop controller (:class:`OuterLoopController`
    without a Diagram of its own), added to ``builder``, each named
    ``prefix`` + its name in the Diagram. Its inputs and outputs have the
    Diagram's names: :attr:`inputs` (name -> the input ports that read it;
    connect with :meth:`connect_input`) and :attr:`outputs` (name -> output
    port, :meth:`GetOutputPort`). Keyword arguments: those of
    OuterLoopController, and ``builder``, ``prefix``. The attributes of
    OuterLoopController (``dynamic_loop``, ``regressor``, ``kinematics``,
    ``schedule``, ``n``, ``sampled_data_index``, ``log_splitters``) and its
    seed and gain setters (``set_gains``: the gains of :meth:`gain_names` in a
    context; :meth:`kinematic_index` with them) are here too; ``systems``
    lists what was added.
    """

    def __init__(self, *, controller, model, desired, gains=None, law=None, schedule=None, diagnostics=None,
                 vendor="pi_velocity", held_joints=None, task_frame="tool_tip", kinematics="arm3",
                 task_feedback="observer", kinematic_baseline=False, baseline_q_r="integrated", check_at=None,
                 missed_tick_probability=0.0, missed_seed=0, error_limit=DEFAULT_ERROR_LIMIT, builder, prefix=""):
        # the loader's checks of these fields, with its messages
        checked_choice("controller", controller, CONTROLLERS)
        checked_choice("vendor", vendor, VENDORS)
        checked_choice("kinematics", kinematics, KINEMATICS)
        checked_choice("task_feedback", task_feedback, TASK_FEEDBACK)
        checked_choice("baseline_q_r", baseline_q_r, BASELINE_Q_R)
        kinematic_baseline = checked_flag("kinematic_baseline", kinematic_baseline)
        check_run_choices(controller, task_feedback, kinematic_baseline, baseline_q_r, vendor)
        if error_limit is not None:
            error_limit = positive_scalar("error_limit", error_limit)
        self._model = load_plant(RobotModel.of(model, held_joints))
        self.n = n = self._model.num_velocities()
        task = controller in TASK_CONTROLLERS
        # the checks of the scenario loader, with its messages
        g = self._gains = check_gains("gains", gains or Gains(), n)
        self._law = check_law("law", law or LawConfig())
        self._diagnostics = check_diagnostics("diagnostics", diagnostics or DiagnosticsConfig())
        sc = check_schedule("schedule", schedule or ScheduleConfig())
        if isinstance(desired, Sinusoid):
            check_sinusoid("desired", desired, 3 if task else n)
        self.schedule = TickSchedule.from_config(sc, missed_probability=missed_tick_probability,
                                                 missed_seed=missed_seed)
        self.dynamic_loop = self.regressor = self.kinematics = None
        self.sampled_data_index = None
        self._kinematic_gains = {}                 # kinematic-loop gain name -> the block that takes it
        self._J0 = None                            # J_hat at check_at: the kinematic loop's index
        self.log_splitters = {}
        self._pid = vendor == "pid_position"
        self._context_gains = dict(controller=controller, vendor=vendor, kinematic_baseline=kinematic_baseline,
                                   kinematics=kinematics, task_feedback=task_feedback)
        self._baseline = bool(kinematic_baseline)
        self._prefix = str(prefix)
        self.systems = []                          # what this controller adds to the builder
        self._links = []                           # (output port, input port) between them
        self.inputs = {"state_measured": [], "x_measured": [], "desired": []}   # input name -> its sinks
        self.outputs = {}                          # output name -> port, in the order of the Diagram's
        m = 3 if task else n
        source = self._desired_source(desired, m)
        # joint space: the kinematic loop (eq. (60)) is computed inside the sampled
        # block (JointReferencePorts), which then carries the ports desired, q_d and error
        ref, tau_extra = (self._task_loop(controller, g, kinematics, task_feedback, task_frame, check_at)
                          if task else (None, None))
        if self._baseline:
            block = self._add_baseline(g, ref, baseline_q_r)
        else:
            block = self._add_dynamic_loop(controller, g, ref, tau_extra)
        reference = block if ref is None else ref      # the system with the ports desired and error
        if ref is None:
            self._output("q_d", block.GetOutputPort("q_d"))
        if source is None:
            self.inputs["desired"].append(reference.GetInputPort("desired"))
        else:
            self._connect(source, reference.GetInputPort("desired"))
        self._output("error", reference.GetOutputPort("error"))
        if error_limit is not None:
            monitor = self._add("error_monitor", ErrorMonitor(size=m, period=self.schedule.period, limit=error_limit))
            self._connect(reference.GetOutputPort("error"), monitor.get_input_port())
        if not self.schedule.periodic:    # optional: a seed per context (e.g. from a RandomSource)
            self.inputs["jitter_seed"] = [system.GetInputPort("jitter_seed") for system in self.systems
                                          if isinstance(system, SampledBlock)]
        self.inputs = {name: sinks for name, sinks in self.inputs.items() if sinks}
        # added only now, when every argument has been checked: a refused controller leaves
        # the builder as it was
        taken = [system.get_name() for system in self.systems if builder.HasSubsystemNamed(system.get_name())]
        if taken:
            raise ValueError(f"the builder already has systems named {taken}; give this controller a prefix")
        for system in self.systems:
            builder.AddSystem(system)                      # named by _add
        for source, sink in self._links:
            builder.Connect(source, sink)
        del self._links

    # -- building ----------------------------------------------------------
    def _add(self, name, system):
        """Name ``system`` prefix + name; it is added to the builder at the end of __init__."""
        system.set_name(self._prefix + name)
        self.systems.append(system)
        return system

    def _connect(self, source, sink):
        self._links.append((source, sink))

    def _output(self, name, port):
        self.outputs[name] = port

    def _desired_source(self, desired, m):
        """The output port of the desired trajectory (None: an input port)."""
        if desired is None:
            return None
        if isinstance(desired, Sinusoid):
            if desired.size != m:
                raise ValueError(f"the desired trajectory has {desired.size} coordinates, the controller "
                                 f"needs {m}")
            desired = desired_source(desired)
        if not isinstance(desired, System) or desired.num_output_ports() != 1:
            raise ValueError("desired must be a Sinusoid, a Drake system with one output port "
                             "[y_d; y_d'; y_d''], or None")
        source = self._add("desired_trajectory", desired)
        if source.get_output_port().size() != 3 * m:
            raise ValueError(f"the desired trajectory's output has {source.get_output_port().size()} "
                             f"entries; the controller needs [y_d; y_d'; y_d''] = {3 * m}")
        return source.get_output_port()

    def _task_loop(self, controller, g, kinematics, task_feedback, task_frame, check_at):
        """The task-space kinematic loop (Sec. III-A to III-C): the reference
        (eq. (8) or (22)/(39)), the filter or the observer, the Jacobian
        adaptation; returns (reference, tau_extra port or None)."""
        n, T = self.n, self.schedule
        observer = controller != "filter_regulation"
        measured = task_feedback == "measured"
        if observer:
            check_observer_gains("gains", g.beta, g.gamma)
        if kinematics == "arm3":
            check_kinematics(kinematics, n)
            kin = Arm3Kinematics()
        else:
            kin = KnownKinematics(PlantKinematics(self._model, task_frame))
        self.kinematics = kin
        # the robust law keeps the kinematic loop's sampled steps inside their stable region
        # (docs/robust_law.md); the kinematic baseline keeps the paper's kinematic loop
        robust_period = T.period if (self._law.is_robust and self._law.robust.kinematic_normalization
                                     and not self._baseline) else None
        if observer:
            ref = ObserverReference(kinematics=kin, n=n, gamma=g.gamma, feedback=task_feedback,
                                    normalize_period=robust_period)
        else:
            ref = FilterReference(kinematics=kin, n=n, K2=g.K2, alpha=g.alpha, normalize_period=robust_period)
        self._add("kinematic_loop", ref)
        self._kinematic_gains.update({"gamma": ref} if observer else {"K2": ref, "alpha": ref})
        self.inputs["state_measured"].append(ref.GetInputPort("state"))
        self.inputs["x_measured"].append(ref.GetInputPort("x"))
        a_k0 = np.asarray(g.a_k0, float) if kin.num_params else None
        if kin.num_params:
            aj = self._add("kinematic_adaptation", AdaptiveJacobian(
                kinematics=kin, n=n, schedule=T, Gamma_k=g.Gamma_k, a_k0=g.a_k0,
                a_k_min=(g.a_k_min or None) if g.a_k_projection else None,
                a_k_max=(g.a_k_max or None) if g.a_k_projection else None))
            self._kinematic_gains["Gamma_k"] = aj
            self.inputs["state_measured"].append(aj.GetInputPort("state"))
            self.inputs["x_measured"].append(aj.GetInputPort("x"))
            self._connect(ref.GetOutputPort("x_d"), aj.GetInputPort("x_d"))
            self._connect(aj.GetOutputPort("a_k_hat"), ref.GetInputPort("a_k_hat"))
            self._connect(aj.GetOutputPort("a_k_hat_dot"), ref.GetInputPort("a_k_hat_dot"))
            self._output("a_k_hat", aj.GetOutputPort("a_k_hat"))
        if check_at is not None:
            check_at = finite_vector("check_at", check_at, self._model.num_positions())
        J0 = self._J0 = kin.jacobian(check_at, a_k0) if check_at is not None else None
        tau_extra = None
        if observer and not measured:
            obs = self._add("observer", TaskSpaceObserver(
                m=3, n=n, beta=g.beta, schedule=T, normalized=robust_period is not None))
            self._kinematic_gains["beta"] = obs
            if J0 is not None:
                self.sampled_data_index = sampled_data_check(period=T.period, beta=g.beta, gamma=g.gamma,
                                                             J_hat=J0)
            self._connect(ref.GetOutputPort("J_hat"), obs.GetInputPort("J_hat"))
            self._connect(ref.GetOutputPort("q_r_dot"), obs.GetInputPort("q_r_dot"))
            self.inputs["x_measured"].append(obs.GetInputPort("x"))
            self._connect(obs.GetOutputPort("x_o"), ref.GetInputPort("x_o"))
            self._connect(obs.GetOutputPort("x_o_dot"), ref.GetInputPort("x_o_dot"))
            if kin.num_params:
                self._connect(obs.GetOutputPort("x_o"), aj.GetInputPort("x_o"))
            self._output("x_o", obs.GetOutputPort("x_o"))
        elif not observer:
            filt = self._add("adaptive_filter", AdaptiveFilter(n=n, K1=g.K1, schedule=T))
            self._kinematic_gains["K1"] = filt
            if J0 is not None:
                self.sampled_data_index = filter_sampled_data_check(period=T.period, K1=g.K1, K2=g.K2,
                                                                    J_hat=J0)
            self._connect(ref.GetOutputPort("filter_input"), filt.GetInputPort("filter_input"))
            self._connect(filt.GetOutputPort("y"), ref.GetInputPort("y"))
            self._connect(filt.GetOutputPort("y_dot"), ref.GetInputPort("y_dot"))
            self._output("y", filt.GetOutputPort("y"))
            tau_extra = ref.GetOutputPort("tau_extra")
        self._output("x_d", ref.GetOutputPort("x_d"))
        return ref, tau_extra

    def _add_baseline(self, g, ref, baseline_q_r):
        """The conventional kinematic controller: the vendor gets q_r'
        (velocity vendor) or q_r = q(0) + int q_r' (position vendor), or with
        baseline_q_r "eq45" the q_r of eq. (45)."""
        K_c = per_joint("gains.K_c", g.K_c, self.n) if baseline_q_r == "eq45" else None
        block = self._add("kinematic_baseline", KinematicCommand(
            n=self.n, schedule=self.schedule, mode="position" if self._pid else "velocity", K_c=K_c,
            alpha_bar=g.alpha_bar if ref is None else None))
        if ref is not None:
            self._connect(ref.GetOutputPort("q_r_dot"), block.GetInputPort("q_r_dot"))
        if block.HasInputPort("state"):
            self.inputs["state_measured"].append(block.GetInputPort("state"))
        self._output("command", block.GetOutputPort("command"))
        return block

    def _add_dynamic_loop(self, controller, g, ref, tau_extra):
        """The dynamic loop of eqs. (11)/(23) (PI) or (48) (PID) with its laws."""
        n = self.n
        regressor = DynamicRegressor(self._model, coulomb=g.coulomb_columns)
        d = self._diagnostics
        if d.regressor_columns == "rigid_body":
            regressor = RigidBodyColumns(regressor)
        options = dict(vendor="pid_position", K_c=per_joint("gains.K_c", g.K_c, n),
                       Lambda_P=g.Lambda_P, w_P0=per_joint("gains.w_P0", g.w_P0, n)) if self._pid else {}
        if controller in ("joint_composite", "joint_composite_cf"):
            options["composite"] = Composite(
                gamma0=g.gamma0, lambda_f=g.lambda_f, cf=controller == "joint_composite_cf",
                lambda1=g.lambda1, lambda2=g.lambda2, lambda3=g.lambda3, Lambda_bar=g.Lambda_bar,
                Gamma_bar=g.Gamma_bar, Lambda_I_bar=g.Lambda_I_bar)
        block = DynamicLoop
        if d.acts_on_the_loop():        # the diagnostics' block; the paper's path carries none of them
            block, options["diagnostics"] = DiagnosticDynamicLoop, d
        dyn = self._add("dynamic_loop", block(
            regressor=regressor, period=self.schedule.period, Lambda=g.Lambda, Gamma_d=g.Gamma_d,
            Lambda_I=g.Lambda_I, w0=per_joint("gains.w0", g.w0, n),
            w_I0=per_joint("gains.w_I0", g.w_I0, n), w_I_floor=g.w_I_floor,
            a_d0=np.asarray(g.a_d0, float) if len(g.a_d0) else None, schedule=self.schedule,
            alpha_bar=g.alpha_bar if ref is None else None, law=self._law, **options))
        self.inputs["state_measured"].append(dyn.GetInputPort("state"))
        if ref is not None:
            self._connect(ref.GetOutputPort("q_r_dot"), dyn.GetInputPort("q_r_dot"))
            self._connect(ref.GetOutputPort("q_r_ddot"), dyn.GetInputPort("q_r_ddot"))
        if tau_extra is not None:
            self._connect(tau_extra, dyn.GetInputPort("tau_extra"))
        self._output("command", dyn.GetOutputPort("command"))
        self._output("controller_state", dyn.GetOutputPort("controller_state"))
        self.log_splitters["controller_state"] = dyn.log_parts
        if controller == "joint_composite_cf":
            for name in ("Lambda_gain", "Lambda_I_gain", "Gamma_d_gain"):
                self._output(name, dyn.GetOutputPort(name))
        self.dynamic_loop, self.regressor = dyn, regressor
        return dyn

    @classmethod
    def from_scenario(cls, scn, *, builder, prefix="", kinematic_baseline=None, **options):
        """The controller of a Scenario (as OuterLoopController.from_scenario),
        added to ``builder``."""
        return cls(builder=builder, prefix=prefix,
                   **controller_arguments(scn, kinematic_baseline=kinematic_baseline, **options))

    # -- use ---------------------------------------------------------------
    def GetOutputPort(self, name):
        """The output port ``name`` (one of :attr:`outputs`) of the system
        that computes it; evaluate it in a root context ``root`` with
        ``port.Eval(port.get_system().GetMyContextFromRoot(root))``."""
        if name not in self.outputs:
            raise ValueError(f"no output {name!r}; this controller has {list(self.outputs)}")
        return self.outputs[name]

    def HasOutputPort(self, name):
        """Whether this controller has the output ``name``."""
        return name in self.outputs

    def HasInputPort(self, name):
        """Whether this controller reads the input ``name``."""
        return name in self.inputs

    def connect_input(self, builder, name, source):
        """Connect the output port ``source`` to every input that reads ``name``
        (one of :attr:`inputs`: state_measured, x_measured, desired, jitter_seed)."""
        if name not in self.inputs:
            raise ValueError(f"no input {name!r}; this controller reads {list(self.inputs)}")
        for sink in self.inputs[name]:
            builder.Connect(source, sink)

    def GetSubsystemByName(self, name):
        """The system this controller added as ``name`` (without the prefix)."""
        for system in self.systems:
            if system.get_name() == self._prefix + name:
                return system
        raise ValueError(f"no system {name!r} in this controller; it has "
                         f"{[system.get_name()[len(self._prefix):] for system in self.systems]}")

    def log_outputs(self):
        """The names of the outputs a run records (all but ``command``)."""
        return [name for name in self.outputs if name != "command"]

    def gain_names(self):
        """The fields of ``config.Gains`` a context of this controller takes
        (:meth:`set_gains`; :func:`context_gains`)."""
        return context_gains(**self._context_gains)

    def set_gains(self, context, gains):
        """Use the gains of the ``config.Gains`` ``gains`` that this
        controller takes per context (:meth:`gain_names`; each block's
        ``set_gains``: a numeric parameter) in the root context ``context``,
        checked as the constructor checks them (and warned, a
        GainConditionWarning, where they break a condition of the loop). The
        other fields of ``gains`` (initial estimates, the settings of the
        laws) are the controller's structure: a ValueError names those that
        differ from the ones it was built with."""
        names = self.gain_names()
        if not names:
            raise ValueError("this controller takes no gains per context (the joint-space kinematic controller, "
                             "composite adaptation)")
        built, gains = self._gains, check_gains("gains", gains, self.n)
        fixed = [f.name for f in dataclasses.fields(gains)       # (PID_GAINS unused over a PI vendor)
                 if f.name not in names and not (f.name in PID_GAINS and not self._pid)
                 and getattr(gains, f.name) != getattr(built, f.name)]
        if fixed:
            raise ValueError(f"gains {fixed} are the controller's structure (build it with them); "
                             f"a context takes {list(names)}")
        values = {name: getattr(gains, name) for name in names if name in OUTER_GAINS + PID_GAINS}
        if values:          # the dynamic loop's (none: the kinematic controller, composite adaptation)
            if "K_c" in values:       # as the constructor gives it
                values["K_c"] = per_joint("gains.K_c", gains.K_c, self.n)
            dyn = self.dynamic_loop
            dyn.set_gains(dyn.GetMyMutableContextFromRoot(context), **values)
        if "beta" in self._kinematic_gains or "gamma" in self._kinematic_gains:
            check_observer_gains("gains", gains.beta, gains.gamma)
        for name, block in self._kinematic_gains.items():
            block.set_gains(block.GetMyMutableContextFromRoot(context), **{name: getattr(gains, name)})
        self.kinematic_index(context, warn=True)

    def kinematic_index(self, context, *, warn=False):
        """The kinematic loop's sampled-data index at ``check_at`` with the
        gains of the root ``context`` (observer: T (beta + gamma)
        lambda_max(J_hat J_hat^T), below 2; filter: max |1 + T s|, below 1;
        docs/sampled_data.md), or None (no task-space loop, no check_at, or
        the measured x in place of the observer). ``warn``: a
        GainConditionWarning when it is not met."""
        if self._J0 is None or not ({"beta", "K1"} & set(self._kinematic_gains)):
            return None
        g = {name: block.gains(block.GetMyContextFromRoot(context))[name]
             for name, block in self._kinematic_gains.items()}
        if "beta" in g:
            return sampled_data_check(period=self.schedule.period, beta=g["beta"], gamma=g["gamma"],
                                      J_hat=self._J0, warn=warn, stacklevel=4)
        return filter_sampled_data_check(period=self.schedule.period, K1=g["K1"], K2=g["K2"], J_hat=self._J0,
                                         warn=warn, stacklevel=4)

    def set_missed_seed(self, context, seed):
        """Use missed-tick seed ``seed`` in the root context ``context`` for
        every block that follows the tick schedule (built with
        ``missed_tick_probability`` > 0)."""
        if not self.schedule.missed_probability:
            raise ValueError("this controller misses no ticks (missed_tick_probability 0)")
        for system in self.systems:
            if isinstance(system, SampledBlock):
                system.set_missed_seed(system.GetMyMutableContextFromRoot(context), seed)

    def set_jitter_seed(self, context, seed):
        """Use jitter seed ``seed`` in the root context ``context`` for every
        block that follows the (jittered) tick schedule."""
        if self.schedule.periodic:
            raise ValueError("a periodic schedule has no jitter seed")
        for system in self.systems:
            if isinstance(system, SampledBlock):
                system.set_jitter_seed(system.GetMyMutableContextFromRoot(context), seed)


class OuterLoopController(Diagram):
    """The paper's outer loop (or the kinematic baseline) for one robot.

    .. pydrake_system::

        name: OuterLoopController
        input_ports:
        - state_measured
        - x_measured (task-space controllers)
        - desired (only when built with desired=None)
        - jitter_seed (optional; jittered schedules only)
        output_ports:
        - command
        - error
        - q_d (joint space) or x_d (task space)
        - controller_state (adaptive controllers)
        - x_o (observer), y (filter), a_k_hat (estimated kinematics)
        - Lambda_gain, Lambda_I_gain, Gamma_d_gain (CF composite)

    ``command`` is the joint velocity command q_c' for a PI velocity vendor
    (``vendor="pi_velocity"``, eq. (6)) or the position command q_c for a PID
    position vendor (``vendor="pid_position"``, eq. (42)), held between
    ticks. ``error`` is q - q_d or x - x_d. ``jitter_seed``, if connected,
    replaces the schedule's seed at initialization (its value floored), in
    every block that follows the schedule.

    Parameters (keyword-only)
    -------------------------
    controller : one of CONTROLLERS ("joint_direct", "joint_composite",
        "joint_composite_cf", "filter_regulation", "observer_regulation",
        "observer_tracking").
    model : the robot's model: a model file (URDF, SDFormat, MJCF; every
        revolute and prismatic joint driven but mimic pairs) or a ``RobotModel`` (the driven
        joints, the held ones, packages, ...): the controller's own plant for
        Y_d and, with known kinematics, J and x (the structure only; never
        the simulated robot's state or true parameters).
    gains : a ``config.Gains``, the paper's gains and initial estimates
        (default: the paper's values; ``sized_controller(model, desired)``
        gives gains, law and schedule sized from the model).
    law : a ``config.LawConfig``: the paper's laws (default) or the robust law
        with its settings.
    schedule : a ``config.ScheduleConfig``: the outer period, its jitter and
        tick grid (default: exactly periodic at 20 ms).
    diagnostics : a ``config.DiagnosticsConfig`` (default: none; with any
        on, the dynamic loop is a ``DiagnosticDynamicLoop``).
    desired : a ``Sinusoid``, a Drake source system with one output
        [y_d; y_d'; y_d''] (e.g. ``TrajectorySource(traj, output_derivative_order=2)``),
        or None for an input port ``desired``.
    vendor : "pi_velocity" or "pid_position" (what the robot's command means).
    held_joints : {joint: position} of joints held fixed (as ``RobotModel(hold=...)``).
    task_frame : the frame whose position is x (task space).
    kinematics : "arm3" (a_k = [l2, l3, lE] estimated) or "known" (the model's).
    task_feedback : "observer" (x_o, eq. 21) or "measured" (x, Sec. VI).
    kinematic_baseline : the conventional kinematic controller instead.
    baseline_q_r : over a PID position vendor, "integrated" (q(0) + int q_r')
        or "eq45" (q_r' = q_r*' + K_c (q - q_r)).
    check_at : a joint position at which the sampled-data conditions of the
        task-space loops are checked (warned) at construction (None: not checked).
    missed_tick_probability, missed_seed : outer-loop overruns, a fault
        (``TickSchedule.missed``): each tick but the first is skipped by every
        block with this probability, seeded (default 0: none).
    error_limit : at every outer period the controller stops the run (a
        ``DivergedError`` out of ``Simulator.AdvanceTo``) if the norm of its
        ``error`` exceeds this (rad or m; default DEFAULT_ERROR_LIMIT = 1) or
        is not finite; None: no check (the project's runs check the
        scenario's ``divergence_limit`` at the recorder's samples instead).

    ``dynmod_drake.sized_controller(model, desired)`` gives gains, law and
    schedule sized from the model (``dynmod_drake.control.sizing``).

    Attributes: ``dynamic_loop`` (or None), ``regressor``, ``kinematics``,
    ``schedule``, ``n``, ``sampled_data_index`` (the kinematic loop's
    sampled-data index at ``check_at`` with the gains it was built with; a
    context's: :meth:`kinematic_index`), ``log_splitters`` (output name ->
    function splitting its samples).
    """

    def __init__(self, *, controller, model, desired, gains=None, law=None, schedule=None, diagnostics=None,
                 vendor="pi_velocity", held_joints=None, task_frame="tool_tip", kinematics="arm3",
                 task_feedback="observer", kinematic_baseline=False, baseline_q_r="integrated", check_at=None,
                 missed_tick_probability=0.0, missed_seed=0, error_limit=DEFAULT_ERROR_LIMIT):
        super().__init__()
        builder = DiagramBuilder()
        parts = OuterLoop(builder=builder, controller=controller, model=model, desired=desired, gains=gains,
                          law=law, schedule=schedule, diagnostics=diagnostics,
                          vendor=vendor, held_joints=held_joints, task_frame=task_frame, kinematics=kinematics,
                          task_feedback=task_feedback, kinematic_baseline=kinematic_baseline,
                          baseline_q_r=baseline_q_r, check_at=check_at,
                          missed_tick_probability=missed_tick_probability, missed_seed=missed_seed,
                          error_limit=error_limit)
        for name, sinks in parts.inputs.items():
            index = builder.ExportInput(sinks[0], name)
            for sink in sinks[1:]:
                builder.ConnectInput(index, sink)
        for name, port in parts.outputs.items():
            builder.ExportOutput(port, name)
        builder.BuildInto(self)
        self._parts = parts
        self.dynamic_loop, self.regressor, self.kinematics = parts.dynamic_loop, parts.regressor, parts.kinematics
        self.schedule, self.n, self.sampled_data_index = parts.schedule, parts.n, parts.sampled_data_index
        self.log_splitters = parts.log_splitters

    @classmethod
    def from_scenario(cls, scn, *, kinematic_baseline=None, **options):
        """The controller of a Scenario (its controller, gains, desired
        trajectory, the robot's model and vendor type); ``options``: further
        keyword arguments of the constructor (e.g. missed ticks), or any of
        those in place of the scenario's (``desired=None``: the desired
        trajectory through the ``desired`` input port; ``model=``)."""
        return cls(**controller_arguments(scn, kinematic_baseline=kinematic_baseline, **options))

    # -- use ---------------------------------------------------------------
    def connect_input(self, builder, name, source):
        """Connect the output port ``source`` to the input port ``name`` in
        ``builder`` (the builder this Diagram was added to), as
        :meth:`OuterLoop.connect_input`."""
        if not self.HasInputPort(name):
            raise ValueError(f"no input {name!r}; this controller reads {list(self._parts.inputs)}")
        builder.Connect(source, self.GetInputPort(name))

    def log_outputs(self):
        """The names of the output ports a run records (all but ``command``)."""
        return self._parts.log_outputs()

    def gain_names(self):
        """The fields of ``config.Gains`` a context takes (:meth:`OuterLoop.gain_names`)."""
        return self._parts.gain_names()

    def set_gains(self, context, gains):
        """Use the gains of the ``config.Gains`` ``gains`` that a context
        takes in the root context ``context`` (:meth:`OuterLoop.set_gains`)."""
        self._parts.set_gains(context, gains)

    def kinematic_index(self, context, *, warn=False):
        """The kinematic loop's sampled-data index with the gains of the root
        ``context`` (:meth:`OuterLoop.kinematic_index`)."""
        return self._parts.kinematic_index(context, warn=warn)

    def set_missed_seed(self, context, seed):
        """Use missed-tick seed ``seed`` in the root context ``context`` for
        every block that follows the tick schedule (built with
        ``missed_tick_probability`` > 0)."""
        self._parts.set_missed_seed(context, seed)

    def set_jitter_seed(self, context, seed):
        """Use jitter seed ``seed`` in the root context ``context`` for every
        block that follows the (jittered) tick schedule."""
        self._parts.set_jitter_seed(context, seed)
