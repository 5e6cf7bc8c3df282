# Lunar Lander (paper §V.B) on Gymnasium's LunarLanderContinuous-v3, model identified from Box2D
# rollouts (ndclf identify lunar_lander). Subsystems (x, vx, θ, ω), (y, vy, θ, ω) share θ, ω, u.
experiment: lunar_lander
system: lunar_lander
subsystems:
  - {name: x_vx_theta_omega, shape: [31, 31, 31, 31]}
  - {name: y_vy_theta_omega, shape: [31, 31, 31, 31]}
solver:
  gamma: 0.1
  scheme: weno5
  rk_order: 3
  tol: 1.0e-3
fit:
  hidden: [64, 64]
rl:
  algo: sac
  shaping: dclf
  gamma: 0.85                     # paper: 0.98 baselines, 0.85 shaped
  frames: 300000
  sac:                            # paper Table 1: replay 3e4, batch 128, Adam 3e-4, 3 x 128
    hidden: [128, 128, 128]
    buffer_size: 30000
    batch_size: 128
  ppo:                            # paper Table 2: batch 128, policy lr 2e-5, value lr 3e-4, 3 x 64
    policy_hidden: [64, 64, 64]
    value_hidden: [64, 64, 64]
    policy_lr: 2.0e-5
    value_lr: 3.0e-4
    minibatch_size: 128
