# Pendulum-v1 (examples/pendulum/README.md). Paths are relative to the folder you run ndclf in
# (the repository root); the system file is read relative to this config.
experiment: pendulum
system: pendulum.py:make_system
output_dir: outputs/pendulum
checkpoint_dir: examples/pendulum/checkpoints
subsystems:
  - {name: theta_omega, shape: [101, 101]}
solver:
  gamma: 0.2
  scheme: first
  progress: false
  target_weights: [1.0, 0.3]
fit:
  max_epochs: 40
rl:
  algo: sac
  beta: 10.0
  gamma: 0.98
  eval_every: 3000
  eval_episodes: 10
  checkpoint_every: 0
  sac: {actor_lr: 1.0e-3, critic_lr: 1.0e-3, alpha_lr: 1.0e-3, buffer_size: 100000,
        frames_per_batch: 50, init_random_frames: 1000}
  env: {dt: 0.05, max_steps: 200, goal_radius: 0.2}
