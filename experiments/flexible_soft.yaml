# Flexible joints with K_s = 1e4 diag[6, 3, 1] and the slower trajectory q_d = 36 [1 - cos(pi t/3), sin(pi t/3), sin(pi t/3)] deg.
# Integration: RK5 at 0.5 ms (fastest mode about 820 rad/s).
name: flexible_soft
figures: "Fig 19"
description: >-
  Flexible joints with K_s = 1e4 diag[6, 3, 1] and the slower trajectory q_d = 36 [1 - cos(pi t/3), sin(pi t/3), sin(pi t/3)] deg.
controller: joint_direct
duration: 20.0
q0: [0.0, 0.0, 0.0]
robot:
  model: models/arm3.sdf
  task_frame: tool_tip
  motor_gain: [60.0, 30.0, 10.0]
  flexible:
    stiffness: [6.0e+4, 3.0e+4, 1.0e+4]
    rotor_damping: [0.30, 0.20, 0.15]
    rotor_inertia_scale: 1.0
  vendor:
    type: pi_velocity
    period: 0.0005
    K_P: [30.0]
    K_I: [15.0]
simulator:
  integration_scheme: runge_kutta5
  max_step_size: 0.0005
  use_error_control: false
desired:   # q_d = 36 [1 - cos(pi t/3), sin(pi t/3), sin(pi t/3)] deg
  bias: [36.0, 0.0, 0.0]
  amplitude: [36.0, 36.0, 36.0]
  omega: 1.0471975511965976   # pi / 3
  phase: [-1.5707963267948966, 0.0, 0.0]
  degrees: true
gains:     # the paper's
  alpha_bar: 2.0
  Lambda: [0.5]
  Gamma_d: [0.5]
  Lambda_I: [60.0]     # the paper's flexible-joint value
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
