# Joint-space adaptive control over a vendor PID position loop (paper Sec. V-D, Figs 21-22):
# eq. (60) with the Sec. III-D construction (eqs. 43-52).
name: joint_pid
figures: "Figs 21-22"
description: >-
  Joint-space outer loop over a vendor PID position loop (Sec. III-D steps applied to eq. 60,
  paper Sec. V-D): joint errors and q_c - q_r (bounded).
controller: joint_direct
duration: 20.0
q0: [0.0, 0.0, 0.0]
robot:
  model: models/arm3.sdf
  task_frame: tool_tip
  motor_gain: [60.0, 30.0, 10.0]
  vendor:   # the paper's Sec. V-D; servoj-like interpolation to each position command
    type: pid_position
    period: 0.0005
    K_D: [30.0]
    K_P: [15.0]
    K_I: [10.0]
    velocity_reference: interpolate
desired:   # q_d = 36 [1 - cos(pi t), sin(pi t), sin(pi t)] deg
  bias: [36.0, 0.0, 0.0]
  amplitude: [36.0, 36.0, 36.0]
  omega: 3.141592653589793
  phase: [-1.5707963267948966, 0.0, 0.0]
  degrees: true
gains:     # the paper's (Sec. V-D)
  alpha_bar: 1.5
  K_c: [0.8]         # eq. (58): >= 0.379 with the true ratios (0.618 with w_P_hat(0) = w_I_hat(0) = 1)
  Lambda: [0.5]
  Gamma_d: [0.5]
  Lambda_P: [100.0]
  Lambda_I: [50.0]
  w0: [0.0]
  w_P0: [1.0]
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
