name: observer_regulation
figures: "Figs 6-8"
description: >-
  Observer-based task-space regulation (Sec. III-B, Thm 2): task errors, w_hat, w_I_hat. The _no_box / _box runs: why a_k_hat is projected. What it shows: README, findings 2-3.
controller: observer_regulation
kinematics: arm3
duration: 30.0
q0: [0.5235987755982988, 1.0471975511965976, -2.6179938779914944]   # [pi/6, pi/3, -5 pi/6]
divergence_limit: 5.0      # m
robot:
  model: models/arm3.sdf
  task_frame: tool_tip
  motor_gain: [60.0, 30.0, 10.0]
  vendor: {type: pi_velocity, period: 0.0005, K_P: [30.0], K_I: [15.0]}
desired:   # constant x_d = [-1.0, 2.0, 0.8]
  bias: [-1.0, 2.0, 0.8]
gains:     # the paper's (Sec. V-A)
  K1: [60.0]
  K2: [2.0]
  alpha: 2.0
  beta: 1.0
  gamma: 1.0
  Gamma_k: [20.0]
  Lambda: [0.001]
  Gamma_d: [0.006]
  Lambda_I: [100.0]
  a_k0: [3.0, 5.0, 2.0]
  w0: [0.0]
  w_I0: [1.0]
  a_k_min: [0.3, 0.3, 0.3]   # box of physically possible lengths (m), Remark 2's projection
  a_k_max: [6.0, 6.0, 4.0]
schedule:
  period: 0.02
retuned:   # for the main run at the paper's 20 ms
  gains:
    beta: 0.5
    gamma: 0.5
  reason: >-
    At T = 20 ms the paper's beta = gamma = 1 give the observer loop's index T (beta + gamma)
    lambda_max(J_hat J_hat^T) = 2.69 at q(0), beyond 2; beta = gamma = 0.5 give 1.35
    (docs/sampled_data.md, section 3).
extra_runs:
  no_box:
    gains: {beta: 0.3, gamma: 0.5, Gamma_k: [60.0], a_k_projection: false}
    description: >-
      Faster kinematic adaptation (Gamma_k = 60, beta = 0.3, gamma = 0.5) WITHOUT the projection of
      a_k_hat: a_k_hat turns unphysical (lE_hat < 0) and the loop settles at a spurious equilibrium
      where J_hat^T (x_o - x_d) = 0 while x != x_d.
  box:
    gains: {beta: 0.3, gamma: 0.5, Gamma_k: [60.0]}
    description: >-
      The same gains WITH the projection of a_k_hat onto the box of physically possible lengths
      [0.3, 6] x [0.3, 6] x [0.3, 4] m (Remark 2): the error converges.
fast_period: 0.002
