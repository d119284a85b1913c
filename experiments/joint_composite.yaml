# Composite adaptation (paper Sec. IV-B and V-C): joint_direct with the laws (65)-(67)
# (and, for joint_composite_cf, the time-varying gains after eq. (70)).
name: joint_composite
figures: "Figs 15-17"
description: >-
  Composite adaptation (Sec. IV-B, eqs. 61-67), gamma_0 = 0.3, lambda_f = 1: joint errors, w_hat, w_I_hat; the paper reports smoother errors and estimates than joint_direct. What it shows: README, finding 5.
controller: joint_composite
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
  gamma0: 0.3        # the paper's
  lambda_f: 1.0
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
