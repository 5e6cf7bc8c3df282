experiment: dubins
system: dubins
subsystems:
- name: x1_theta
  shape:
  - 101
  - 72
  lo: null
  hi: null
  solver: null
- name: x2_theta
  shape:
  - 101
  - 72
  lo: null
  hi: null
  solver: null
output_dir: null
checkpoint_dir: null
solver:
  gamma: 0.2
  scheme: weno5
  rk_order: 3
  cfl: 0.75
  tol: 0.001
  max_iterations: 100000
  max_time: 100.0
  max_wall_time: null
  divergence_threshold: null
  divergence_factor: 50.0
  pin_radius: 1.5
  dissipation: local
  dtype: float64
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
  max_epochs: 60
  max_time: 110.0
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
  beta: 50.0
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
  gamma: 0.9
  seed: 0
  frames: 30000
  num_envs: 1
  eval_every: 3000
  eval_episodes: 20
  checkpoint_every: 3000
  log_every: 100
  log_dir: runs
  device: cpu
  progress: true
  tb_images: true
  env: {}
  sac:
    hidden:
    - 256
    - 256
    actor_lr: 0.0003
    critic_lr: 0.0003
    alpha_lr: 0.0003
    batch_size: 256
    buffer_size: 10000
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
    minibatch_size: 64
    clip_epsilon: 0.2
    gae_lambda: 0.95
    entropy_coef: 0.0
    critic_coef: 0.5
    max_grad_norm: 0.5
    normalize_advantage: true
full_grid:
  name: full
  shape:
  - 61
  - 61
  - 48
  lo: null
  hi: null
  solver:
    target_offset: 1.2254151979716035
study:
  variants:
  - name: sac-none-g0.99
    overrides:
      rl.algo: sac
      rl.shaping: none
      rl.gamma: 0.99
    baseline: null
    claim: 3e4 steps
    seeds: null
    first_seed: null
  - name: sac-none-g0.9
    overrides:
      rl.algo: sac
      rl.shaping: none
      rl.gamma: 0.9
    baseline: null
    claim: null
    seeds: null
    first_seed: null
  - name: sac-dclf-g0.9
    overrides:
      rl.algo: sac
      rl.shaping: dclf
      rl.gamma: 0.9
    baseline: sac-none-g0.9
    claim: < 12e3 steps
    seeds: null
    first_seed: null
  - name: sac-dclf-g0.99-b2
    overrides:
      rl.algo: sac
      rl.shaping: dclf
      rl.gamma: 0.99
      rl.beta: 2.0
    baseline: sac-none-g0.99
    claim: null
    seeds: null
    first_seed: null
  - name: sac-dclf_grid-g0.9-b2
    overrides:
      rl.algo: sac
      rl.shaping: dclf_grid
      rl.gamma: 0.9
      rl.beta: 2.0
    baseline: sac-none-g0.9
    claim: null
    seeds: null
    first_seed: null
  - name: sac-clvf-g0.9-b2
    overrides:
      rl.algo: sac
      rl.shaping: clvf
      rl.gamma: 0.9
      rl.beta: 2.0
    baseline: sac-none-g0.9
    claim: null
    seeds: null
    first_seed: null
  - name: sac-dclf-max-g0.9-b2
    overrides:
      rl.algo: sac
      rl.shaping: dclf
      rl.combine: max
      rl.gamma: 0.9
      rl.beta: 2.0
    baseline: sac-none-g0.9
    claim: null
    seeds: null
    first_seed: null
  - name: sac-reach-g0.9
    overrides:
      rl.algo: sac
      rl.shaping: reach
      rl.gamma: 0.9
    baseline: sac-none-g0.9
    claim: null
    seeds: null
    first_seed: null
  - name: sac-reach_full-g0.9
    overrides:
      rl.algo: sac
      rl.shaping: reach_full
      rl.gamma: 0.9
    baseline: sac-none-g0.9
    claim: null
    seeds: null
    first_seed: null
  - name: sac-reach_full-g0.99
    overrides:
      rl.algo: sac
      rl.shaping: reach_full
      rl.gamma: 0.99
    baseline: sac-none-g0.99
    claim: null
    seeds: null
    first_seed: null
  - name: sac-dclf-max-g0.9
    overrides:
      rl.algo: sac
      rl.shaping: dclf
      rl.combine: max
      rl.gamma: 0.9
    baseline: sac-none-g0.9
    claim: null
    seeds: null
    first_seed: null
  - name: sac-dclf-g0.9-b2
    overrides:
      rl.algo: sac
      rl.shaping: dclf
      rl.gamma: 0.9
      rl.beta: 2.0
    baseline: sac-none-g0.9
    claim: null
    seeds: null
    first_seed: null
  - name: sac-dclf-g0.9-b10
    overrides:
      rl.algo: sac
      rl.shaping: dclf
      rl.gamma: 0.9
      rl.beta: 10.0
    baseline: sac-none-g0.9
    claim: null
    seeds: null
    first_seed: null
  - name: sac-dclf-g0.9-b200
    overrides:
      rl.algo: sac
      rl.shaping: dclf
      rl.gamma: 0.9
      rl.beta: 200.0
    baseline: sac-none-g0.9
    claim: null
    seeds: null
    first_seed: null
  - name: sac-none-g0.9-a0.05
    overrides:
      rl.algo: sac
      rl.shaping: none
      rl.gamma: 0.9
      rl.sac.alpha: 0.05
    baseline: null
    claim: null
    seeds: null
    first_seed: null
  - name: sac-none-g0.99-a0.05
    overrides:
      rl.algo: sac
      rl.shaping: none
      rl.gamma: 0.99
      rl.sac.alpha: 0.05
    baseline: null
    claim: null
    seeds: null
    first_seed: null
  - name: sac-dclf-g0.9-pot
    overrides:
      rl.algo: sac
      rl.shaping: dclf
      rl.gamma: 0.9
      rl.shaping_mode: potential
    baseline: sac-none-g0.9
    claim: null
    seeds: null
    first_seed: null
  - name: sac-dclf-g0.99
    overrides:
      rl.algo: sac
      rl.shaping: dclf
      rl.gamma: 0.99
    baseline: sac-none-g0.99
    claim: null
    seeds: null
    first_seed: null
  - name: sac-reach-g0.9-pot
    overrides:
      rl.algo: sac
      rl.shaping: reach
      rl.gamma: 0.9
      rl.shaping_mode: potential
    baseline: sac-none-g0.9
    claim: null
    seeds: null
    first_seed: null
  - name: sac-reach-g0.99
    overrides:
      rl.algo: sac
      rl.shaping: reach
      rl.gamma: 0.99
    baseline: sac-none-g0.99
    claim: null
    seeds: null
    first_seed: null
  - name: sac-reach-g0.99-guide
    overrides:
      rl.algo: sac
      rl.shaping: reach
      rl.gamma: 0.99
      rl.explore.guide: greedy
      rl.explore.handover_steps: 150
      rl.explore.handover_until: 10000
    baseline: sac-none-g0.99
    claim: null
    seeds: null
    first_seed: null
  - name: sac-none-g0.99-guide
    overrides:
      rl.algo: sac
      rl.shaping: none
      rl.gamma: 0.99
      rl.explore.guide: greedy
      rl.explore.potential: reach
      rl.explore.handover_steps: 150
      rl.explore.handover_until: 10000
    baseline: sac-none-g0.99
    claim: null
    seeds: null
    first_seed: null
  - name: sac-reach_sampled-g0.99-guide
    overrides:
      rl.algo: sac
      rl.shaping: reach_sampled
      rl.gamma: 0.99
      rl.explore.guide: lookahead
      rl.explore.handover_steps: 150
      rl.explore.handover_until: 10000
    baseline: sac-none-g0.99
    claim: null
    seeds: null
    first_seed: null
  - name: sac-reach-smoothmax-g0.9
    overrides:
      rl.algo: sac
      rl.shaping: reach
      rl.combine: smoothmax
      rl.combine_temperature: 0.1
      rl.gamma: 0.9
    baseline: sac-none-g0.9
    claim: null
    seeds: null
    first_seed: null
  - name: sac-reach-smoothmax-g0.99
    overrides:
      rl.algo: sac
      rl.shaping: reach
      rl.combine: smoothmax
      rl.combine_temperature: 0.1
      rl.gamma: 0.99
    baseline: sac-none-g0.99
    claim: null
    seeds: null
    first_seed: null
  - name: sac-reach-g0.99-decay
    overrides:
      rl.algo: sac
      rl.shaping: reach
      rl.gamma: 0.99
      rl.beta_schedule.kind: linear
      rl.beta_schedule.until: 10000
    baseline: sac-none-g0.99
    claim: null
    seeds: null
    first_seed: null
  - name: sac-dclf-g0.99-decay
    overrides:
      rl.algo: sac
      rl.shaping: dclf
      rl.gamma: 0.99
      rl.beta_schedule.kind: linear
      rl.beta_schedule.until: 10000
    baseline: sac-none-g0.99
    claim: null
    seeds: null
    first_seed: null
  - name: sac-reach_full-g0.9-fresh
    overrides:
      rl.algo: sac
      rl.shaping: reach_full
      rl.gamma: 0.9
    baseline: null
    claim: null
    seeds: 10
    first_seed: 100
  - name: sac-none-g0.99-fresh
    overrides:
      rl.algo: sac
      rl.shaping: none
      rl.gamma: 0.99
    baseline: null
    claim: null
    seeds: 10
    first_seed: 100
  - name: sac-reach_full-g0.99-fresh
    overrides:
      rl.algo: sac
      rl.shaping: reach_full
      rl.gamma: 0.99
    baseline: null
    claim: null
    seeds: 10
    first_seed: 100
  seeds: 3
  first_seed: 0
  criterion:
    metric: success_rate
    threshold: 0.9
    report:
    - success_rate
    - mean_return
  overrides:
  - rl.eval_every=1000
  results_dir: null
  log_dir: null
  workers: 1
  backend: local
  cpus_per_run: 1.0
  bootstrap_reps: 100000
  comparisons:
  - variant: sac-reach_full-g0.9
    against: sac-none-g0.99
    label: headline
  - variant: sac-dclf-g0.9
    against: sac-none-g0.99
    label: paper pair
  - variant: sac-dclf-g0.9-b2
    against: sac-none-g0.99
    label: "best \u03B2 vs tuned baseline"
  - variant: sac-reach_full-g0.9-fresh
    against: sac-none-g0.99-fresh
    label: headline, fresh seeds 100-109
  - variant: sac-reach_full-g0.99-fresh
    against: sac-none-g0.99-fresh
    label: second candidate, fresh seeds 100-109
  selection: null
reach:
  subsystems: true
  full: true
  horizon: 30.0
  stay_in_box: false
  grids: []
  targets: []
  sampled: true
  control_samples: 11
  hold_steps: 10
  sampled_grids: []
  sampled_tol: 0.0001
