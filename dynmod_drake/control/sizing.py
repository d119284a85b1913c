r"""Outer-loop gains sized from the model and the period, for a robot whose
user gives none (a scenario without ``gains``, ``OuterLoopController`` with
``gains=None``).

The choices, and why (docs/own_robot.md has the measurements):

* **the robust sampled-data law** (``law: robust``, docs/robust_law.md): its
  applied step stays stable at every tick whatever the compensation's size;
* **a_d_hat(0) = the model file's parameters** (the base parameters of the
  controller's own model, including the rotor inertia it assumes): the file
  is what a user has, and from it the compensation Y_d a_d_hat has the right
  shape from the first tick; what the loop must find is its scale w (the
  vendor's hidden 1/(K K_P)), which starts at 0 (no compensation);
* **Lambda per joint from the sampled-data index** (docs/sampled_data.md,
  section 2): T Lambda_i tau_i^2 = :data:`INDEX_TARGET` with tau_i the
  largest |compensation| the model asks for on joint i along the desired
  trajectory, tau = Y_d(q_d, q_d', q_d', q_d'') a_d (over one period, or
  :data:`HORIZON` seconds), floored at :data:`TAU_FLOOR` of the largest
  joint's. The index is then at most 0.3 on the desired trajectory, below
  the practical bound 1 of a held command (section 2.4) with a factor 3 of
  margin. The floor: on a joint the motion hardly loads (a base yaw, a
  wrist) the velocity residual of the held command (about T |q_r''| at the
  tick that samples it) is as large as the drive's own lag, and w_hat,
  adapting as fast as on the loaded joints, learns to lead by it
  (example-robot-data's Kinova at a 10 Hz vendor: its base joint's w_hat at
  5-10 times 1/(K K_P), the joint's error 1.7 times the kinematic
  controller's); with the floor those joints adapt at most
  (1 / 0.3)^2 = 11 times slower than the most loaded one;
* **Gamma_d** :data:`GAMMA_D` times the paper's 0.5: a_d_hat starts at the
  model's values and only corrects them slowly;
* everything else is the paper's (``Gains()``; alpha_bar 2, Lambda_I 100,
  w_I0 1), the kinematic baseline with the same period and kinematic loop.
"""
import warnings

import numpy as np

from .config import Gains, LawConfig, ScheduleConfig
from .regressors import DynamicRegressor, serial_blas
from ..validation import positive_scalar

#: The sampled-data index T Lambda_i tau_i^2 the sized Lambda gives on the desired trajectory.
INDEX_TARGET = 0.3
#: A joint's tau for sizing is at least this fraction of the largest joint's.
TAU_FLOOR = 0.3
#: Gamma_d of the sized gains (the paper's default is 0.5).
GAMMA_D = 0.01
#: Seconds of a desired trajectory without a period over which tau is taken.
HORIZON = 10.0
#: Samples of the desired trajectory.
SAMPLES = 400


def compensation_along(regressor, desired, *, samples=SAMPLES):
    """(t, tau): the model's compensation tau = Y_d(q_d, q_d', q_d', q_d'') a_d
    (the regressor's own a_true: the model file's parameters) at ``samples``
    times of one period of ``desired`` (a Sinusoid; :data:`HORIZON` seconds
    if it has no period)."""
    span = desired.period() or HORIZON
    t = np.linspace(0.0, span, samples, endpoint=False)
    tau = np.array([regressor(y, dy, dy, ddy) @ regressor.a_true for y, dy, ddy in map(desired, t)])
    return t, tau


def size_gains(*, regressor, desired, period):
    """The sized configuration (module docstring) as the changes of each
    section, {"gains": {field: value}, "law": {"type": "robust"}}, and a
    report {rule, index_target, period, tau_max, Lambda, ...} for the run's
    metrics. ``regressor``: the DynamicRegressor of the controller's model;
    ``desired``: the joint-space Sinusoid q_d; ``period``: the outer period T."""
    T = float(period)
    # (a trajectory too fast for numbers, omega 1e200: gains that are not finite, which the caller refuses,
    # without numpy's overflow warning before its line)
    with serial_blas(), np.errstate(over="ignore", invalid="ignore"):
        _, tau = compensation_along(regressor, desired)
        tau_max = np.max(np.abs(tau), axis=0)
        tau_ref = np.maximum(tau_max, TAU_FLOOR * max(float(np.max(tau_max)), 1e-12))
        Lambda = INDEX_TARGET / (T * tau_ref ** 2)
    fields = dict(gains=dict(Lambda=Lambda.tolist(), a_d0=regressor.a_true.tolist(), Gamma_d=[GAMMA_D]),
                  law=dict(type="robust"))
    report = dict(rule="T Lambda_i tau_i^2 = index_target, tau_i = max |Y_d a_d of the model| along q_d",
                  index_target=INDEX_TARGET, period=T, tau_max=tau_max.tolist(), tau_floor=TAU_FLOOR,
                  Lambda=Lambda.tolist(), a_d0="the model file's base parameters", Gamma_d=GAMMA_D, law="robust")
    return fields, report


def sizing_reason(report):
    """One line saying which gains were chosen and why (a Retune's reason)."""
    return (f"sized from the model at T = {report['period']:g} s (no gains given): the robust law, a_d_hat(0) = "
            f"the model file's parameters, Gamma_d {report['Gamma_d']:g}, Lambda_i so that the sampled-data index "
            f"T Lambda_i tau_i^2 is {report['index_target']:g} with tau_i the model's largest compensation on "
            f"the desired trajectory ({', '.join(f'{x:.3g}' for x in report['tau_max'])} N m), at least "
            f"{report['tau_floor']:g} of the largest joint's")


def sized_controller(model, desired, *, period=None):
    """The controller's configuration sized from a model (a RobotModel or a
    model file) for a joint-space Sinusoid ``desired`` at the outer
    ``period`` (default: the paper's 20 ms), as the keyword arguments of
    ``OuterLoopController``: {"gains": Gains, "law": LawConfig, "schedule":
    ScheduleConfig} (the rest the paper's)."""
    from ..models import RobotModel, load_plant
    from .trajectories import Sinusoid
    if not isinstance(desired, Sinusoid):
        raise ValueError("sized_controller sizes along a Sinusoid desired trajectory (joint space)")
    period = ScheduleConfig().period if period is None else positive_scalar("period", period)
    with warnings.catch_warnings():        # what the model needed: the robot's own load says it
        warnings.simplefilter("ignore")
        plant = load_plant(RobotModel.of(model))
    if desired.size != plant.num_velocities():
        raise ValueError(f"sized_controller: desired gives {desired.size} joints, the model drives "
                         f"{plant.num_velocities()} (a joint-space Sinusoid of one entry per driven joint)")
    fields, _ = size_gains(regressor=DynamicRegressor(plant), desired=desired, period=period)
    return dict(gains=Gains(**fields["gains"]), law=LawConfig(**fields["law"]), schedule=ScheduleConfig(period=period))
