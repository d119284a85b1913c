"""What a scenario leaves out, filled in from its model (one place, called by
the scenario loader): the vendor's gains sized for ``robot.vendor.bandwidth``
(the gains left empty, the motor gain 1), q0 at the model's zero
configuration when the file gives none, ``kinematics: known`` for each
task-space run on another model than the paper's arm, the default swing of every driven
joint when there is no ``desired`` either (joint space), and the outer loop's
gains and law sized from the model and the period when the file gives none of
``gains``, ``law`` and ``retuned`` (:mod:`dynmod_drake.control.sizing`; the
sized values are the main run's ``retuned`` with the reason, so that
``NAME_paper_gains`` keeps the paper's gains)."""
import copy
import functools
import warnings

import numpy as np
import yaml
from pydrake.common.yaml import yaml_load_typed

from ..control.controller import JOINT_CONTROLLERS
from ..control.regressors import DynamicRegressor
from ..control.sizing import size_gains, sizing_reason
from ..control.trajectories import Sinusoid, swing
from ..models import velocity_units
from ..validation import InputError, check_sinusoid, checked_numbers


def apply_defaults(scn, data, source):
    """Fill in ``scn`` (loaded from the mapping ``data``) what the file left
    out (module docstring); an InputError for what cannot go together."""
    from .scenarios import Retune, scenario_plant
    robot = data.get("robot") if isinstance(data.get("robot"), dict) else {}
    vendor = robot.get("vendor") if isinstance(robot.get("vendor"), dict) else {}
    if vendor.get("bandwidth"):
        given = [k for k in ("K_P", "K_I", "K_D") if k in vendor]
        if given:
            raise InputError(f"{source}: robot.vendor.{given[0]}: give either robot.vendor.bandwidth (the gains "
                             "sized from the model) or the gains, not both")
        scn.robot.vendor.K_P, scn.robot.vendor.K_I, scn.robot.vendor.K_D = [], [], []
        if "motor_gain" not in robot:
            scn.robot.motor_gain = [1.0]
    if "q0" not in data or ("motor_gain" not in robot and len(scn.robot.motor_gain) > 1):
        n = scenario_plant(scn, source).num_velocities()
        if "q0" not in data:              # the model's zero configuration, whatever its joints
            scn.q0 = [0.0] * n
        if "motor_gain" not in robot and len(scn.robot.motor_gain) not in (1, n):
            raise InputError(f"{source}: robot.motor_gain is not given and its default, the paper arm's "
                             f"{scn.robot.motor_gain}, does not fit the {n} joints of {scn.robot.model}: give "
                             "robot.motor_gain, or robot.vendor.bandwidth (the vendor sized from the model, "
                             "motor gain 1)")
    joint_space = scn.controller in JOINT_CONTROLLERS
    if "kinematics" not in data:
        _default_kinematics(scn)
    # a file that configures no controller gets all of it: the swing and the sized gains
    unconfigured = not {"gains", "law", "retuned"} & set(data)
    if joint_space and unconfigured and "desired" not in data:
        plant = scenario_plant(scn, source)
        n = plant.num_velocities()
        try:        # what the swing is made of is checked first (the checks after it would name the swing)
            checked_numbers("q0", scn.q0, lengths=(n,))
        except InputError as e:
            raise InputError(f"{source}: {e} (one per driven joint)") from None
        scn.desired = swing(scn.q0, lower=plant.GetPositionLowerLimits(), upper=plant.GetPositionUpperLimits(),
                            prismatic=[unit == "m" for unit in velocity_units(plant)])
    if joint_space and unconfigured:
        try:        # what the sizing reads is checked first
            checked_numbers("q0", scn.q0)
            check_sinusoid("desired", scn.desired)
        except InputError as e:
            raise InputError(f"{source}: {e}") from None
    if joint_space and unconfigured and scn.desired.size == len(scn.q0):
        fields, report = sized_gains(scn, source)
        numbers = [v for changes in fields.values() for value in changes.values()
                   for v in (value if isinstance(value, (list, tuple)) else [value])
                   if isinstance(v, float)]
        if not np.all(np.isfinite(numbers)) or not all(v > 0 for v in fields["gains"]["Lambda"]):
            # (tau finite but tau^2 beyond a float, omega or amplitude 1e100: a Lambda of 0)
            raise InputError(f"{source}: the outer loop's gains sized from the model and desired are not finite "
                             f"(desired: amplitude {scn.desired.amplitude}, omega {scn.desired.omega:g}): give a "
                             "desired trajectory the robot can follow, or the gains")
        scn.retuned = yaml_load_typed(schema=Retune, data=yaml.safe_dump(dict(fields, reason=sizing_reason(report))))


def _default_kinematics(scn):
    """``kinematics`` of each run that leaves it out, a task-space run's:
    ``known`` on another model than the paper's arm (the arm's a_k = [l2,
    l3, lE] means nothing there), ``arm3`` on the arm; the main run and each
    extra run by the controller and model they run, not only the file's."""
    from .scenarios import Retune, changes_of, override

    def wanted(run):
        return "arm3" if _is_paper_arm(run) else "known"
    if scn.controller not in JOINT_CONTROLLERS:
        scn.kinematics = wanted(scn)
    paper = copy.copy(scn)
    paper.retuned, paper.extra_runs = Retune(), {}
    try:
        main = override(paper, changes_of(scn.retuned), where="retuned")
        if scn.retuned.kinematics is None and main.controller not in JOINT_CONTROLLERS \
                and wanted(main) != main.kinematics:
            scn.retuned.kinematics = main.kinematics = wanted(main)
        for extra in scn.extra_runs.values():
            if extra.kinematics is None:
                run = override(main, changes_of(extra))
                if run.controller not in JOINT_CONTROLLERS and wanted(run) != run.kinematics:
                    extra.kinematics = wanted(run)
    except (InputError, ValueError):            # a field the checks name
        pass


def _is_paper_arm(scn):
    """Whether the scenario's robot is the paper's 3-DOF arm (models/arm3.sdf)."""
    from ..models import ARM3_SDF, model_path
    from .scenarios import robot_model
    try:
        return model_path(robot_model(scn)).resolve() == ARM3_SDF.resolve()      # package:// too
    except Exception:           # not found: the loader says so
        return True


def _key(scn):
    from .scenarios import robot_model
    d = scn.desired
    return (robot_model(scn), tuple(d.bias), tuple(d.amplitude), float(d.omega), tuple(d.phase), bool(d.degrees),
            float(scn.schedule.period))


@functools.lru_cache(maxsize=16)
def _sized(key):
    from ..models import load_plant
    model, bias, amplitude, omega, phase, degrees, period = key
    desired = Sinusoid(bias=list(bias), amplitude=list(amplitude), omega=omega, phase=list(phase), degrees=degrees)
    with warnings.catch_warnings():        # what the model needed: the robot's own load says it in the run
        warnings.simplefilter("ignore")
        plant = load_plant(model)
    return size_gains(regressor=DynamicRegressor(plant), desired=desired, period=period)


def sized_gains(scn, source="scenario"):
    """({section: {field: value}}, report) sized for the scenario's robot,
    desired trajectory and ``schedule.period`` (cached)."""
    from .scenarios import scenario_plant
    scenario_plant(scn, source)          # an InputError naming the field if the model cannot be loaded
    return _sized(_key(scn))


def gains_sizing(scn):
    """The sizing report if ``scn`` (one run) uses the gains sized from its
    model, else None."""
    if scn.controller not in JOINT_CONTROLLERS or scn.desired.size != len(scn.q0):
        return None
    fields, report = sized_gains(scn)
    sections = {"gains": scn.gains, "law": scn.law}
    if all(getattr(sections[section], k) == v for section, changes in fields.items() for k, v in changes.items()):
        return report
    return None
