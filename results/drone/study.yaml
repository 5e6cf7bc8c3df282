experiment: drone
system: drone
subsystems:
- name: x_vx_thx_wx
  shape:
  - 31
  - 31
  - 31
  - 31
  lo: null
  hi: null
  solver: null
- name: y_vy_thy_wy
  shape:
  - 31
  - 31
  - 31
  - 31
  lo: null
  hi: null
  solver: null
- name: z_vz
  shape:
  - 101
  - 101
  lo: null
  hi: null
  solver: null
output_dir: null
checkpoint_dir: null
solver:
  gamma: 0.2
  scheme: first
  rk_order: 2
  cfl: 0.75
  tol: 0.001
  max_iterations: 100000
  max_time: 100.0
  max_wall_time: null
  divergence_threshold: null
  divergence_factor: 50.0
  pin_radius: 1.5
  dissipation: local
  dtype: auto
  device: cpu
  compile: true
  compile_min_points: 200000
  progress: true
  target_weights: null
  target_offset: 0.0
  scis: false
  check_interval: 10
  warm_start: auto
  warm_levels: 1
  time_step: auto
  stall_fallback: true
  stall_window: 150
  boundary: auto
  edge_order: auto
fit:
  hidden:
  - 64
  - 64
  activation: tanh
  output_features: 8
  epsilon: 0.01
  cone_smoothing: 0.001
  train_samples: 60000
  val_samples: 8192
  batch_size: 512
  value_quantile: 1.0
  grad_weight: 0.1
  huber_delta: 0.5
  kink_weighting: true
  decrease_weight: 0.1
  discrete_weight: 0.1
  decrease_dt: 0.01
  decrease_tol: 0.001
  learning_rate: 0.003
  weight_decay: 0.0
  max_epochs: 80
  max_time: null
  patience: 15
  seed: 0
  progress: true
  combine: sum
  eval_samples: 1024
  log_dir: null
rl:
  algo: sac
  shaping: dclf
  combine: null
  combine_temperature: 0.1
  beta: 8.0
  shaping_mode: difference
  clip: null
  terminal_W:
    success: zero
    failure: value
  beta_schedule:
    kind: constant
    until: 0
  explore:
    guide: none
    potential: null
    noise: 0.3
    handover_steps: 0
    handover_until: 0
    qp_gamma: null
  gamma: 0.85
  seed: 0
  frames: 200000
  num_envs: 1
  eval_every: 3000
  eval_episodes: 20
  checkpoint_every: 3000
  log_every: 100
  log_dir: runs
  device: cpu
  progress: true
  tb_images: true
  env:
    dt: 0.1
    max_steps: 50
    cost_weights:
    - 1
    - 1
    - 1
    - 0
    - 0
    - 0
    - 0
    - 0
    - 0
    - 0
    success_bonus: 10.0
  sac:
    hidden:
    - 64
    - 64
    actor_lr: 0.0003
    critic_lr: 0.0003
    alpha_lr: 0.0003
    batch_size: 256
    buffer_size: 100000
    frames_per_batch: 50
    updates_per_batch: null
    init_random_frames: 1000
    tau: 0.005
    alpha: null
    alpha_init: 1.0
    target_entropy: null
    num_critics: 2
  ppo:
    policy_hidden:
    - 64
    - 64
    value_hidden:
    - 64
    - 64
    policy_lr: 0.0003
    value_lr: 0.0003
    frames_per_batch: 2048
    epochs: 10
    minibatch_size: 128
    clip_epsilon: 0.2
    gae_lambda: 0.95
    entropy_coef: 0.0
    critic_coef: 0.5
    max_grad_norm: 0.5
    normalize_advantage: true
full_grid: null
study:
  variants:
  - name: sac-none-g0.97
    overrides:
      rl.algo: sac
      rl.shaping: none
      rl.gamma: 0.97
    baseline: null
    claim: 3.6e3 s of data
    seeds: null
    first_seed: null
  - name: sac-none-g0.85
    overrides:
      rl.algo: sac
      rl.shaping: none
      rl.gamma: 0.85
    baseline: null
    claim: null
    seeds: null
    first_seed: null
  - name: sac-dclf-g0.85
    overrides:
      rl.algo: sac
      rl.shaping: dclf
      rl.gamma: 0.85
    baseline: sac-none-g0.85
    claim: 1.5e3 s of data
    seeds: null
    first_seed: null
  - name: sac-dclf-g0.97
    overrides:
      rl.algo: sac
      rl.shaping: dclf
      rl.gamma: 0.97
    baseline: sac-none-g0.97
    claim: null
    seeds: null
    first_seed: null
  - name: ppo-none-g0.95
    overrides:
      rl.algo: ppo
      rl.shaping: none
      rl.gamma: 0.95
    baseline: null
    claim: 4.2e3 s of data
    seeds: null
    first_seed: null
  - name: ppo-none-g0.85
    overrides:
      rl.algo: ppo
      rl.shaping: none
      rl.gamma: 0.85
    baseline: null
    claim: null
    seeds: null
    first_seed: null
  - name: ppo-dclf-g0.85
    overrides:
      rl.algo: ppo
      rl.shaping: dclf
      rl.gamma: 0.85
    baseline: ppo-none-g0.85
    claim: 1.5e3 s of data
    seeds: null
    first_seed: null
  - name: ppo-dclf-g0.95
    overrides:
      rl.algo: ppo
      rl.shaping: dclf
      rl.gamma: 0.95
    baseline: ppo-none-g0.95
    claim: null
    seeds: null
    first_seed: null
  - name: ppo-reach-g0.95
    overrides:
      rl.algo: ppo
      rl.shaping: reach
      rl.gamma: 0.95
      rl.beta: 5.0
    baseline: ppo-none-g0.95
    claim: null
    seeds: null
    first_seed: null
  - name: sac-reach-g0.97
    overrides:
      rl.algo: sac
      rl.shaping: reach
      rl.gamma: 0.97
      rl.beta: 5.0
    baseline: sac-none-g0.97
    claim: null
    seeds: null
    first_seed: null
  - name: sac-reach-g0.97-guide
    overrides:
      rl.algo: sac
      rl.shaping: reach
      rl.gamma: 0.97
      rl.beta: 5.0
      rl.explore.guide: greedy
      rl.explore.handover_steps: 25
      rl.explore.handover_until: 50000
    baseline: sac-none-g0.97
    claim: null
    seeds: null
    first_seed: null
  - name: ppo-reach_sampled-g0.95
    overrides:
      rl.algo: ppo
      rl.shaping: reach_sampled
      rl.gamma: 0.95
      rl.beta: 5.0
    baseline: ppo-none-g0.95
    claim: null
    seeds: null
    first_seed: null
  - name: sac-reach_sampled-g0.97
    overrides:
      rl.algo: sac
      rl.shaping: reach_sampled
      rl.gamma: 0.97
      rl.beta: 5.0
    baseline: sac-none-g0.97
    claim: null
    seeds: null
    first_seed: null
  - name: sac-reach_sampled-g0.97-guide
    overrides:
      rl.algo: sac
      rl.shaping: reach_sampled
      rl.gamma: 0.97
      rl.beta: 5.0
      rl.explore.guide: lookahead
      rl.explore.handover_steps: 25
      rl.explore.handover_until: 50000
    baseline: sac-none-g0.97
    claim: null
    seeds: null
    first_seed: null
  - name: sac-none-g0.97-guide
    overrides:
      rl.algo: sac
      rl.shaping: none
      rl.gamma: 0.97
      rl.explore.guide: lookahead
      rl.explore.potential: reach_sampled
      rl.explore.handover_steps: 25
      rl.explore.handover_until: 50000
    baseline: sac-none-g0.97
    claim: null
    seeds: null
    first_seed: null
  - name: ppo-none-g0.95-fresh
    overrides:
      rl.algo: ppo
      rl.shaping: none
      rl.gamma: 0.95
    baseline: null
    claim: null
    seeds: 10
    first_seed: 100
  - name: ppo-reach-g0.95-fresh
    overrides:
      rl.algo: ppo
      rl.shaping: reach
      rl.gamma: 0.95
      rl.beta: 5.0
    baseline: null
    claim: null
    seeds: 10
    first_seed: 100
  - name: ppo-reach_sampled-g0.95-fresh
    overrides:
      rl.algo: ppo
      rl.shaping: reach_sampled
      rl.gamma: 0.95
      rl.beta: 5.0
    baseline: null
    claim: null
    seeds: 10
    first_seed: 100
  - name: ppo-none-g0.95-same-commit
    overrides:
      rl.algo: ppo
      rl.shaping: none
      rl.gamma: 0.95
    baseline: null
    claim: null
    seeds: 3
    first_seed: null
  - name: sac-none-g0.97-fresh
    overrides:
      rl.algo: sac
      rl.shaping: none
      rl.gamma: 0.97
    baseline: null
    claim: null
    seeds: 10
    first_seed: 100
  - name: sac-reach_sampled-g0.97-fresh
    overrides:
      rl.algo: sac
      rl.shaping: reach_sampled
      rl.gamma: 0.97
      rl.beta: 5.0
    baseline: null
    claim: null
    seeds: 10
    first_seed: 100
  - name: ppo-reach_sampled-sum-g0.95
    overrides:
      rl.algo: ppo
      rl.shaping: reach_sampled
      rl.combine: sum
      rl.gamma: 0.95
      rl.beta: 5.0
    baseline: ppo-none-g0.95-same-commit
    claim: null
    seeds: null
    first_seed: null
  - name: sac-reach_sampled-sum-g0.97
    overrides:
      rl.algo: sac
      rl.shaping: reach_sampled
      rl.combine: sum
      rl.gamma: 0.97
      rl.beta: 5.0
    baseline: sac-none-g0.97
    claim: null
    seeds: null
    first_seed: null
  seeds: 2
  first_seed: 0
  criterion:
    metric: success_rate
    threshold: 0.9
    report:
    - success_rate
    - mean_return
  overrides:
  - rl.eval_every=5000
  results_dir: null
  log_dir: null
  workers: 1
  backend: local
  cpus_per_run: 1.0
  bootstrap_reps: 100000
  comparisons:
  - variant: sac-dclf-g0.85
    against: sac-none-g0.97
    label: paper pair
  - variant: ppo-dclf-g0.85
    against: ppo-none-g0.95
    label: paper pair
  - variant: ppo-reach-g0.95-fresh
    against: ppo-none-g0.95-fresh
    label: headline, fresh seeds 100-109
  - variant: ppo-reach_sampled-g0.95-fresh
    against: ppo-none-g0.95-fresh
    label: "issue 37 headline (T_\u0394), fresh seeds 100-109"
  - variant: ppo-reach_sampled-g0.95
    against: ppo-none-g0.95-same-commit
    label: issue 37 PPO screen, both sides at one commit
  - variant: sac-reach_sampled-g0.97-fresh
    against: sac-none-g0.97-fresh
    label: "issue 37 SAC headline (T_\u0394), fresh seeds 100-109"
  selection: null
reach:
  subsystems: true
  full: false
  horizon: 6.0
  stay_in_box: true
  grids:
  - name: x_vx_thx_wx
    shape:
    - 31
    - 31
    - 21
    - 21
    lo: null
    hi: null
    solver:
      scheme: eno2
      rk_order: 2
      dtype: float32
  - name: y_vy_thy_wy
    shape:
    - 31
    - 31
    - 21
    - 21
    lo: null
    hi: null
    solver:
      scheme: eno2
      rk_order: 2
      dtype: float32
  - name: z_vz
    shape:
    - 105
    - 111
    lo:
    - -1.1
    - -3.3
    hi:
    - 4.1
    - 3.3
    solver:
      scheme: weno5
      rk_order: 3
  targets: []
  sampled: true
  control_samples: 7
  hold_steps: 1
  sampled_grids:
  - name: x_vx_thx_wx
    shape:
    - 49
    - 33
    - 21
    - 21
    lo:
    - -1.2
    - -1.6
    - -0.35
    - -2.8
    hi:
    - 1.2
    - 1.6
    - 0.35
    - 2.8
    solver: null
  - name: y_vy_thy_wy
    shape:
    - 49
    - 33
    - 21
    - 21
    lo:
    - -1.2
    - -1.6
    - -0.35
    - -2.8
    hi:
    - 1.2
    - 1.6
    - 0.35
    - 2.8
    solver: null
  sampled_tol: 0.0001
