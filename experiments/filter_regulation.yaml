name: filter_regulation
figures: "Figs 3-5"
description: >-
  Filter-based task-space regulation (Sec. III-A, Thm 1): task errors, w_hat, w_I_hat. What it shows: README, finding 2.
controller: filter_regulation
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
    K2: [0.5]
  reason: >-
    At T = 20 ms the paper's K2 = 2 makes the sampled filter loop unstable (T K2
    lambda_max(J_hat J_hat^T) = 2.69 at q(0), where it must stay below 1); K2 = 0.5 gives 0.67
    (docs/sampled_data.md, section 4).
fast_period: 0.002
