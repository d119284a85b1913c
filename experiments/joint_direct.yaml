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
retuned:
  reason: "to be determined"
fast_period: 0.002
