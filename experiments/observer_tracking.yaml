name: observer_tracking
figures: "Figs 9-11"
description: >-
  Observer-based task-space tracking (Sec. III-C, Thm 3, eq. 39): task errors, w_hat, w_I_hat. The _known_kinematics runs: with J and x known. What it shows: README, finding 4.
controller: observer_tracking
kinematics: arm3
duration: 30.0
q0: [0.5235987755982988, 1.0471975511965976, -2.6179938779914944]   # [pi/6, pi/3, -5 pi/6]
divergence_limit: 5.0      # m
robot:
  model: models/arm3.sdf
  task_frame: tool_tip
  motor_gain: [60.0, 30.0, 10.0]
  vendor: {type: pi_velocity, period: 0.0005, K_P: [30.0], K_I: [15.0]}
desired:   # x_d = [-1.05 + 0.3 cos(pi t/3), 1.299 + 0.3 sin(pi t/3), 0.5196 + 0.3 sin(pi t/3)]
  bias: [-1.05, 1.299, 0.5196]
  amplitude: [0.3, 0.3, 0.3]
  omega: 1.0471975511965976
  phase: [1.5707963267948966, 0.0, 0.0]
gains:     # the paper's (Sec. V-A, tracking)
  beta: 0.8
  gamma: 0.8
  Gamma_k: [200.0]
  Lambda: [6.0]
  Gamma_d: [27.0]
  Lambda_I: [100.0]
  a_k0: [3.0, 5.0, 2.0]
  w0: [0.0]
  w_I0: [1.0]
  a_k_min: [0.3, 0.3, 0.3]
  a_k_max: [6.0, 6.0, 4.0]
schedule:
  period: 0.02
retuned:   # for the main run at the paper's 20 ms
  gains:
    beta: 0.5
    gamma: 0.5
    Lambda: [0.01]
  reason: >-
    At T = 20 ms the paper's beta = gamma = 0.8 give the observer loop's index 2.15 and its
    Lambda = 6 takes the w_hat law's index past 2; beta = gamma = 0.5 (1.35) and Lambda = 0.01
    (below 0.5) keep both below their bound 2 (docs/sampled_data.md, sections 2 and 3).
# Diagnostics of the gap to the paper, by name only (what each shows and its figures: README,
# finding 9; docs/robust_law.md).
extra_runs:
  paper_gains_substeps:
    on_demand: true    # a diagnostic, by name only
    gains: {Lambda: [6.0], beta: 0.8, gamma: 0.8}
    schedule: {adaptation_period: 0.0005}
    description: >-
      Diagnostic (a): the paper's gains at 20 ms with the adaptation laws integrated at the vendor
      rate (40 Euler steps of 0.5 ms per period, each with fresh measurements) while the command
      and q_r, q_c stay sampled at 20 ms.
  paper_gains_exact:
    on_demand: true    # a diagnostic, by name only
    gains: {Lambda: [6.0], beta: 0.8, gamma: 0.8}
    diagnostics: {law_integration: exact}
    description: >-
      Diagnostic (b): the paper's gains at 20 ms with the laws integrated exactly over the period
      (s and Y_d held, as sampled) instead of by forward Euler.
  paper_gains_implicit:
    on_demand: true    # a diagnostic, by name only
    gains: {Lambda: [6.0], beta: 0.8, gamma: 0.8}
    law: {type: robust, robust: {kinematic_normalization: false, e_mod: 0.0}}
    description: >-
      Diagnostic (b): the paper's gains at 20 ms with the laws' linearly implicit step only
      (the robust law's implicit step, docs/robust_law.md, without its e-modification; the
      kinematic loop as printed).
  paper_gains_rigid_body:
    on_demand: true    # a diagnostic, by name only
    gains: {Lambda: [6.0], beta: 0.8, gamma: 0.8}
    diagnostics: {regressor_columns: rigid_body}
    description: >-
      Diagnostic (c): the paper's gains at 20 ms with the rigid-body base parameters only (15, as
      in the paper; no rotor-inertia and damping columns) instead of this project's 19.
  known_kinematics:
    kinematics: known
    description: >-
      The same controller with the kinematics known (J and x from the model; eq. 39 with J, the
      UR10 experiment's setting): the effect of the dynamic compensation without the kinematic
      adaptation in the way.
  known_kinematics_kinematic:
    kinematics: known
    kinematic_baseline: true
    description: The conventional kinematic controller with the kinematics known.
fast_period: 0.002
