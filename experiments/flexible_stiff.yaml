# Flexible joints, rotor inertias halved and K_s = 1e8 diag[6, 3, 1]; the paper's 0.05 ms step taken as the vendor loop's period (RK3 at 0.025 ms).
# Integration: The paper decreased the step to 0.05 ms; with a 0.5 ms vendor this case is unstable (growth 1.035 per tick: the 49000 rad/s spring mode is aliased by the 2 kHz loop), so the vendor runs at 0.05 ms too (presumably what the paper's PI evaluated at every integration step did). RK3 at 0.025 ms (2 steps per tick): 10x refinement 7e-9 rad.
name: flexible_stiff
figures: "Fig 20"
description: >-
  Flexible joints, rotor inertias halved and K_s = 1e8 diag[6, 3, 1]; the paper's 0.05 ms step taken as the vendor loop's period (RK3 at 0.025 ms).
controller: joint_direct
duration: 20.0
q0: [0.0, 0.0, 0.0]
robot:
  model: models/arm3.sdf
  task_frame: tool_tip
  motor_gain: [60.0, 30.0, 10.0]
  flexible:
    stiffness: [6.0e+8, 3.0e+8, 1.0e+8]
    rotor_damping: [0.30, 0.20, 0.15]
    rotor_inertia_scale: 0.5
  vendor:
    type: pi_velocity
    period: 0.00005
    K_P: [30.0]
    K_I: [15.0]
simulator:
  integration_scheme: runge_kutta3
  max_step_size: 0.000025
  use_error_control: false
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
