"""Scenarios: dataclasses whose defaults are the paper's values, loaded from
YAML with Drake's ``yaml_load_typed`` (unknown or malformed fields are errors
naming the field); the sections and the runs are described in
docs/scenarios.md.

One scenario file defines one experiment; ``variants`` derives its six runs
(the same six for every experiment), each a change of the file applied by
:func:`override`:

* ``NAME``: the file with the changes ``retuned`` (gains that are stable at
  the paper's period; the reason is recorded in the file);
* ``NAME_kinematic``: the conventional kinematic controller on the same task
  (same kinematic loop and period as ``NAME``, the vendor gets q_r' only);
* ``NAME_paper_gains``: the paper's gains as they are at the paper's period;
* ``NAME_fast``: the paper's gains with the outer period ``fast_period``
  (:func:`variant_schedule`);
* ``NAME_robust``: the paper's gains at the paper's period with the robust
  sampled-data law (``law.type: robust``, docs/robust_law.md);
* ``NAME_multirate``: ``NAME_robust`` as a two-rate loop, the laws on every
  measurement at ``multirate_period`` (``schedule.adaptation_period``,
  docs/two_rate.md), the command at the paper's period.
"""
import codecs
import copy
import copyreg
import functools
import dataclasses
import os
import re
import typing
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional

import numpy as np
import yaml
from pydrake.common.yaml import yaml_load_typed
from pydrake.systems.analysis import SimulatorConfig

from ..control.config import (BASELINE_Q_R, KINEMATICS, TASK_FEEDBACK, VENDORS, DiagnosticsConfig, Gains, LawConfig,
                              RobustLawConfig, ScheduleConfig)
from ..control.controller import CONTROLLERS, TASK_CONTROLLERS
from ..control.schedule import TickSchedule
from ..control.trajectories import Sinusoid
from ..models import data_dir
from ..validation import (DIAGNOSTICS_RULES, GAIN_RULES, LAW_RULES, NON_NEGATIVE, POSITIVE, PROBABILITY,
                          ROBUST_LAW_RULES, SCHEDULE_RULES, SINUSOID_RULES, InputError, Rules, check_diagnostics,
                          check_fields, check_gains, check_kinematics, check_law, check_observer_gains,
                          check_robust_diagnostics, check_run_choices,
                          check_schedule, check_sinusoid, check_tick_grid, checked_choice, checked_multiple,
                          checked_name, checked_number, choice, flag, number, numbers_of, seed, shown, text)

#: The experiment files: the checkout's experiments/, or the installed package's copy of it.
EXPERIMENTS_DIR = data_dir("experiments")


@dataclass
class VendorConfig:
    """The vendor's joint servo loop (hidden from the outer controller)."""
    type: str = "pi_velocity"          # "pi_velocity" (eq. 6) or "pid_position" (eq. 42)
    period: float = 0.0005             # vendor sampling period (s)
    K_P: List[float] = field(default_factory=lambda: [30.0])   # one value (all joints) or one per joint
    K_I: List[float] = field(default_factory=lambda: [15.0])
    K_D: List[float] = field(default_factory=list)             # pid_position only
    velocity_reference: str = "interpolate"  # pid_position: "interpolate" (servoj-like ramp to the
                                             # command over command_period), "difference" or "zero"
    command_period: float = 0.0        # pid_position "interpolate": 0 means the outer period
    command_delay_steps: int = 0       # command delay in vendor ticks (default off)
    voltage_limit: List[float] = field(default_factory=list)   # empty: no limit
    # Hz: K_P, K_I (K_D) sized from the model's inertia for this velocity-loop bandwidth
    # (dynmod_drake/robot/vendor_sizing.py; then the gains are not given). 0: the gains given
    bandwidth: float = 0.0


@dataclass
class FlexibleConfig:
    """Flexible joints (paper Sec. IV-C, eq. 72); empty stiffness: rigid joints."""
    stiffness: List[float] = field(default_factory=list)       # K_s (N m/rad), one per joint
    rotor_damping: List[float] = field(default_factory=list)   # B_r (N m s/rad)
    rotor_inertia_scale: float = 1.0   # D_r = scale x the model's reflected rotor inertia


@dataclass
class RobotConfig:
    """The closed-architecture robot."""
    model: str = "models/arm3.sdf"     # URDF, SDFormat or MJCF file (a path or a package:// URI)
    # the driven joints, base to tip (empty: every revolute and prismatic joint not in hold nor in a mimic pair)
    joints: List[str] = field(default_factory=list)
    hold: Dict[str, float] = field(default_factory=dict)   # joints not driven, held (welded) at these
                                                           # positions (rad or m); the others at their default
    packages: Dict[str, str] = field(default_factory=dict)  # package:// name -> folder (the file's own
                                                            # package.xml upwards is found by itself)
    base_pose: List[float] = field(default_factory=list)   # [x y z roll pitch yaw] of a root the file does
                                                           # not attach to the world (empty: the origin)
    # reflected rotor inertia per driven joint (kg m^2); empty: the file's, assumed where it gives none
    rotor_inertia: List[float] = field(default_factory=list)
    limits: bool = True                # the drive applies the model's effort and velocity limits
    task_frame: str = "tool_tip"       # frame whose position is the task-space x
    motor_gain: List[float] = field(default_factory=lambda: [60.0, 30.0, 10.0])   # K (torque = K u)
    vendor: VendorConfig = field(default_factory=VendorConfig)
    coulomb: List[float] = field(default_factory=list)           # Coulomb levels D of the plant (empty: none)
    coulomb_smoothing: float = 0.01    # rad/s: the plant's friction is -D tanh(q' / smoothing)
    flexible: FlexibleConfig = field(default_factory=FlexibleConfig)
    # true: no plant, the joints follow the PID position vendor's interpolated reference
    # exactly (IdealInnerLoopRobot): what the outer loop's own sampling leaves
    ideal_inner_loop: bool = False
    # true: the robot was at rest at q0 under its vendor loop before t = 0 (the vendor's integral
    # holds q0 against gravity), as a real robot is when an experiment starts; false: the
    # integral starts at 0 and gravity is unbalanced at t = 0 (the paper's simulations)
    start_holding: bool = False


@dataclass
class FaultConfig:
    """Faults a real robot has (all off by default, all seeded by ``seed``;
    dynmod_drake/robot/faults.py). Sensor noise is drawn once per
    ``sample_period`` (0: the vendor period) and held."""
    seed: int = 0
    sample_period: float = 0.0         # s; the sensors' sampling period (0: the vendor period)
    joint_position_noise: float = 0.0  # std of q's noise (rad, or m for a prismatic joint)
    joint_velocity_noise: float = 0.0  # std of q''s noise (rad/s)
    encoder_quantization: float = 0.0  # encoder step of q (rad); a seeded grid offset per joint
    task_noise: float = 0.0            # std of x's noise (m), task-space controllers
    task_delay: float = 0.0            # latency of x (s), a whole number of sample periods
    drop_probability: float = 0.0      # a command is dropped (the vendor holds the last) with this
                                       # probability, or a burst of drop_burst drops starts with it
    drop_burst: int = 1
    command_delay_max: float = 0.0     # each command arrives after U(0, this) s (below the outer period)
    missed_tick_probability: float = 0.0   # outer-loop overrun: a tick is skipped with this probability
    payload_mass: float = 0.0          # kg added to payload_body at payload_time (a tool is picked up)
    payload_time: float = 0.0
    payload_body: str = ""             # "": the body of the task frame
    controller_model: str = ""         # the controller's own model file ("": the robot's)
    controller_mass_scale: float = 1.0  # the controller's model with every mass and inertia x this
    controller_length_scale: float = 1.0   # ... and every link length (pose translation) x this

    def any(self):
        """Whether any fault is on."""
        default = FaultConfig()
        return any(getattr(self, f.name) != getattr(default, f.name)
                   for f in dataclasses.fields(self) if f.name not in ("seed", "sample_period"))


@dataclass
class HardwareConfig:
    """How ``dynmod run`` drives a real (or rehearsed) UR through ur_rtde."""
    robot_period: float = 0.002        # the robot's control period: 0.002 (e-Series, 500 Hz) or 0.008 (CB3, 125 Hz)
    speed_acceleration: float = 40.0   # speedJ acceleration (rad/s^2) towards each new velocity command (binds: the start differs from lockstep)
    servo_lookahead: float = 0.1       # servoJ lookahead_time (s), UR's range 0.03-0.2
    servo_gain: float = 300.0          # servoJ gain, UR's range 100-2000
    stop_deceleration: float = 10.0    # speedStop / servoStop deceleration (rad/s^2)
    start_tolerance: float = 0.05      # rad: start only with every joint this close to q0 (held joints: to their angle)
    rest_velocity: float = 0.01        # rad/s: "at rest" means every |q'| below this at the start
    velocity_limit_scale: float = 1.0  # the command's velocity limits: this x the model file's
    watchdog_frequency: float = 10.0   # ur_rtde setWatchdog: the arm stops if not kicked for 1/this s
    real_time_priority: int = 10       # the loop's threads on SCHED_FIFO at this priority where the system permits (0: ordinary)


def _default_simulator():
    return SimulatorConfig(integration_scheme="runge_kutta3", max_step_size=0.0005,
                           use_error_control=False, target_realtime_rate=0.0,
                           publish_every_time_step=False)


def _simulator_config(fields):
    return SimulatorConfig(**fields)


# Drake's SimulatorConfig does not pickle; a Scenario holds one, and a Scenario goes to other
# processes (multiprocessing, Dask) as its fields do
copyreg.pickle(SimulatorConfig, lambda c: (_simulator_config, ({f.name: getattr(c, f.name)
                                                                 for f in SimulatorConfig.__fields__},)))


@dataclass
class RunConfig:
    """The fields of one run of an experiment (a :class:`Scenario` without
    its main-run changes and extra runs)."""
    name: str = ""
    figures: str = ""                  # the paper's figures it reproduces
    description: str = ""
    controller: str = "joint_direct"   # recipe name, see dynmod_drake.harness.recipes
    kinematic_baseline: bool = False   # true: the vendor gets q_r' (or q_r) only
    # the baseline's q_r over a PID position vendor: "integrated" (q(0) + int q_r') or
    # "eq45" (q_r' = q_r*' + K_c (q - q_r), the q_r of Sec. III-D without compensation)
    baseline_q_r: str = "integrated"
    kinematics: str = "arm3"           # task space: "arm3" (a_k = [l2, l3, lE] estimated) or "known"
    task_feedback: str = "observer"    # observer_tracking: "observer" (x_o, eq. 21) or "measured" (x, Sec. VI)
    duration: float = 20.0             # simulated seconds
    q0: List[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    robot: RobotConfig = field(default_factory=RobotConfig)
    simulator: SimulatorConfig = field(default_factory=_default_simulator)
    desired: Sinusoid = field(default_factory=Sinusoid)
    # the outer-loop controller's configuration (dynmod_drake/control/config.py)
    gains: Gains = field(default_factory=Gains)                    # the paper's gains and initial estimates
    law: LawConfig = field(default_factory=LawConfig)              # paper or robust (docs/robust_law.md)
    schedule: ScheduleConfig = field(default_factory=ScheduleConfig)   # outer period, jitter, tick grid
    diagnostics: DiagnosticsConfig = field(default_factory=DiagnosticsConfig)   # off: the paper's controller
    fast_period: float = 0.002         # outer period of the NAME_fast run
    multirate_period: float = 0.002    # adaptation period of the NAME_multirate run (docs/two_rate.md)
    aliases: Dict[str, str] = field(default_factory=dict)   # other names of runs: alias -> run name
    divergence_limit: float = 3.14     # error norm (rad or m) beyond which a run is "diverged"
    faults: FaultConfig = field(default_factory=FaultConfig)   # sensor, command, payload, model faults
    hardware: HardwareConfig = field(default_factory=HardwareConfig)   # dynmod run on a UR (or its rehearsal)


# ---------------------------------------------------------------------------
# Changes: a partial Scenario (every field optional, unset: unchanged),
# applied with yaml_load_typed(defaults=...): one override mechanism for the
# main run, the extra runs and the sweeps
# ---------------------------------------------------------------------------
#: Scenario fields a change cannot set (what names and groups the runs; the
#: simulator, a C++ config struct, is set as a whole)
UNCHANGEABLE = ("name", "figures", "retuned", "extra_runs", "aliases", "simulator")


def _partial(cls, name, exclude=()):
    """A dataclass with the fields of ``cls`` (but ``exclude``): numbers,
    names and nested dataclasses (partial too) Optional with default None;
    lists and mappings empty by default (empty: unchanged)."""
    hints = typing.get_type_hints(cls)
    fields = []
    for f in dataclasses.fields(cls):
        if f.name in exclude:
            continue
        ftype = hints[f.name]
        if typing.get_origin(ftype) in (list, dict):
            fields.append((f.name, ftype, field(default_factory=typing.get_origin(ftype))))
            continue
        if dataclasses.is_dataclass(ftype):
            ftype = _partial(ftype, f"{ftype.__name__}Changes")
        fields.append((f.name, Optional[ftype], None))
    partial = dataclasses.make_dataclass(name, fields)
    partial.__module__ = __name__
    partial.__doc__ = f"Changes to a {cls.__name__} (unset: unchanged)."
    globals()[name] = partial          # picklable by name
    _PARTIAL_OF[partial] = cls
    return partial


_PARTIAL_OF = {}          # a partial dataclass -> the dataclass it changes (for FIELD_RULES)


_CHANGE_FIELDS = [(f.name, f.type, field(default=f.default) if f.default_factory is dataclasses.MISSING
                   else field(default_factory=f.default_factory))
                  for f in dataclasses.fields(_partial(RunConfig, "RunChanges", exclude=UNCHANGEABLE))]
Retune = dataclasses.make_dataclass("Retune", _CHANGE_FIELDS + [("reason", str, "")])
Retune.__module__ = __name__
Retune.__doc__ = ("The main run's changes to the paper's configuration (a partial scenario: "
                  "``gains``, ``law``, ... with the fields that change) and why, in a sentence.")
ExtraRun = dataclasses.make_dataclass("ExtraRun", _CHANGE_FIELDS + [
    ("on_demand", bool, False),       # true: run only when named (``dynmod reproduce NAME_<key>``)
    ("include", str, "")])            # a YAML file of changes, read when the scenario is loaded
ExtraRun.__module__ = __name__
ExtraRun.__doc__ = ("A further run ``NAME_<key>`` of an experiment: its main run ``NAME`` with these changes "
                    "(a partial scenario); ``on_demand``: run only when named; ``include``: a YAML file "
                    "of changes (e.g. data written by a command) under the run's own, merged when the "
                    "scenario is loaded.")


@dataclass
class Scenario(RunConfig):
    """One experiment of the paper: the paper's configuration, the changes
    of its main run and its extra runs (``variants`` makes the runs)."""
    retuned: Retune = field(default_factory=Retune)                 # the main run NAME
    extra_runs: Dict[str, ExtraRun] = field(default_factory=dict)   # NAME_<key>: further runs


@functools.lru_cache(maxsize=None)
def field_paths(schema=RunConfig):
    """{field name: the dotted paths of the fields of that name} in a run's
    schema (nested sections, not the entries of a mapping)."""
    paths = {}

    def walk(cls, prefix):
        for name, ftype in _schema_types(cls).items():
            paths.setdefault(name, []).append(prefix + name)
            if typing.get_origin(ftype) is typing.Union:
                ftype = next(a for a in typing.get_args(ftype) if a is not type(None))
            if _is_schema(ftype):
                walk(ftype, f"{prefix}{name}.")
    walk(schema, "")
    return paths


def where_else(key):
    """Where a field named ``key`` is in a run, when it sits elsewhere (a
    robust-law setting one level too high, a gain of the earlier layout),
    as the end of a message; else ''."""
    found = field_paths().get(key, ())
    if found:
        return f"; a run's {key} is {' or '.join(found)}"
    if key in MOVED_GAINS:
        return f"; gains.{key} of the earlier layout is {MOVED_GAINS[key]}"
    return ""


def _is_schema(ftype):
    """Whether a field's type is a section of fields: a dataclass or a Drake config struct
    (``simulator``: SimulatorConfig)."""
    return dataclasses.is_dataclass(ftype) or hasattr(ftype, "__fields__")


def _schema_types(schema):
    """{field: type} of a dataclass or of a Drake config struct (``simulator``: SimulatorConfig)."""
    if dataclasses.is_dataclass(schema):
        hints = typing.get_type_hints(schema)
        return {f.name: hints[f.name] for f in dataclasses.fields(schema)}
    return {f.name: f.type for f in schema.__fields__}


def _check_fields(schema, data, where, n=None):
    """Check ``data`` (parsed YAML) against a dataclass schema, naming the
    dotted path of any unknown or ill-typed field. A field with a check of
    its own (:data:`FIELD_RULES`; ``n`` joints if known) is refused by it,
    with the message the Python API gives for the same value."""
    fields = _schema_types(schema)
    if not isinstance(data, dict):
        if not where:
            raise ValueError(f"scenario: expected a mapping of fields, got {shown(data)}")
        raise ValueError(f"{where}: expected a mapping of the fields {', '.join(sorted(fields))} (e.g. "
                         f"{where}: {{{next(iter(fields))}: ...}}), got {shown(data)}")
    rules = FIELD_RULES.get(schema) or FIELD_RULES.get(_PARTIAL_OF.get(schema), {})

    def refuse(key, path, value, generic):
        if key in rules:
            rules[key](path, value, n)       # raises its own message
        raise ValueError(generic)
    for key, value in data.items():
        path = f"{where}.{key}" if where else key
        if key not in fields:
            raise ValueError(f"unknown field {shown(path)} (valid: {', '.join(sorted(fields))}"
                             f"{where_else(key)})")
        ftype = fields[key]
        if typing.get_origin(ftype) is typing.Union:      # Optional[X]
            if value is None:
                continue
            ftype = next(a for a in typing.get_args(ftype) if a is not type(None))
        if _is_schema(ftype):
            _check_fields(ftype, value, path, n)
        elif typing.get_origin(ftype) is dict:
            if not isinstance(value, dict):
                raise ValueError(f"field {path!r} must be a mapping, got {shown(value)}")
            vtype = typing.get_args(ftype)[1]
            for k, v in value.items():
                if not isinstance(k, str):
                    raise ValueError(f"field {path!r}: its keys must be names, got {shown(k)}")
                if dataclasses.is_dataclass(vtype):
                    _check_fields(vtype, v, f"{path}.{k}", n)
                elif vtype is str:
                    if not isinstance(v, str):
                        raise ValueError(f"field {path}.{k!s} must be a string, got {shown(v)}")
                elif isinstance(v, bool) or not isinstance(v, (int, float)):
                    raise ValueError(f"field {path}.{k!s} must be a number, got {shown(v)}")
        elif typing.get_origin(ftype) is list and typing.get_args(ftype)[0] is str:
            if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
                refuse(key, path, value, f"field {path!r} must be a list of names, got {shown(value)}")
        elif typing.get_origin(ftype) is list:
            if not isinstance(value, list) or not all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
                refuse(key, path, value, f"field {path!r} must be a list of numbers, got {shown(value)}")
        elif ftype is float and (isinstance(value, bool) or not isinstance(value, (int, float))):
            refuse(key, path, value, f"field {path!r} must be a number, got {shown(value)}")
        elif ftype is int and (isinstance(value, bool) or not isinstance(value, int)):
            refuse(key, path, value, f"field {path!r} must be an integer, got {shown(value)}")
        elif ftype is bool and not isinstance(value, bool):
            refuse(key, path, value, f"field {path!r} must be true or false, got {shown(value)}")
        elif ftype is str and not isinstance(value, str):
            refuse(key, path, value, f"field {path!r} must be a string, got {shown(value)}")


def _joints_of(data):
    """The number of joints of the robot a parsed scenario describes (None if it cannot be told yet)."""
    robot = data.get("robot", {}) if isinstance(data, dict) else {}
    robot = robot if isinstance(robot, dict) else {}
    try:
        return _model_facts(_robot_model(robot)).n
    except Exception:                    # a missing or malformed model or field: said when it is checked
        return None


def _robot_model(robot):
    """The RobotModel of a parsed ``robot`` mapping (a TypeError or ValueError if its fields are ill-typed)."""
    from ..models import RobotModel
    default = RobotConfig()
    fields = {name: robot.get(name, getattr(default, name))
              for name in ("model", "joints", "hold", "packages", "base_pose", "rotor_inertia")}
    if not isinstance(fields["model"], str) or not all(isinstance(j, str) for j in fields["joints"]):
        raise TypeError("robot.model and robot.joints must be names")
    return RobotModel(file=fields["model"], joints=fields["joints"], hold=fields["hold"],
                      packages=fields["packages"], base_pose=fields["base_pose"],
                      rotor_inertia=fields["rotor_inertia"])


class _StrictLoader(yaml.SafeLoader):
    """YAML as ``yaml.safe_load`` reads it (and Drake's ``yaml_load_typed``
    after it), except that a key given twice in one mapping is an error (YAML
    would keep the last one silently). Keys merged with ``<<`` may be
    overridden, as YAML allows."""

    def construct_mapping(self, node, deep=False):
        seen = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            key = self.construct_object(key_node, deep=True)
            try:
                first = seen.get(key)
            except TypeError:             # an unhashable key: the constructor says so
                break
            if first is not None:
                raise yaml.constructor.ConstructorError(
                    None, None, f"the key {shown(key)} is given twice (first on line {first})",
                    key_node.start_mark)
            seen[key] = key_node.start_mark.line + 1
        return super().construct_mapping(node, deep=deep)

    def construct_yaml_int(self, node):
        """An integer; one written with a leading zero (``010``) is an error:
        YAML 1.1 reads it in base 8 (8 here), which no one writing a seed or
        a count means."""
        text = self.construct_scalar(node)
        if re.fullmatch(r"[-+]?0[0-7_]+", text):
            raise yaml.constructor.ConstructorError(
                None, None, f"{text} is a number in base 8 in YAML 1.1 ({super().construct_yaml_int(node)}): "
                            "write it without the leading zero", node.start_mark)
        return super().construct_yaml_int(node)


_StrictLoader.add_constructor("tag:yaml.org,2002:int", _StrictLoader.construct_yaml_int)


# YAML 1.2's exponent floats (2e-2, 1E5, 2.5e3) are numbers too: YAML 1.1, which PyYAML follows,
# wants a dot and a signed exponent (2.0e-2), while Drake's loader, which reads the file after
# these checks, takes both
_StrictLoader.add_implicit_resolver("tag:yaml.org,2002:float",
                                    re.compile(r"^[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)[eE][-+]?[0-9]+$"),
                                    list("-+.0123456789"))


def _parse(text, source):
    """The YAML document of ``text`` (an InputError naming ``source`` if it is
    not one)."""
    try:
        return yaml.load(text, Loader=_StrictLoader)
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        what = "; ".join(" ".join(str(p).split()) for p in (e.context, e.problem) if p)
        raise InputError(f"{source}: malformed YAML{where}: {what[:300]}") from None
    except yaml.YAMLError as e:
        raise InputError(f"{source}: malformed YAML: {' '.join(str(e).split())[:300]}") from None
    except RecursionError:
        raise InputError(f"{source}: malformed YAML: nested too deeply") from None
    except ValueError as e:             # e.g. an integer of more digits than Python converts
        raise InputError(f"{source}: malformed YAML: {' '.join(str(e).split())[:200]}") from None


#: where each field of the flat ``gains`` of the earlier layout went (the
#: others stay in ``gains``)
MOVED_GAINS = {"period": "schedule.period", "period_jitter": "schedule.jitter",
               "jitter_seed": "schedule.jitter_seed", "tick_grid": "schedule.grid", "law": "law.type",
               **{name: f"law.robust.{name}" for name in (f.name for f in dataclasses.fields(RobustLawConfig))},
               **{name: f"diagnostics.{name}" for name in (f.name for f in dataclasses.fields(DiagnosticsConfig))},
               "law_substeps": "schedule.adaptation_period (the period / N)"}     # N laws per period
_GAIN_NAMES = {f.name for f in dataclasses.fields(Gains)}
MOVES_SHOWN = 10          # the moves named in the message (the table is in docs/scenarios.md)


def _earlier_layout(data):
    """The moves (old path, new path) that a scenario mapping of the earlier
    layout (one flat ``gains``; ``retuned`` and ``extra_runs.X.gains`` as
    flat gains; ``extra_runs.X.ideal_inner_loop``) needs, and those of a
    field of another section put in ``retuned.gains``."""
    moves = []

    def flat_gains(where, gains, prefix):
        for key in (gains if isinstance(gains, dict) else ()):
            if key in MOVED_GAINS:
                moves.append((f"{where}.{key}", f"{prefix}{MOVED_GAINS[key]}"))

    flat_gains("gains", data.get("gains"), "")
    retuned = data.get("retuned")
    if isinstance(retuned, dict):
        for key in retuned:
            if key in MOVED_GAINS:
                moves.append((f"retuned.{key}", f"retuned.{MOVED_GAINS[key]}"))
            elif key in _GAIN_NAMES:
                moves.append((f"retuned.{key}", f"retuned.gains.{key}"))
        flat_gains("retuned.gains", retuned.get("gains"), "retuned.")
    extra_runs = data.get("extra_runs")
    for name, extra in (extra_runs.items() if isinstance(extra_runs, dict) else ()):
        if isinstance(extra, dict):
            flat_gains(f"extra_runs.{name}.gains", extra.get("gains"), f"extra_runs.{name}.")
            if "ideal_inner_loop" in extra:
                moves.append((f"extra_runs.{name}.ideal_inner_loop", f"extra_runs.{name}.robot.ideal_inner_loop"))
    return moves


_SUBSTEPS = " (the period / N)"      # the move of law_substeps: a value computed from the period


def _path_parts(path):
    return path.split(".")


def _pop_path(data, path):
    *parents, last = _path_parts(path)
    for key in parents:
        data = data[key]
    return data.pop(last)


def _get_path(data, path, default=None):
    for key in _path_parts(path):
        if not isinstance(data, dict) or key not in data:
            return default
        data = data[key]
    return data


def _add_near_gains(data, key, value):
    """data[key] = value, a new key placed right after ``gains`` if ``data`` has one
    (the sections of the controller together in the converted file)."""
    items = list(data.items())
    at = next((i + 1 for i, (k, _) in enumerate(items) if k == "gains"), len(items))
    data.clear()
    data.update(items[:at] + [(key, value)] + items[at:])


def _set_path(data, path, value, source):
    *parents, last = _path_parts(path)
    for key in parents:
        if key not in data:
            _add_near_gains(data, key, {})
        if not isinstance(data[key], dict):
            raise InputError(f"{source}: cannot move a field to {path}: {key} is not a mapping")
        data = data[key]
    if last in data:
        raise InputError(f"{source}: cannot move a field to {path}: it is given already")
    data[last] = value


def _drop_emptied_gains(data, moves):
    """Remove the ``gains`` mappings that the moves left empty (nothing else:
    an extra run with no field is a run)."""
    for old, _ in moves:
        parent = old.rpartition(".")[0]
        if _path_parts(parent)[-1] == "gains" and _get_path(data, parent) == {}:
            *up, last = _path_parts(parent)
            del (_get_path(data, ".".join(up)) if up else data)[last]


class _FlowListDumper(yaml.SafeDumper):
    """YAML output with the lists of numbers and names on one line ([0.5, 0.5])."""


_FlowListDumper.add_representer(list, lambda dumper, data: dumper.represent_sequence(
    "tag:yaml.org,2002:seq", data, flow_style=all(not isinstance(x, (dict, list)) for x in data)))


def convert_earlier_layout(text, *, source="<string>"):
    """A scenario file of the earlier layout (one flat ``gains``; see
    :func:`_earlier_layout`) in the current one: (its YAML text, the moves
    made as (old path, new path)); (None, []) for a file in the current
    layout. Each move of the loader's refusal is made; ``law_substeps: N``
    becomes ``schedule.adaptation_period`` = the run's period / N (for N =
    1, the one-rate loop: none at the top, 0 in a retuned or extra run, which
    would otherwise take its main run's); ``robot.held_joints`` becomes
    ``robot.hold``. Comments and the
    file's formatting are not kept; the text fields are."""
    data = _parse(text, source)
    moves = _earlier_layout(data) if isinstance(data, dict) else []
    renamed = isinstance(data, dict) and isinstance(data.get("robot"), dict) and "held_joints" in data["robot"]
    if not moves and not renamed:
        return None, []
    data = copy.deepcopy(data)
    substeps = []
    for old, target in moves:
        if target.endswith(_SUBSTEPS):
            substeps.append((old, target[: -len(_SUBSTEPS)], _pop_path(data, old)))
        else:
            _set_path(data, target, _pop_path(data, old), source)
    if renamed:
        _set_path(data, "robot.hold", _pop_path(data, "robot.held_joints"), source)
        moves.append(("robot.held_joints", "robot.hold"))
    for old, target, count in substeps:
        if isinstance(count, bool) or not (isinstance(count, int) and count >= 1):
            raise InputError(f"{source}: {old} must be a whole number >= 1, got {shown(count)}")
        scope = target[: -len("schedule.adaptation_period")]       # "", "retuned." or "extra_runs.X."
        paths = [scope + "schedule.period"] + (["retuned.schedule.period"] if scope.startswith("extra_runs") else []) \
            + ["schedule.period"]
        given = [(path, value) for path in paths for value in [_get_path(data, path)] if value is not None]
        where, period = given[0] if given else (None, ScheduleConfig().period)
        if count > 1:
            checked_number(f"{source}: {where} (a period of the earlier layout's gains)", period, **POSITIVE)
            _set_path(data, target, float(period) / count, source)
        elif scope:         # one rate in a run that would otherwise take its main run's adaptation period
            _set_path(data, target, ScheduleConfig().adaptation_period, source)
    _drop_emptied_gains(data, moves)
    return yaml.dump(data, Dumper=_FlowListDumper, sort_keys=False, default_flow_style=False, width=100,
                     allow_unicode=True), moves


def _merged(base, changes):
    """``base`` (a mapping) with ``changes`` merged in, key by key."""
    out = dict(base)
    for key, value in changes.items():
        out[key] = _merged(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def _include(extra, where, folder, included):
    """The mapping of an extra run with the changes of its ``include`` file
    under its own (the path: absolute, or relative to ``folder``, the
    working directory or experiments/)."""
    name = extra["include"]
    if not isinstance(name, str) or not name:
        raise InputError(f"{where}.include must be the path of a YAML file, got {name!r}")
    path = Path(name)
    candidates = [path] if path.is_absolute() else [Path(folder or ".") / path, Path.cwd() / path,
                                                    EXPERIMENTS_DIR / path]
    path = next((p for p in candidates if os.path.isfile(p)), None)     # (a name too long: none)
    if path is None:
        looked = ", ".join(str(p.parent) for p in candidates)
        raise InputError(f"{where}.include: no file {name!r} (looked in {looked})")
    try:
        info, text = path.stat(), path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"{where}.include: cannot read {path}: {' '.join(str(e).split())}") from None
    changes = _parse(text, f"{where}.include: {path}")
    if not isinstance(changes, dict) or "include" in changes:
        raise InputError(f"{where}.include: {path} must be a mapping of changes (without an include)")
    # the fields the file gives that the run's own mapping does not give again (those are the file's)
    own = _leaf_paths({k: v for k, v in extra.items() if k != "include"})
    given = {leaf for leaf in _leaf_paths(changes) if not any(_within(leaf, o) for o in own)}
    included.append((str(path.resolve()), info.st_mtime_ns, info.st_size, where, given))
    return _merged(changes, extra)


def _within(path, section):
    """Whether the dotted ``path`` is ``section`` or a field inside it."""
    return path == section or path.startswith(section + ".")


def _leaf_paths(mapping, prefix=""):
    """The dotted paths of the values of a nested mapping."""
    paths = set()
    for key, value in mapping.items():
        path = f"{prefix}{key}"
        paths |= _leaf_paths(value, path + ".") if isinstance(value, dict) and value else {path}
    return paths


def _naming_the_include(error, included, run_name):
    """``error`` (an InputError) with the include file of the run it is about: "from FILE" for a
    field ``extra_runs.X.PATH`` that the file of ``extra_runs.X.include`` gives (and the run's own
    mapping does not), "the run takes changes from FILE" for another error of that run
    (``in the run NAME_X``)."""
    text = str(error)
    for path, _, _, where, leaves in included:
        fields = re.findall(re.escape(where) + r"\.([\w.]+\w)", text)
        if any(_within(f, leaf) or _within(leaf, f) for f in fields for leaf in leaves):
            return InputError(f"{text} (from {where}.include: {path})")
        if f"(in the run {run_name}_{where.split('.', 1)[1]})" in text:
            return InputError(f"{text} (the run takes changes from {where}.include: {path})")
    return error


def loads_scenario(text, *, source="<string>", name="", folder=None):
    """Load a Scenario from a YAML string (``name``: its name if the text
    gives none) and check it (:func:`validate`); a malformed document, a key
    given twice, an unknown or ill-typed field or a value that is not
    allowed is an InputError naming ``source`` and the field, and a file of
    the earlier layout (one flat ``gains``) one that says where its fields
    went. ``folder``: where the extra runs' ``include`` files are looked for first."""
    return _from_document(text, _parse(text, source), source, name, folder)[0]


def _from_document(text, data, source, name, folder=None):
    """(loads_scenario of ``text`` whose YAML document ``data`` is parsed,
    the files it included: [(path, mtime_ns, size)])."""
    if data is None:
        raise InputError(f"{source}: the scenario file is empty (it gives no field)")
    moves = _earlier_layout(data) if isinstance(data, dict) else []
    if moves:
        shown_moves = ", ".join(f"{old} to {new}" for old, new in moves[:MOVES_SHOWN])
        more = f", and {len(moves) - MOVES_SHOWN} more" if len(moves) > MOVES_SHOWN else ""
        raise InputError(f"{source}: the controller's fields are in sections gains, law, schedule and "
                         f"diagnostics now (docs/scenarios.md); move {shown_moves}{more} "
                         "(dynmod convert FILE makes every move)")
    robot = data.get("robot") if isinstance(data, dict) else None
    if isinstance(robot, dict) and "held_joints" in robot:
        raise InputError(f"{source}: robot.held_joints: renamed robot.hold (the same {{joint: position}}; "
                         "the other joints are driven unless robot.joints names them; dynmod convert FILE "
                         "renames it)")
    included = []
    extra_runs = data.get("extra_runs") if isinstance(data, dict) else None
    if isinstance(extra_runs, dict) and any(isinstance(e, dict) and "include" in e for e in extra_runs.values()):
        try:
            data["extra_runs"] = {key: _include(e, f"extra_runs.{key}", folder, included)
                                  if isinstance(e, dict) and "include" in e else e for key, e in extra_runs.items()}
        except InputError as e:
            raise InputError(f"{source}: {e}") from None
        text = yaml.safe_dump(data, sort_keys=False)
    given = data.get("name") if isinstance(data, dict) else None
    run_name = given if isinstance(given, str) and given else name
    try:
        try:
            _check_fields(Scenario, data if data is not None else {}, "", _joints_of(data))
            scn = yaml_load_typed(schema=Scenario, data=text)
        except (RuntimeError, ValueError, TypeError) as e:
            raise InputError(f"{source}: {e}") from None
        if not scn.name:
            scn.name = name
        if folder is not None:
            _beside_the_file(scn, Path(folder))
        from .defaults import apply_defaults     # what the file left out, from its model
        apply_defaults(scn, data if isinstance(data, dict) else {}, source)
        validate(scn, source)
    except InputError as e:
        raise _naming_the_include(e, included, run_name) from None
    return scn, [entry[:3] for entry in included]


def _beside_the_file(scn, folder):
    """The model files and package folders a scenario names by a relative
    path (its own, its main run's changes and each extra run's), made
    absolute where they exist relative to the scenario's own ``folder`` (as
    ``extra_runs.X.include``); the others keep their path (found from the
    working directory or the project's models/)."""
    def beside(value, exists):
        if not value or Path(value).is_absolute() or value.startswith(("package://", "model://", "$", "~")):
            return value
        candidate = folder / value
        return str(candidate.resolve()) if exists(candidate) else value
    for part in (scn, scn.retuned, *scn.extra_runs.values()):
        robot, faults = part.robot, part.faults
        if robot is not None:
            robot.model = beside(robot.model, os.path.isfile)     # (os.path: a name too long is no file)
            robot.packages = {name: beside(path, os.path.isdir) for name, path in robot.packages.items()}
        if faults is not None:
            faults.controller_model = beside(faults.controller_model, os.path.isfile)


#: the largest scenario file read (a scenario is a description; the shipped ones are below 30 kB)
MAX_SCENARIO_BYTES = 1_000_000
_LOADED = {}          # (resolved path, mtime, size) -> (Scenario, its included files): each parsed once per process


def load_scenario(path):
    """Load a Scenario from a YAML file (see ``loads_scenario``; its name is
    the file's stem if the file gives none). The file must be UTF-8 text of
    at most :data:`MAX_SCENARIO_BYTES`; each file is read and checked once
    per process (again if it changes) and every call returns a copy of its own."""
    return copy.deepcopy(_loaded(path)[1])


def scenario_runs(path):
    """``variants(load_scenario(path))``: the runs of a scenario file, made
    once per process and version of the file (as the file is read once),
    every call a copy of its own."""
    key, template = _loaded(path)
    made = _RUNS.get(key)
    if made is None or made[0] is not template:
        if len(_RUNS) >= 64:
            _RUNS.clear()
        made = _RUNS[key] = (template, variants(copy.deepcopy(template)))
    return copy.deepcopy(made[1])


_RUNS = {}      # the file's key -> (the loaded scenario they were made of, its runs)


def _loaded(path):
    """(the file's key, the scenario as loaded and kept): load_scenario's
    reading and checks, once per version of the file."""
    path = Path(path)
    try:
        info = path.stat()
    except OSError as e:
        raise InputError(f"{path}: cannot read the scenario file ({e.strerror or e})") from None
    if path.is_dir():
        raise InputError(f"{path}: is a folder, not a scenario file")
    if not path.is_file():
        raise InputError(f"{path}: is not a regular file (a scenario is a YAML text file)")
    if info.st_size > MAX_SCENARIO_BYTES:
        raise InputError(f"{path}: the scenario file has {info.st_size / 1e6:.1f} MB; at most "
                         f"{MAX_SCENARIO_BYTES / 1e6:g} MB is read (a scenario describes a run, it holds no data)")
    key = (str(path.resolve()), info.st_mtime_ns, info.st_size)
    if key in _LOADED and not all(_unchanged(*f) for f in _LOADED[key][1]):
        del _LOADED[key]
    if key not in _LOADED:
        try:
            raw = path.read_bytes()
        except OSError as e:
            raise InputError(f"{path}: cannot read the scenario file ({e.strerror or e})") from None
        wide = next((name for bom, name in ((codecs.BOM_UTF32_LE, "UTF-32"), (codecs.BOM_UTF32_BE, "UTF-32"),
                                            (codecs.BOM_UTF16_LE, "UTF-16"), (codecs.BOM_UTF16_BE, "UTF-16"))
                     if raw.startswith(bom)), None)
        if wide:
            raise InputError(f"{path}: is {wide} text (its byte order mark says so); a scenario file is read "
                             "as UTF-8: save it so")
        if b"\0" in raw:
            raise InputError(f"{path}: is a binary file, not a YAML text")
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as e:
            raise InputError(f"{path}: is not UTF-8 text (byte 0x{raw[e.start]:02x} at offset {e.start})") from None
        data = _parse(text, path)
        if len(_LOADED) >= 64:
            _LOADED.clear()
        _LOADED[key] = _from_document(text, data, str(path), path.stem, path.parent)
    return key, _LOADED[key][0]


def _unchanged(path, mtime_ns, size):
    try:
        info = Path(path).stat()
    except OSError:
        return False
    return (info.st_mtime_ns, info.st_size) == (mtime_ns, size)


def experiment_files():
    """The experiment scenarios shipped in experiments/, by name."""
    return {p.stem: p for p in sorted(EXPERIMENTS_DIR.glob("*.yaml"))}


def scenario_path(name):
    """The scenario file a command names: the path as given (relative to the
    working directory), else, for ``experiments/...`` or a bare file name
    that is not there, the shipped file (``experiments/joint_direct.yaml``,
    ``experiments/examples/...``, ``joint_direct.yaml``: the checkout's, or
    the installed package's), as a model's ``models/...`` path is found, with
    a warning naming it. A path found nowhere is returned as given (the
    loader says what is wrong)."""
    path = Path(name)
    if os.path.lexists(path) or path.is_absolute():      # (os.path: False for a name too long, no OSError)
        return path
    shipped = (EXPERIMENTS_DIR.parent / path if path.parts[0] == "experiments" else
               EXPERIMENTS_DIR / path if len(path.parts) == 1 else None)
    if shipped is None or not os.path.isfile(shipped):
        return path
    warnings.warn(f"{name} is not in the working folder: the shipped {shipped} is read", stacklevel=2)
    return shipped


VARIANT_SUFFIXES = ("", "_kinematic", "_paper_gains", "_fast", "_robust", "_multirate")


def run_names(name, extra_keys):
    """The names of the runs of experiment ``name`` with extra runs
    ``extra_keys``, in :func:`variants`' order."""
    return [name + suffix for suffix in VARIANT_SUFFIXES] + [f"{name}_{key}" for key in extra_keys]


def names_in(path):
    """(the experiment's name, its run names, its aliases {alias: run})
    of a scenario file, read from its YAML document alone: what the command
    line needs to find which file holds a run, without loading and checking
    every file. A document these cannot be read from as they are (not a
    mapping, a name that is not text, a section that is not a mapping, ...)
    is loaded whole, which refuses it if it is not a scenario; the other
    checks of a file are made when it is loaded, i.e. when its runs are
    made or reported. Read once per version of the file."""
    path = Path(path)
    try:
        info = path.stat()
        version = (info.st_mtime_ns, info.st_size)
    except OSError:
        version = None
    name, runs, aliases = _names_of_version(path.resolve(), version)
    return name, list(runs), dict(aliases)


@functools.lru_cache(maxsize=64)
def _names_of_version(path, version):
    """names_in of one version (mtime, size) of the file ``path``, as tuples."""
    try:
        data = _parse(path.read_text(encoding="utf-8"), path)
    except (OSError, UnicodeDecodeError):
        data = None
    if isinstance(data, dict):
        name = data.get("name", "")
        name = (name or path.stem) if isinstance(name, str) else None     # (as the loader names a run)
        extra, aliases = data.get("extra_runs", {}), data.get("aliases", {})
        if (name is not None and isinstance(extra, dict) and isinstance(aliases, dict)
                and all(isinstance(k, str) for k in [*extra, *aliases, *aliases.values()])):
            runs = run_names(name, extra)
            if len(set(runs)) == len(runs) and not set(aliases) & set(runs):
                return name, tuple(runs), tuple(aliases.items())
    scn = load_scenario(path)
    return scn.name, tuple(scenario_runs(path)), tuple(scn.aliases.items())


def changes_of(changes):
    """The fields a partial scenario (``Retune``, ``ExtraRun``) sets, as a
    nested mapping in the scenario's layout (``reason``, ``on_demand``, ``include`` left out)."""
    out = {}
    for f in dataclasses.fields(changes):
        value = getattr(changes, f.name)
        if value is None or value == [] or value == {} or f.name in ("reason", "on_demand", "include"):
            continue
        if dataclasses.is_dataclass(value):
            value = changes_of(value)
            if not value:
                continue
        out[f.name] = value
    return out


def override(scn, changes, *, where="override"):
    """A copy of ``scn`` with ``changes`` applied: a nested mapping of its
    fields (values as in the YAML; unset fields unchanged, lists replaced),
    merged by ``yaml_load_typed(schema=..., data=..., defaults=scn)`` (the
    one override mechanism of the runs, the extra runs and the sweeps). An
    unknown or ill-typed field is a ValueError naming ``where`` and the field;
    the values are checked by :func:`validate` (``recipes.build`` and
    ``runner.run`` call it), not here."""
    _check_fields(type(scn), changes, where)
    return yaml_load_typed(schema=type(scn), data=yaml.safe_dump(changes), defaults=scn)


def at_duration(run, duration):
    """``run`` as a command makes it with ``--duration`` (None: its own duration): the one
    configuration of a run that the command's hash, its kept runs and the report compare."""
    return run if duration is None else override(run, {"duration": duration}, where="")


def default_runs(scn, runs=None):
    """The names of the runs ``dynmod reproduce NAME`` makes: every variant
    (``runs``: ``variants(scn)`` if already made) but the extra runs marked
    ``on_demand`` (long characterizations)."""
    on_demand = {f"{scn.name}_{key}" for key, extra in scn.extra_runs.items() if extra.on_demand}
    return [name for name in (variants(scn) if runs is None else runs) if name not in on_demand]


def variant_schedule(schedule, **changes):
    """The schedule changes of a variant (``NAME_fast``: the ``period``;
    ``NAME_multirate``: the ``adaptation_period``), with what of the file's
    schedule no longer fits them (as ``TickSchedule`` takes a schedule) at
    its default, tried in turn: the tick grid (0: the adaptation period, or
    the period / 40), the adaptation period of ``NAME_fast`` (0: the laws at
    every tick), both; ``NAME_multirate``'s adaptation period (its
    ``multirate_period``) becomes 0 only if it is not below the period. If
    none fits, the changes as they are (the run is refused, naming it)."""
    from ..control.schedule import TickSchedule

    def fits(more):
        try:
            TickSchedule.from_config(dataclasses.replace(schedule, **{**changes, **more}))
            return True
        except ValueError:
            return False
    defaults = [{}, {"grid": 0.0}]
    if "adaptation_period" not in changes:
        defaults += [{"adaptation_period": 0.0}, {"grid": 0.0, "adaptation_period": 0.0}]
    elif changes["adaptation_period"] >= schedule.period:      # NAME_multirate's, not below the period: one
        defaults += [{"adaptation_period": 0.0}]               # rate (one that does not divide it is refused)
    more = next((m for m in defaults if fits(m)), {})
    return {**changes, **more}


def variants(scn):
    """The six runs of a scenario (and its ``extra_runs``), as {run name: Scenario}
    (each a run: its own ``retuned`` and ``extra_runs`` empty)."""
    paper = copy.copy(scn)
    paper.retuned, paper.extra_runs = Retune(), {}
    main = override(paper, changes_of(scn.retuned), where="retuned")
    names = run_names(scn.name, scn.extra_runs)
    runs = dict(zip(names, (
        main,
        override(main, {"kinematic_baseline": True}),
        copy.deepcopy(paper),
        override(paper, {"schedule": variant_schedule(scn.schedule, period=scn.fast_period)}),
        override(paper, {"law": {"type": "robust"}}),
        override(paper, {"law": {"type": "robust"},
                         "schedule": variant_schedule(scn.schedule, adaptation_period=scn.multirate_period)}))))
    for name, (key, extra) in zip(names[len(VARIANT_SUFFIXES):], scn.extra_runs.items()):
        changes = changes_of(extra)
        changes["description"] = extra.description or ""      # an extra run's own (none: empty)
        run = override(main, changes, where=f"extra_runs.{key}")
        if extra.baseline_q_r is not None and not run.kinematic_baseline:
            raise InputError(f"extra_runs.{key}.baseline_q_r applies to a kinematic baseline "
                             "(set kinematic_baseline: true)")
        if name in runs:
            raise InputError(f"extra_runs.{key}: its run name {name} is taken by one of the six runs of every "
                             f"experiment ({', '.join(scn.name + s for s in VARIANT_SUFFIXES)}); choose another key")
        runs[name] = run
    for name, run in runs.items():
        run.name = name
    for alias, target in scn.aliases.items():
        if target not in runs or alias in runs:
            raise InputError(f"aliases.{alias}: must name one of the runs {sorted(runs)} "
                             f"and not be one itself, got {target!r}")
    return runs


# ---------------------------------------------------------------------------
# validation: every number and name of a scenario, checked where it is read
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class ModelFacts:
    """What the checks need of a model file: its joints (moving, after the
    held ones), frames and bodies, and what would keep a run from using it."""
    n: int
    frames: tuple
    bodies: tuple
    problem: str            # "" or why no run can use the model
    still: tuple = ()       # the moving joints whose velocity limit in the file is 0
    no_effort: tuple = ()   # the moving joints whose effort limit in the file is 0 (loaded without one)
    prismatic: tuple = ()   # the moving joints that are prismatic (their coordinate in m)


@functools.lru_cache(maxsize=32)
def _model_loaded(model):
    from ..models import load_model
    with warnings.catch_warnings():      # what the model needed (an actuator, a weld): the run's warnings say it
        warnings.simplefilter("ignore")
        return load_model(model)


def _model_plant(model):
    return _model_loaded(model)[0]


@functools.lru_cache(maxsize=32)
def _model_facts(model):
    from pydrake.multibody.tree import BodyIndex
    from ..models import frame_names, joint_names, velocity_units
    plant, info = _model_loaded(model)
    frames = tuple(frame_names(plant))
    bodies = tuple(sorted({plant.get_body(BodyIndex(i)).name() for i in range(1, plant.num_bodies())}))
    n = plant.num_velocities()
    problem = ""
    if n == 0:
        problem = "has no joint that moves" + (" (robot.hold holds every one)" if model.hold else "")
    else:
        M = plant.CalcMassMatrix(plant.CreateDefaultContext())
        if not np.all(np.isfinite(M)) or np.min(np.linalg.eigvalsh(M)) <= 1e-12 * max(1.0, np.max(np.abs(M))):
            problem = ("has a mass matrix that is not positive definite (at q = 0): every body a joint "
                       "moves needs a mass and moments of inertia about the joint's axis")
    from ..robot.closed import plant_limits
    # (the moving joints of a loaded model are revolute or prismatic: joint_names is in the order of v)
    still = tuple(name for name, limit in zip(joint_names(plant), plant_limits(plant)[1]) if limit == 0)
    prismatic = tuple(name for name, unit in zip(joint_names(plant), velocity_units(plant) if n else []) if unit == "m")
    return ModelFacts(n=n, frames=frames, bodies=bodies, problem=problem, still=still,
                      no_effort=tuple(info["zero_effort"]), prismatic=prismatic)


def model_facts(model, path):
    """The :class:`ModelFacts` of a RobotModel (an InputError naming
    ``path``, or the field of ``robot`` it cannot be loaded with, if no run
    can use it)."""
    from ..models import ModelError
    try:
        facts = _model_facts(model)
    except ModelError as e:
        if e.field == "model":
            raise InputError(f"{path}: cannot load {model.file!r}: {' '.join(str(e).split())[:400]}") from None
        raise InputError(f"robot.{e.field}: {' '.join(str(e).split())[:400]}") from None
    except Exception as e:          # a missing or malformed model file
        raise InputError(f"{path}: cannot load {model.file!r}: {' '.join(str(e).split())[:300]}") from None
    if facts.problem:
        raise InputError(f"{path}: {model.file} {facts.problem}")
    return facts


def robot_model(scn):
    """The RobotModel of a scenario's robot (an InputError naming the field of ``robot`` it refuses)."""
    from ..models import ModelError, RobotModel
    try:
        return RobotModel.from_config(scn.robot)
    except ModelError as e:
        raise InputError(f"robot.{e}") from None


def scenario_plant(scn, source="scenario"):
    """The plant of the scenario's robot (cached; an InputError naming the field if it cannot be loaded)."""
    try:
        model_facts(robot_model(scn), "robot.model")
    except InputError as e:
        raise InputError(f"{source}: {e}") from None
    return _model_plant(robot_model(scn))


def joint_count(scn, source="scenario"):
    """The number of driven joints of the scenario's robot (an InputError if it cannot be loaded or used)."""
    return scenario_plant(scn, source).num_velocities()


#: the checks of every field of ``FaultConfig`` (the relations to the rest of the scenario: ``_check_faults``)
FAULT_RULES = Rules("FaultConfig", {
    "seed": seed(), "sample_period": number(**NON_NEGATIVE),
    **{name: number(**NON_NEGATIVE) for name in (
        "joint_position_noise", "joint_velocity_noise", "encoder_quantization", "task_noise", "task_delay",
        "command_delay_max", "payload_mass", "payload_time")},
    "drop_probability": number(**PROBABILITY), "drop_burst": number(integer=True, low=1),
    "missed_tick_probability": number(**PROBABILITY), "payload_body": text(), "controller_model": text(),
    # a model error, not another robot: beyond 1000x Drake cannot parse the scaled file (inertias overflow)
    **{name: number(low=1e-3, high=1e3) for name in ("controller_mass_scale", "controller_length_scale")},
})

#: the checks of ``HardwareConfig`` (``dynmod run``): no value may switch a safety function off
#: (the watchdog, the velocity limits, the start check, the stop)
HARDWARE_RULES = Rules("HardwareConfig", {
    "robot_period": number(**POSITIVE),
    "speed_acceleration": number(**POSITIVE),
    "servo_lookahead": number(low=0.03, high=0.2),          # ur_rtde's range
    "servo_gain": number(low=100.0, high=2000.0),           # ur_rtde's range
    "stop_deceleration": number(low=1.0),                   # rad/s^2: a stop that stops
    "start_tolerance": number(low=0.0, low_open=True, high=0.2),    # rad
    "rest_velocity": number(low=0.0, low_open=True, high=0.1),      # rad/s
    "velocity_limit_scale": number(low=0.0, low_open=True, high=1.0),   # never above the model file's limits
    "watchdog_frequency": number(low=1.0),                  # Hz: a stall of at most 1 s
    "real_time_priority": number(integer=True, low=0, high=99),     # SCHED_FIFO's range (0: off)
})


def check_hardware(hw, where="hardware"):
    """The fields of a ``HardwareConfig`` (:data:`HARDWARE_RULES`), and a
    watchdog that the robot's own period does not trip."""
    check_fields(where, hw, HARDWARE_RULES)
    if hw.watchdog_frequency > 1.0 / hw.robot_period:
        raise InputError(f"{where}.watchdog_frequency must be at most 1 / {where}.robot_period = "
                         f"{1.0 / hw.robot_period:g} Hz (the loop kicks it once a period), got {hw.watchdog_frequency:g}")
    return hw


def _check_run_periods(scn, source, resolved):
    """Each run's outer period over a PI velocity vendor: a whole number of
    vendor ticks (``resolved``: the run's own, ``schedule.period``, only)."""
    vendor = scn.robot.vendor
    if vendor.type != "pi_velocity" or scn.robot.ideal_inner_loop:
        return
    periods = [("schedule.period", scn.schedule.period)]
    if not resolved:
        periods.append(("fast_period", scn.fast_period))
        changes = [("retuned", scn.retuned)] + [(f"extra_runs.{key}", extra) for key, extra in scn.extra_runs.items()]
        periods += [(f"{where}.schedule.period", c.schedule.period) for where, c in changes
                    if c.schedule is not None and c.schedule.period is not None]
    for path, period in periods:
        checked_multiple(f"{source}: {path}", period, vendor.period, "robot.vendor.period")


def validate(scn, source="scenario", *, resolved=False):
    """Check every number of a Scenario for finiteness and range, every name
    against what is allowed (the names of its runs are folder names), the
    lengths of the per-joint lists, the frames and bodies it names against
    its model, and what each of its runs needs (the relations between its
    fields); an InputError (one line: ``source``, the field path, what is
    allowed) for the first that is not. ``resolved``: ``scn`` is one run (a
    variant with its overrides), whose outer period is ``schedule.period``.
    Returns ``scn``."""
    try:
        _validate(scn, source, resolved)
    except InputError as e:
        text = str(e)
        raise InputError(text if text.startswith(f"{source}: ") else f"{source}: {text}") from None
    return scn


#: the checks of each field, by dataclass (the relations between fields: ``_validate``, ``_check_run``)
SCENARIO_RULES = Rules("Scenario", {
    "name": text(), "figures": text(), "description": text(), "controller": choice(*CONTROLLERS),
    "kinematic_baseline": flag(), "baseline_q_r": choice(*BASELINE_Q_R),
    "kinematics": choice(*KINEMATICS), "task_feedback": choice(*TASK_FEEDBACK),
    "duration": number(**POSITIVE), "q0": numbers_of(joints="each"), "fast_period": number(**POSITIVE),
    "multirate_period": number(**POSITIVE),
    "divergence_limit": number(**POSITIVE),
})
ROBOT_RULES = Rules("RobotConfig", {
    "model": text(), "task_frame": text(), "motor_gain": numbers_of(joints="per_joint", **POSITIVE),
    "base_pose": numbers_of(6, optional=True), "limits": flag(),
    "rotor_inertia": numbers_of(joints="per_joint", optional=True, **NON_NEGATIVE),
    "coulomb": numbers_of(joints="per_joint", optional=True, **NON_NEGATIVE),
    "coulomb_smoothing": number(**POSITIVE), "ideal_inner_loop": flag(), "start_holding": flag(),
})
VENDOR_RULES = Rules("VendorConfig", {
    "type": choice(*VENDORS), "period": number(**POSITIVE),
    "K_P": numbers_of(joints="per_joint", optional=True, **POSITIVE),
    "K_I": numbers_of(joints="per_joint", optional=True, **POSITIVE), "bandwidth": number(**NON_NEGATIVE),
    "K_D": numbers_of(joints="per_joint", optional=True, **POSITIVE),
    "velocity_reference": choice("interpolate", "difference", "zero"), "command_period": number(**NON_NEGATIVE),
    "command_delay_steps": number(integer=True, **NON_NEGATIVE),
    "voltage_limit": numbers_of(joints="per_joint", optional=True, **POSITIVE),
})
FLEXIBLE_RULES = Rules("FlexibleConfig", {
    "stiffness": numbers_of(joints="per_joint", optional=True, **POSITIVE),
    "rotor_damping": numbers_of(joints="per_joint", optional=True, **NON_NEGATIVE),
    "rotor_inertia_scale": number(**POSITIVE),
})
#: an extra run's own fields (its changes of the sections: ``_check_controller``; all of it
#: once more in each resolved run, ``_check_run_fields``)
EXTRA_RUN_RULES = Rules("ExtraRun", {
    "kinematics": choice(*KINEMATICS), "kinematic_baseline": flag(),
    "baseline_q_r": choice(*BASELINE_Q_R), "duration": number(**POSITIVE), "description": text(),
    "on_demand": flag(), "include": text(),
})


def _check_controller(where, run, n, *, partial=False):
    """The controller's sections (gains, law, schedule, diagnostics) of
    ``run`` (a Scenario or, ``partial``, a Retune or ExtraRun: unset fields
    skipped); ``where``: the prefix of the paths."""
    if run.gains is not None:
        check_gains(f"{where}gains", run.gains, n, partial=partial)
    if run.law is not None:
        check_law(f"{where}law", run.law, partial=partial)
    if run.schedule is not None:
        check_schedule(f"{where}schedule", run.schedule, partial=partial)
    if run.diagnostics is not None:
        check_diagnostics(f"{where}diagnostics", run.diagnostics, partial=partial)


@functools.lru_cache(maxsize=None)
def _sections(cls):
    """(field name, dataclass type) of the fields of ``cls`` that are sections."""
    hints = typing.get_type_hints(cls)
    return tuple((f.name, hints[f.name]) for f in dataclasses.fields(cls) if dataclasses.is_dataclass(hints[f.name]))


def _check_sections(obj, where=""):
    """Each section of ``obj`` (a dataclass) of its type (from Python, ``scn.schedule = None`` is refused
    naming schedule, not an AttributeError in a check)."""
    for name, kind in _sections(type(obj)):
        value = getattr(obj, name)
        if not isinstance(value, kind):
            raise InputError(f"{where}{name} must be a {kind.__name__} (a section of fields), got {shown(value)}")
        _check_sections(value, f"{where}{name}.")


def _validate(scn, source, resolved):
    _check_sections(scn)
    if scn.name:
        checked_name("name", scn.name, max_length=200 if resolved else 100)
    robot, vendor, flex = scn.robot, scn.robot.vendor, scn.robot.flexible
    check_fields("robot", robot, {"model": text()})
    for name in ("hold", "packages"):
        if not isinstance(getattr(robot, name), dict):
            raise InputError(f"robot.{name} must be a mapping of names, got {shown(getattr(robot, name))}")
    for joint, position in robot.hold.items():
        checked_number(f"robot.hold.{joint}", position)
    facts = model_facts(robot_model(scn), "robot.model")
    n = facts.n
    check_fields("", scn, SCENARIO_RULES, n)
    sim = scn.simulator
    from pydrake.systems.analysis import GetIntegrationSchemes
    checked_choice("simulator.integration_scheme", sim.integration_scheme, tuple(GetIntegrationSchemes()))
    checked_number("simulator.max_step_size", sim.max_step_size, **POSITIVE)
    checked_number("simulator.accuracy", sim.accuracy, **POSITIVE)
    checked_number("simulator.start_time", sim.start_time, high=0.0, low=0.0)
    checked_number("simulator.target_realtime_rate", sim.target_realtime_rate, **NON_NEGATIVE)
    check_fields("robot", robot, ROBOT_RULES, n)
    check_fields("robot.vendor", vendor, VENDOR_RULES, n)
    check_fields("robot.flexible", flex, FLEXIBLE_RULES, n)
    task = scn.controller in TASK_CONTROLLERS
    # a joint-space run reads no task frame (the replay draws its path if the model has it)
    if robot.task_frame not in facts.frames and (task or robot.task_frame != RobotConfig().task_frame):
        raise InputError(f"robot.task_frame: {robot.model} has no frame {shown(robot.task_frame)} "
                         f"(its frames: {', '.join(f for f in facts.frames if not f.startswith('_'))[:300]})")
    if not vendor.bandwidth and (not vendor.K_P or not vendor.K_I):
        raise InputError(f"robot.vendor.{'K_P' if not vendor.K_P else 'K_I'}: the vendor's gains (1 or one per "
                         "joint), or robot.vendor.bandwidth to size them from the model")
    if vendor.bandwidth and (vendor.K_P or vendor.K_I or vendor.K_D):
        raise InputError("robot.vendor.K_P: give either robot.vendor.bandwidth (the gains sized from the model) "
                         "or the gains, not both")
    if vendor.type == "pid_position" and not vendor.K_D and not vendor.bandwidth:
        raise InputError("robot.vendor.K_D: a pid_position vendor needs its derivative gains (1 or one per joint)")
    if vendor.K_D and vendor.type != "pid_position":
        raise InputError("robot.vendor.K_D is only used by a pid_position vendor")
    if flex.stiffness and robot.coulomb:
        raise InputError("robot.coulomb: Coulomb friction is not modelled for flexible joints")
    if flex.stiffness and robot.start_holding:
        raise InputError("robot.start_holding is not supported with flexible joints")
    _check_desired(scn, facts)
    _check_vendor(scn, n)
    # a limit of 0 in the file (often a placeholder) would hold its joints still under a drive that applies
    # the model's limits: the velocity command's saturation (PI velocity vendor), the torque's
    for joints, limit, applies in ((facts.still, "a velocity limit", robot.vendor.type == "pi_velocity"),
                                   (facts.no_effort, "an effort limit", True)):
        if joints and applies and robot.limits and not robot.ideal_inner_loop:
            raise InputError(f"robot.model: {robot.model} gives the joint{'s' if len(joints) > 1 else ''} "
                             f"{', '.join(joints)} {limit} of 0 (often a placeholder): a drive that applies the "
                             f"model's limits would hold {'them' if len(joints) > 1 else 'it'} still; give the "
                             "limit in the file, or set robot.limits: false")
    _check_controller("", scn, n)
    _check_controller("retuned.", scn.retuned, n, partial=True)
    for key, extra in scn.extra_runs.items():
        if scn.name:
            checked_name("extra_runs: a key", key)
        check_fields(f"extra_runs.{key}", extra, EXTRA_RUN_RULES, n, partial=True)
        _check_controller(f"extra_runs.{key}.", extra, n, partial=True)
    for alias in scn.aliases:
        checked_name("aliases: a key", alias)
    _check_faults(scn, facts)
    check_hardware(scn.hardware)
    _check_run_periods(scn, source, resolved)
    for name, run in ({scn.name: scn} if resolved else variants(scn)).items():
        try:
            if scn.name and not resolved:
                checked_name("the run name", name, max_length=200)
            if run is not scn:
                run_facts = facts
                if robot_model(run) != robot_model(scn):      # a run of its own model
                    where = _own_model_field(scn, name)
                    run_facts = model_facts(robot_model(run), where)
                    if run_facts.n != n:
                        raise InputError(f"{where}: the run's robot ({run.robot.model}) drives {run_facts.n} "
                                         f"joints, the scenario's ({scn.robot.model}) {n}: a run's own model "
                                         "must drive as many joints")
                _check_run_fields(run, n, run_facts)
            _check_run(run)
        except InputError as e:
            raise InputError(str(e) if resolved else f"{e} (in the run {name})") from None


def _own_model_field(scn, run_name):
    """The field that gives the run ``run_name`` a model of its own: an extra
    run's ``robot`` changes, else the main run's (``retuned``)."""
    key = next((k for k in scn.extra_runs if run_name == f"{scn.name}_{k}"), None)
    own = scn.extra_runs[key].robot if key is not None else None
    if own is not None and any(getattr(own, f, None) for f in ("model", "joints", "hold", "packages")):
        scope, changed = f"extra_runs.{key}", own
    else:
        scope, changed = "retuned", scn.retuned.robot
    return f"{scope}.robot." + ("model" if changed is not None and changed.model else "joints/hold")


def _check_faults(scn, facts):
    """The faults' fields, and what they need of the controller and the model."""
    f = scn.faults
    check_fields("faults", f, FAULT_RULES)
    if (f.task_noise or f.task_delay) and scn.controller not in TASK_CONTROLLERS:
        raise InputError(f"faults.{'task_noise' if f.task_noise else 'task_delay'}: the task-space sensor's "
                         f"faults need a task-space controller (controller {scn.controller} reads the joints)")
    if f.task_delay:
        sample = f.sample_period or scn.robot.vendor.period
        checked_multiple("faults.task_delay", f.task_delay, sample,
                         "faults.sample_period" if f.sample_period else "robot.vendor.period")
    if f.payload_mass and f.payload_body and f.payload_body not in facts.bodies:
        raise InputError(f"faults.payload_body: {scn.robot.model} has no body {shown(f.payload_body)} "
                         f"(its bodies: {', '.join(facts.bodies)[:300]})")
    if f.controller_model:
        own = model_facts(dataclasses.replace(robot_model(scn), file=f.controller_model), "faults.controller_model")
        if own.n != facts.n:
            raise InputError(f"faults.controller_model: {f.controller_model} has {own.n} joints, the robot "
                             f"{scn.robot.model} {facts.n}")


def _check_desired(run, facts):
    """The desired trajectory of a run: one entry (or one per coordinate) of the joints or of the
    task-space target; ``degrees`` only where every coordinate is an angle."""
    task = run.controller in TASK_CONTROLLERS
    check_sinusoid("desired", run.desired, 3 if task else facts.n)
    if task and run.desired.degrees:
        raise InputError(f"desired.degrees: a task-space target is in m (controller {run.controller}); "
                         "degrees applies to joint angles")
    if run.desired.degrees and facts.prismatic:
        raise InputError(f"desired.degrees: the joint{'s' * (len(facts.prismatic) > 1)} "
                         f"{', '.join(facts.prismatic)} of {run.robot.model} {'are' if len(facts.prismatic) > 1 else 'is'} "
                         "prismatic (desired in m); degrees applies to joint angles: give the desired in rad "
                         "and m (degrees: false)")


def _check_run_fields(run, n, facts):
    """The fields of one resolved run that its changes may have set (the
    file's own are checked by ``_validate``)."""
    check_fields("", run, SCENARIO_RULES, n)
    check_fields("robot", run.robot, ROBOT_RULES, n)
    check_fields("robot.vendor", run.robot.vendor, VENDOR_RULES, n)
    check_fields("robot.flexible", run.robot.flexible, FLEXIBLE_RULES, n)
    _check_desired(run, facts)
    _check_controller("", run, n)
    _check_faults(run, facts)
    check_hardware(run.hardware)


def _check_vendor(scn, n):
    """The vendor's gains against the model: sized from its bandwidth
    (refused beyond what the period allows with margin) or given (refused
    if they make the discrete vendor loop unstable where the run goes)."""
    robot, vendor = scn.robot, scn.robot.vendor
    if robot.flexible.stiffness or robot.ideal_inner_loop:
        if vendor.bandwidth:
            raise InputError("robot.vendor.bandwidth: sizes the vendor of a rigid robot (not with "
                             "robot.flexible or robot.ideal_inner_loop); give the gains")
        return
    from ..validation import per_joint
    from .recipes import run_configurations, vendor_arguments
    arguments = vendor_arguments(vendor, n, scn.schedule.period)
    try:
        _vendor_check(robot_model(scn),
                      tuple(sorted((k, tuple(np.atleast_1d(v)) if isinstance(v, (list, np.ndarray)) else v)
                                   for k, v in arguments.items() if v is not None)),
                      tuple(per_joint("robot.motor_gain", robot.motor_gain, n)),
                      tuple(map(tuple, run_configurations(scn))))
    except ValueError as e:
        from ..robot.closed import GainsTooSmall, PeriodTooShort
        field = ".period" if isinstance(e, PeriodTooShort) else "" if isinstance(e, GainsTooSmall) else (
            ".bandwidth" if vendor.bandwidth else ".K_P" if vendor.type == "pi_velocity" else ".K_D")
        raise InputError(f"robot.vendor{field}: {e}") from None


@functools.lru_cache(maxsize=64)
def _vendor_check(model, vendor, motor_gain, configurations):
    from ..robot.closed import sized_vendor
    return sized_vendor(_model_plant(model), dict(vendor), np.asarray(motor_gain), np.array(configurations))


#: the most integrator steps or vendor ticks a run may take: more would be days of computing (each
#: costs microseconds), and a run as long as that is a slip of the exponent (docs/reliability.md, section 4)
MOST_STEPS = 1e10


def shortest_wait(run):
    """(outer period, vendor command delay) of ``run``, s: its duration must exceed both."""
    vendor = run.robot.vendor
    return run.schedule.period, vendor.command_delay_steps * vendor.period


def check_fits_run(run, duration_field="duration"):
    """Refuse (InputError) an outer period or a vendor command delay as long
    as the run or longer: the controller would tick only at t = 0, or no
    command would reach the joints (and the delay line, one sample per vendor
    tick, would cost its length at every tick), and a run of more than
    :data:`MOST_STEPS` steps."""
    period, delay = shortest_wait(run)
    vendor = run.robot.vendor
    step = min(run.simulator.max_step_size, vendor.period)
    if run.duration / step > MOST_STEPS:
        raise InputError(f"the run's {duration_field} ({run.duration:g} s) is {run.duration / step:.3g} steps of "
                         f"{step:g} s (the shorter of simulator.max_step_size and robot.vendor.period), more than "
                         f"{MOST_STEPS:.0e}: days of computing at the microseconds a step costs")
    if period >= run.duration:
        raise InputError(f"schedule.period ({period:g} s) must be below the run's {duration_field} "
                         f"({run.duration:g} s): the outer loop would tick only at t = 0")
    if delay >= run.duration:
        raise InputError(f"robot.vendor.command_delay_steps ({vendor.command_delay_steps} vendor ticks = {delay:g} s) "
                         f"must be below the run's {duration_field} ({run.duration:g} s): no command would reach "
                         "the joints")


def _check_run(run):
    """What one run (a variant with its overrides) needs of its fields together."""
    g, sc, robot, vendor, f = run.gains, run.schedule, run.robot, run.robot.vendor, run.faults
    check_tick_grid("schedule", sc.period, sc.jitter, sc.grid)
    if run.controller in TASK_CONTROLLERS and run.controller != "filter_regulation":
        check_observer_gains("gains", g.beta, g.gamma)
    if run.controller in TASK_CONTROLLERS:
        check_kinematics(run.kinematics, _model_facts(robot_model(run)).n, run.robot.model)
    check_run_choices(run.controller, run.task_feedback, run.kinematic_baseline, run.baseline_q_r, vendor.type)
    if robot.ideal_inner_loop:
        if vendor.type != "pid_position" or vendor.velocity_reference != "interpolate":
            raise InputError("robot.ideal_inner_loop follows the reference of a pid_position vendor "
                             "with velocity_reference: interpolate")
        if robot.flexible.stiffness:
            raise InputError("robot.ideal_inner_loop is a rigid-joint analysis (no flexible joints)")
        if f.payload_mass:
            raise InputError("faults.payload_mass needs a plant (not robot.ideal_inner_loop)")
    check_fits_run(run)
    if f.drop_probability or f.command_delay_max:
        shortest = sc.period * (1.0 - sc.jitter)
        if f.command_delay_max >= shortest:
            raise InputError(f"faults.command_delay_max ({f.command_delay_max:g} s) must be below the shortest "
                             f"outer period ({shortest:.4g} s)")
    if g.a_d0 or len(g.Gamma_d) != 1:
        p = _parameter_count(robot_model(run), bool(g.coulomb_columns), run.diagnostics.regressor_columns)
        if g.a_d0 and len(g.a_d0) != p:
            raise InputError(f"gains.a_d0 must be {p} finite numbers (one per base parameter of "
                             f"{robot.model}), got {len(g.a_d0)}")
        if len(g.Gamma_d) not in (1, p):
            raise InputError(f"gains.Gamma_d must be 1 or {p} finite numbers > 0 (one per base parameter of "
                             f"{robot.model}), got {len(g.Gamma_d)}")
    if not run.kinematic_baseline:
        _check_dynamic_loop(run)


def _check_dynamic_loop(run):
    """What the dynamic loop of a run (not the kinematic controller) needs
    of its fields together, as its constructor (``control.dynamic``) does."""
    g, sc = run.gains, run.schedule
    if run.diagnostics.skip_late and TickSchedule.from_config(sc).adaptation_ratio:
        raise InputError(f"diagnostics.skip_late is a diagnostic of the one-rate loop (this run has "
                         f"schedule.adaptation_period = {sc.adaptation_period:g} s)")
    check_robust_diagnostics("diagnostics", run.diagnostics, run.law.type)
    if run.controller in ("joint_composite", "joint_composite_cf"):
        if run.robot.vendor.type != "pi_velocity":
            raise InputError(f"controller: {run.controller} (composite adaptation, Sec. IV-B) needs a pi_velocity "
                             f"vendor, got robot.vendor.type {shown(run.robot.vendor.type)}")
        if run.controller == "joint_composite_cf":
            for gain, bar in (("Lambda", "Lambda_bar"), ("Lambda_I", "Lambda_I_bar"), ("Gamma_d", "Gamma_bar")):
                start, bound = max(getattr(g, gain)), getattr(g, bar)
                if start > bound:
                    raise InputError(f"gains.{gain} (up to {start:g}) must not exceed its CF upper bound "
                                     f"gains.{bar} = {bound:g}")


@functools.lru_cache(maxsize=16)
def _parameter_count(model, coulomb, columns):
    """The number of base parameters a_d of the regressor of a RobotModel."""
    from ..control.controller import RigidBodyColumns
    from ..control.regressors import DynamicRegressor
    regressor = DynamicRegressor(_model_plant(model), coulomb=coulomb)
    return (RigidBodyColumns(regressor) if columns == "rigid_body" else regressor).num_params


def input_files(scn):
    """The files a run reads besides its scenario: the robot's model file
    and the controller's own (``faults.controller_model``), resolved, each
    followed by the files it ``<include>``s."""
    from ..models import included_files, model_path
    model = robot_model(scn)
    files = [model] + ([dataclasses.replace(model, file=scn.faults.controller_model)]
                       if scn.faults.controller_model else [])
    return [path for f in files for path in [model_path(f)] + included_files(f)]


@functools.lru_cache(maxsize=64)
def _file_digest(path, mtime_ns, size):
    import hashlib
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def files_digest(paths):
    """A digest of the content of ``paths`` (each read once per process while it is unchanged)."""
    import hashlib
    parts = []
    for p in paths:
        info = Path(p).stat()
        parts.append(f"{Path(p).name}:{_file_digest(str(p), info.st_mtime_ns, info.st_size)}")
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()


#: the fields of a run that do not change what it computes (its texts and the other runs of its file)
NOT_IN_THE_IDENTITY = ("description", "figures", "aliases")


def config_hash(scn, context=""):
    """The identity of a resolved run (after the variants and every
    override): a hash of the fields that make it (its RunConfig without
    NOT_IN_THE_IDENTITY: neither the file's other runs nor its texts), of the
    content of every file it reads (:func:`input_files`) and of ``context``
    (what else decides the run, e.g. the robot of ``dynmod run``), the same
    on every machine. It is the one "same configuration" test: of ``dynmod
    reproduce``'s run folders, the studies' stored tasks (``engine.TaskStore``)
    and the maps' rows (``sweep.cell_config``)."""
    import hashlib
    from pydrake.common.yaml import yaml_dump_typed
    run = RunConfig(**{f.name: getattr(scn, f.name) for f in dataclasses.fields(RunConfig)
                       if f.name not in NOT_IN_THE_IDENTITY})
    text = "\n".join([yaml_dump_typed(run, schema=RunConfig), files_digest(input_files(scn)), context])
    return hashlib.sha256(text.encode()).hexdigest()[:16]


#: the checks of each dataclass of a scenario (the loader's type errors use them too)
FIELD_RULES = {Scenario: SCENARIO_RULES, RunConfig: SCENARIO_RULES, RobotConfig: ROBOT_RULES,
               VendorConfig: VENDOR_RULES, FlexibleConfig: FLEXIBLE_RULES, Gains: GAIN_RULES,
               LawConfig: LAW_RULES, RobustLawConfig: ROBUST_LAW_RULES, ScheduleConfig: SCHEDULE_RULES,
               DiagnosticsConfig: DIAGNOSTICS_RULES,
               Retune: Rules("Retune", {**SCENARIO_RULES, "reason": text()}),
               ExtraRun: Rules("ExtraRun", {**SCENARIO_RULES, **EXTRA_RUN_RULES}),
               FaultConfig: FAULT_RULES, HardwareConfig: HARDWARE_RULES, Sinusoid: SINUSOID_RULES}
