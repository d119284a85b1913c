# joint_direct.yaml as it was before the controller's sections (one flat gains): the input of the conversion tests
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
  period: 0.02
  alpha_bar: 2.0
  Lambda: [0.5]
  Gamma_d: [0.5]
  Lambda_I: [100.0]
  w0: [0.0]
  w_I0: [1.0]
retuned:   # for the main run at the paper's 20 ms outer period
  Lambda: [0.01]
  reason: >-
    At T = 20 ms the paper's Lambda = 0.5 diverges within 0.15 s: the Euler-sampled
    w_hat law is a gradient loop of rate Lambda (Y_d a_d_hat)_i^2 and needs
    T Lambda (Y_d a_d_hat)_i^2 < 2 (docs/sampled_data.md), while the compensation
    reaches tens of N m. Lambda = 0.01 (50x smaller, Gamma_d unchanged) keeps the index
    well below 2. With w_hat(0) = a_d_hat(0) = 0 the runs depend on Lambda Gamma_d^2 only,
    so reducing Gamma_d instead is equivalent.
fast_period: 0.002
# Diagnostics of the gap to the paper (README finding 9, docs/robust_law.md): with the paper's
# gains at 20 ms, the laws integrated at the vendor rate with fresh measurements converge
# (paper_gains_substeps, 0.09 deg over the last 5 s), exact integration with s held diverges
# like Euler (paper_gains_exact, 0.10 s), the linearly implicit step converges
# (paper_gains_implicit, 0.42 deg), and the 15 rigid-body parameters diverge like our 19
# (paper_gains_rigid_body, 0.12 s). joint_direct_robust: the recommended robust law.
extra_runs:
  paper_gains_substeps:
    gains: {Lambda: [0.5], law_substeps: 40}
    description: >-
      Diagnostic (a): the paper's gains at 20 ms with the adaptation laws integrated at the vendor
      rate (40 Euler steps of 0.5 ms per period, each with fresh measurements) while the command
      and q_r, q_c stay sampled at 20 ms.
  paper_gains_exact:
    gains: {Lambda: [0.5], law_integration: exact}
    description: >-
      Diagnostic (b): the paper's gains at 20 ms with the laws integrated exactly over the period
      (s and Y_d held, as sampled) instead of by forward Euler.
  paper_gains_implicit:
    gains: {Lambda: [0.5], law: robust, kinematic_normalization: false, e_mod: 0.0}
    description: >-
      Diagnostic (b): the paper's gains at 20 ms with the laws' linearly implicit step only
      (the robust law's implicit step, docs/robust_law.md, without its e-modification; the
      kinematic loop as printed).
  paper_gains_rigid_body:
    gains: {Lambda: [0.5], regressor_columns: rigid_body}
    description: >-
      Diagnostic (c): the paper's gains at 20 ms with the rigid-body base parameters only (15, as
      in the paper; no rotor-inertia and damping columns) instead of this project's 19.
