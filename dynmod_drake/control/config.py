"""The outer-loop controller's configuration: one dataclass per concept, the
defaults the paper's values (lists with one entry are broadcast over the
joints). A scenario composes them (``harness.scenarios.Scenario``: the
sections ``gains``, ``law``, ``schedule`` and ``diagnostics``) and
:class:`~dynmod_drake.control.controller.OuterLoopController` takes them as
they are:

* :class:`Gains`: the paper's gains and initial estimates (each recipe reads
  the fields of its equations and ignores the others);
* :class:`LawConfig`: the adaptation laws, ``paper`` or ``robust`` with the
  robust law's settings under it (:class:`RobustLawConfig`,
  docs/robust_law.md, section 4);
* :class:`ScheduleConfig`: when the outer loop ticks (the outer period, its
  seeded jitter, the event grid);
* :class:`DiagnosticsConfig`: switches that take the controller away from the
  paper's on purpose, to find out where a gap comes from
  (docs/robust_law.md, section 5); all off by default, and a controller with
  all of them off carries none of them.
"""
import dataclasses
from dataclasses import dataclass, field
from typing import List

#: the task-space kinematics: the paper's arm (a_k = [l2, l3, lE] estimated) or the model's own
KINEMATICS = ("arm3", "known")
#: the observer-based schemes' feedback: the observer's x_o (eq. 21) or the measured x (Sec. VI)
TASK_FEEDBACK = ("observer", "measured")
#: the kinematic baseline's q_r over a PID position vendor: integrated q_r', or the q_r of eq. (45)
BASELINE_Q_R = ("integrated", "eq45")
#: the vendor loops: PI on the velocity (eq. 6), PID on the position (eq. 42)
VENDORS = ("pi_velocity", "pid_position")


@dataclass
class Gains:
    """The paper's gains and initial estimates."""
    # dynamic loop (eqs. 15-17, 23; 48-52 over a PID position vendor)
    Lambda: List[float] = field(default_factory=lambda: [0.5])     # w_hat law, eq. (15)
    Gamma_d: List[float] = field(default_factory=lambda: [0.5])    # a_d_hat law, eq. (16)
    Lambda_I: List[float] = field(default_factory=lambda: [100.0])  # w_I_hat law, eq. (17)
    Lambda_P: List[float] = field(default_factory=lambda: [100.0])  # w_P_hat law, eq. (51)
    K_c: List[float] = field(default_factory=lambda: [0.8])         # eqs. (43)-(45), condition (58)
    w0: List[float] = field(default_factory=lambda: [0.0])
    w_I0: List[float] = field(default_factory=lambda: [1.0])
    w_P0: List[float] = field(default_factory=lambda: [1.0])
    a_d0: List[float] = field(default_factory=list)   # a_d_hat(0), one per base parameter (empty: 0)
    w_I_floor: float = 1e-3            # projection floor of w_I_hat, w_P_hat (Remark 2)
    coulomb_columns: bool = False      # append diag(sgn(q_r')) to Y_d (paper Sec. VI)
    # joint-space kinematic loop
    alpha_bar: float = 2.0             # eq. (60)
    # composite adaptation (controllers joint_composite, joint_composite_cf; Sec. IV-B)
    gamma0: float = 0.3                # weight of the prediction error, eqs. (65)-(67)
    lambda_f: float = 1.0              # filter F = lambda_f / (p + lambda_f)
    lambda1: float = 0.1               # CF forgetting factors of Lambda, Gamma_d, Lambda_I
    lambda2: float = 0.1
    lambda3: float = 0.1
    Lambda_bar: float = 1.0            # CF upper bounds (times the identity)
    Gamma_bar: float = 1.0
    Lambda_I_bar: float = 200.0
    # task-space kinematic loops
    K1: List[float] = field(default_factory=lambda: [60.0])         # filter, eq. (7)
    K2: List[float] = field(default_factory=lambda: [2.0])          # eq. (8)
    alpha: float = 2.0                 # eq. (11)
    beta: float = 1.0                  # observer, eq. (21)
    gamma: float = 1.0                 # eqs. (22), (39)
    Gamma_k: List[float] = field(default_factory=lambda: [20.0])    # eqs. (14), (24)
    a_k0: List[float] = field(default_factory=lambda: [3.0, 5.0, 2.0])
    a_k_min: List[float] = field(default_factory=list)  # box of physically possible a_k (empty: none)
    a_k_max: List[float] = field(default_factory=list)
    a_k_projection: bool = True        # project a_k_hat onto [a_k_min, a_k_max] (Remark 2)


@dataclass
class RobustLawConfig:
    """The robust sampled-data law's settings (docs/robust_law.md, section 4);
    read only with ``law.type: robust``."""
    e_mod: float = 1.5                 # e-modification -e_mod T |s_+| (w_hat, a_d_hat) (0: off), section 3
    kappa: float = 1.0                 # (I + kappa T P) s_+ = s: the applied index stays below 1 / kappa
    step_order: int = 1                # the normalized step of order m (1: the implicit step)
    w_floor: float = 0.0               # w_hat kept >= this (the true w = (K K_P)^-1 > 0)
    dead_zone: float = 0.0             # dead zone of s, this x (T/2)|q_r''| per joint (0: none)
    a_d_bound: float = 0.0             # |a_d_hat| <= this x |a_d of the model file| (0: no bound)
    kinematic_normalization: bool = True   # normalize the observer / filter gains too (section 2)


@dataclass
class LawConfig:
    """The adaptation laws of the dynamic loop."""
    # "paper": eqs. (15)-(17), (24)-(25), (49)-(52) as printed, Euler over the outer period;
    # "robust": the sampled-data robust law of docs/robust_law.md (settings under ``robust``)
    type: str = "paper"
    robust: RobustLawConfig = field(default_factory=RobustLawConfig)

    @property
    def is_robust(self):
        return self.type == "robust"


@dataclass
class ScheduleConfig:
    """When the outer loop ticks (``control.schedule.TickSchedule``)."""
    period: float = 0.02               # outer sampling period T (s)
    jitter: float = 0.0                # ticks at T (1 + U(-j, j)), seeded (0: exactly periodic)
    jitter_seed: int = 0
    grid: float = 0.0                  # with jitter: ticks fall on this grid (0: T / 40, or the adaptation period)
    # the two-rate loop (docs/two_rate.md): the dynamic loop's laws on every measurement at this
    # period, the command at the outer ticks from the estimates of that instant, held (0: the
    # laws at the outer ticks); a whole fraction of the period (with jitter: of the grid)
    adaptation_period: float = 0.0


@dataclass
class DiagnosticsConfig:
    """Diagnostics of the gap to the paper (docs/robust_law.md, section 5);
    all off by default. ``command_average``, ``skip_late`` and ``robust_period``
    act only with the robust law (refused with the paper's)."""
    average_tau: float = 0.0           # time constant (s) of a running average of (w_hat, a_d_hat)
    command_average: bool = False      # the command uses that running average in place of the estimates
    skip_late: bool = False            # no adaptation on a tick that ends an interval longer than the period
    law_integration: str = "euler"     # "exact": the laws integrated exactly over the period, s held
    robust_period: str = "outer"       # "adaptation": the robust step normalized for the adaptation period
    regressor_columns: str = "all"     # "rigid_body": the rotor and damping columns dropped
    freeze_estimates: bool = False     # the estimates keep their initial values (an oracle of section 5)

    def acts_on_the_loop(self):
        """Whether a diagnostic of the dynamic loop's tick is on (all but
        ``regressor_columns``, which chooses the regressor):
        ``dynamic.DiagnosticDynamicLoop`` carries them."""
        default = DiagnosticsConfig()
        return any(getattr(self, f.name) != getattr(default, f.name)
                   for f in dataclasses.fields(self) if f.name != "regressor_columns")
