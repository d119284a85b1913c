# Joint-space direct adaptive control (paper Sec. IV-A and V-C, Figs 12-14):
# the outer-loop Slotine-Li controller, eq. (60) with (23), (12), (25), (16), (17),
# over the vendor PI velocity loop of eq. (6).
name: joint_direct
figures: "Figs 12-14"
description: >-
  Outer-loop direct adaptive control: joint errors, w_hat, w_I_hat.
controller: joint_direct
duration: 20.0
q0: [0.0, 0.0, 0.0]
robot:
  model: models/arm3.sdf
  task_frame: tool_tip
  motor_gain: [60.0, 30.0, 10.0]
  vendor:
    type: pi_velocity
    period: 0.0005
    K_P: [30.0]
    K_I: [15.0]
desired:   # q_d = 36 [1 - cos(pi t), sin(pi t), sin(pi t)] deg
  bias: [36.0, 0.0, 0.0]
  amplitude: [36.0, 36.0, 36.0]
  omega: 3.141592653589793
  phase: [-1.5707963267948966, 0.0, 0.0]
  degrees: true
gains:     # the paper's
  alpha_bar: 2.0
  Lambda: [0.5]
  Gamma_d: [0.5]
  Lambda_I: [100.0]
  w0: [0.0]
  w_I0: [1.0]
schedule:
  period: 0.02
retuned:   # for the main run at the paper's 20 ms outer period
  gains:
    Lambda: [0.01]
  reason: >-
    At T = 20 ms the paper's Lambda = 0.5 takes the index T Lambda (Y_d a_d_hat)_i^2 of the
    w_hat law past 2 and diverges within 0.15 s; Lambda = 0.01 keeps it well below
    (docs/sampled_data.md, sections 2 and 5).
fast_period: 0.002
# Diagnostics of the gap to the paper, by name only (what each shows and its figures: README,
# finding 9; docs/robust_law.md). joint_direct_robust: the recommended robust law.
extra_runs:
  paper_gains_substeps:
    on_demand: true    # a diagnostic, by name only
    gains: {Lambda: [0.5]}
    schedule: {adaptation_period: 0.0005}
    description: >-
      Diagnostic (a): the paper's gains at 20 ms with the adaptation laws integrated at the vendor
      rate (40 Euler steps of 0.5 ms per period, each with fresh measurements) while the command
      and q_r, q_c stay sampled at 20 ms.
  paper_gains_exact:
    on_demand: true    # a diagnostic, by name only
    gains: {Lambda: [0.5]}
    diagnostics: {law_integration: exact}
    description: >-
      Diagnostic (b): the paper's gains at 20 ms with the laws integrated exactly over the period
      (s and Y_d held, as sampled) instead of by forward Euler.
  paper_gains_implicit:
    on_demand: true    # a diagnostic, by name only
    gains: {Lambda: [0.5]}
    law: {type: robust, robust: {kinematic_normalization: false, e_mod: 0.0}}
    description: >-
      Diagnostic (b): the paper's gains at 20 ms with the laws' linearly implicit step only
      (the robust law's implicit step, docs/robust_law.md, without its e-modification; the
      kinematic loop as printed).
  paper_gains_rigid_body:
    on_demand: true    # a diagnostic, by name only
    gains: {Lambda: [0.5]}
    diagnostics: {regressor_columns: rigid_body}
    description: >-
      Diagnostic (c): the paper's gains at 20 ms with the rigid-body base parameters only (15, as
      in the paper; no rotor-inertia and damping columns) instead of this project's 19.
