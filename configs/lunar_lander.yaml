# Lunar Lander (paper §V.B) on Gymnasium's LunarLanderContinuous-v3, model identified from Box2D
# rollouts (ndclf identify lunar_lander). Subsystems (x, vx, θ, ω), (y, vy, θ, ω) share θ, ω, u.
experiment: lunar_lander
system: lunar_lander
subsystems:
  # 31^4 first-order upwind + TVD-RK2: each 4D solve converges in ~1-3 min on one CPU core
  # (31^4 weno5/RK3 would take hours); odd counts keep the goal (origin) on a node.
  - {name: x_vx_theta_omega, shape: [31, 31, 31, 31]}
  # y's box is [-1, 11] m, where 31 nodes miss y = 0 (spacing 0.4 from -1): this grid is shifted
  # to [-1.2, 10.8] so that the goal (0, 0, 0, 0) is a node and the network is anchored there
  # (W(goal) = 0; off-grid states are clamped to the box edge).
  - {name: y_vy_theta_omega, shape: [31, 31, 31, 31],
     lo: [-1.2, -8.0, -1.0, -2.0], hi: [10.8, 4.0, 1.0, 2.0]}
solver:
  gamma: 0.1
  scheme: first
  rk_order: 2
  tol: 1.0e-3
  # g = ||diag(w) z|| on (position, velocity, theta, omega) of each subsystem: w = 8 / (typical
  # scale) with scales 8 m, 5 m/s, 1 rad, 2 rad/s (the state box's half-ranges for x, vx, θ, ω),
  # so that each state at its box edge weighs like 8 m of position. Unweighted, 1 rad of tilt
  # would count like 1 m out of 8 and the shaping would all but ignore attitude.
  target_weights: [1.0, 1.6, 8.0, 4.0]
fit:
  hidden: [64, 64]
  max_time: null                  # no wall-clock cap: the fit depends only on the config and seed
  max_epochs: 80                  # ~1.5-2 min per subsystem on one loaded CPU core
reach:                            # minimum time to reach (issue 22 item 2): `ndclf solve configs/lunar_lander.yaml --reach-only`
  # Targets consistent with a gentle touchdown on the pad (ndclf.systems.lunar_lander.reach_targets):
  # the largest LQR ellipsoid each 4D subsystem can hold around the model's hover, inside
  # |x| <= 1 m, |y| <= 0.3 m, |vx|, |vy| <= 0.5 m/s, |θ| <= 0.2 rad, |ω| <= 0.5 rad/s (smaller
  # sets fall inside one grid cell, where the front never starts). The subsystems share θ, ω and
  # both controls: max_i T_i is only a lower bound of the full time.
  subsystems: true                # <grid_dir>/reach_<subsystem>.pt, read by rl.shaping: reach
  horizon: 8.0                    # s; nodes not reached by then get T = 8
  # Paths stay in the model's state box; the grids reach one node past it on every side, so the
  # box edge is a wall rather than the grid's extrapolated edge (through which, without it, a
  # spurious front came in and set T(x, 0, 0, 0) ≈ 3.5 s for every x from 0.5 to 8 m).
  stay_in_box: true
  grids:                          # ENO2 + TVD-RK2 in float32, spacings 0.5 m, 0.5 m/s, 0.1 rad, 0.2 rad/s
    - {name: x_vx_theta_omega, shape: [35, 23, 23, 23], lo: [-8.5, -5.5, -1.1, -2.2],
       hi: [8.5, 5.5, 1.1, 2.2], solver: {scheme: eno2, dtype: float32}}
    - {name: y_vy_theta_omega, shape: [27, 27, 23, 23], lo: [-1.5, -8.5, -1.1, -2.2],
       hi: [11.5, 4.5, 1.1, 2.2], solver: {scheme: eno2, dtype: float32}}
  # Issue 37: the sampled-data minimum time T_Δ of the identified model's subsystems at the env's
  # own 50 Hz (Δ = 0.02 s, one env step; `reach_sampled_<name>.pt`, `ndclf control --W
  # reach_sampled`), same targets and grids, controls through Gymnasium's engine mapping
  # (ndclf.systems.lunar_lander.applied_control: only throttles the env applies). Coarsened for
  # this 2-core CPU: 3 values per control axis (vertices and centre, mapped: u1 in {0, 0.5, 1},
  # u2 in {-1, 0, 1}) plus the hover throttle, 12 controls.
  sampled: true
  control_samples: 3
rl:
  algo: sac
  shaping: dclf
  gamma: 0.85                     # paper: 0.98 baselines, 0.85 shaped
  beta: 1.0                       # `ndclf scale` puts beta* (beta|dW| ~ |r|) at 9.7; Dubins learned
                                  # best at beta ~ beta*/15 (2 vs 31), so shaped runs keep 1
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
study:                            # `ndclf study configs/lunar_lander.yaml` (issue 9 protocol)
  # Criterion: the env's own "solved" level, mean return >= 200 on the deterministic evaluation;
  # the landing rate (success_rate) is reported beside it. Crosswise discounts: paper 0.85
  # shaped, 0.98 baselines, each side also at the other's. Axis of the paper's claim: episodes.
  seeds: 5
  criterion: {metric: mean_return, threshold: 200.0, report: [success_rate, mean_return]}
  # Budget rl.frames = 3e5 env steps per run (~45-50 min per SAC run per core here): the first
  # unshaped SAC seed at 1.5e5 (the issue's floor) ended at return 180, short of the criterion,
  # so the budget was doubled (its record is continued from its checkpoint, not rerun). Still at
  # or below the paper's ~3000 baseline episodes (~3e5-6e5 steps).
  overrides: ["rl.eval_every=10000", "rl.eval_episodes=10"]
  # PPO budget 1e6 steps (~35 min per run per core): PPO runs ~3x faster per step than SAC here,
  # and the first unshaped PPO seed at the paper's policy lr 2e-5 reached return 114 / landing 0.6
  # at 1.8e5-2.8e5 steps without meeting 200 within 3e5 (its record is continued, not rerun).
  # Compared besides each variant's same-discount `baseline` (table.md, summary rows'
  # stats.comparisons): the paper's own pairs, whose discounts differ.
  comparisons:
    - {variant: sac-dclf-g0.85, against: sac-none-g0.98, label: "paper pair"}
    - {variant: ppo-dclf-g0.85, against: ppo-none-g0.98, label: "paper pair"}
    - {variant: ppo-dclf-g0.98-fresh, against: ppo-none-g0.99-fresh,
       label: "headline, fresh seeds 100-109"}
  variants:
    - {name: sac-none-g0.98, overrides: {rl.algo: sac, rl.shaping: none, rl.gamma: 0.98},
       claim: "~3000 episodes"}
    - {name: sac-none-g0.85, overrides: {rl.algo: sac, rl.shaping: none, rl.gamma: 0.85}}
    - {name: sac-dclf-g0.85, overrides: {rl.algo: sac, rl.shaping: dclf, rl.gamma: 0.85},
       baseline: sac-none-g0.85, claim: "~700 episodes"}
    - {name: sac-dclf-g0.98, overrides: {rl.algo: sac, rl.shaping: dclf, rl.gamma: 0.98},
       baseline: sac-none-g0.98}
    - {name: ppo-none-g0.98, overrides: {rl.algo: ppo, rl.shaping: none, rl.gamma: 0.98,
                                        rl.frames: 1000000},
       claim: "~3000 episodes"}
    - {name: ppo-none-g0.85, overrides: {rl.algo: ppo, rl.shaping: none, rl.gamma: 0.85,
                                        rl.frames: 1000000}}
    - {name: ppo-dclf-g0.85, overrides: {rl.algo: ppo, rl.shaping: dclf, rl.gamma: 0.85,
                                        rl.frames: 1000000},
       baseline: ppo-none-g0.85, claim: "~900 episodes"}
    - {name: ppo-dclf-g0.98, overrides: {rl.algo: ppo, rl.shaping: dclf, rl.gamma: 0.98,
                                        rl.frames: 1000000},
       baseline: ppo-none-g0.98}
    # Issue 22: the DCLF's β swept over two decades at both discounts (β = 1 is the rows above;
    # `ndclf scale` puts β* at 9.7), 3 seeds each on the tuning seeds 0-2, with PPO (1e6 steps,
    # ~35 min per run per core here, against ~75 min for SAC's 3e5): 4 settings per discount,
    # the baseline's tuning budget.
    - {name: ppo-dclf-g0.85-b5, overrides: {rl.algo: ppo, rl.shaping: dclf, rl.gamma: 0.85,
                                           rl.beta: 5.0, rl.frames: 1000000},
       baseline: ppo-none-g0.85}
    - {name: ppo-dclf-g0.85-b20, overrides: {rl.algo: ppo, rl.shaping: dclf, rl.gamma: 0.85,
                                            rl.beta: 20.0, rl.frames: 1000000},
       baseline: ppo-none-g0.85}
    - {name: ppo-dclf-g0.85-b100, overrides: {rl.algo: ppo, rl.shaping: dclf, rl.gamma: 0.85,
                                             rl.beta: 100.0, rl.frames: 1000000},
       baseline: ppo-none-g0.85}
    - {name: ppo-dclf-g0.98-b5, overrides: {rl.algo: ppo, rl.shaping: dclf, rl.gamma: 0.98,
                                           rl.beta: 5.0, rl.frames: 1000000},
       baseline: ppo-none-g0.98}
    - {name: ppo-dclf-g0.98-b20, overrides: {rl.algo: ppo, rl.shaping: dclf, rl.gamma: 0.98,
                                            rl.beta: 20.0, rl.frames: 1000000},
       baseline: ppo-none-g0.98}
    - {name: ppo-dclf-g0.98-b100, overrides: {rl.algo: ppo, rl.shaping: dclf, rl.gamma: 0.98,
                                             rl.beta: 100.0, rl.frames: 1000000},
       baseline: ppo-none-g0.98}
    # The baseline's equal tuning budget (issue 22 item 4): unshaped PPO at two more discounts,
    # 3 seeds each on 0-2, so that it too has 4 settings (0.85, 0.95, 0.98, 0.99) and the
    # headline pair on fresh seeds 100-109 takes the best of each side.
    # Selection rule, stated before the last tuning rows landed (session of 2026-12-17 17:40): on
    # each side, the setting with the lowest mean steps to criterion over seeds 0-2 (a seed that
    # never meets it counted at the budget; rows with 5 seeds use only 0-2), ties broken by the
    # higher mean final return. Shaped: ppo-dclf-g{0.85,0.98} at beta 1, 5, 20, 100; baseline:
    # ppo-none-g{0.85,0.95,0.98,0.99}. Both sides then run as `-fresh` variants (first_seed 100,
    # 10 seeds), declared here before they run.
    # (The rule, machine-readable: `study.selection` below, applied by `ndclf study
    # configs/lunar_lander.yaml --select`; written down as code in session 6, after the rule
    # above and before the tuning's last rows landed: ppo-none-g0.99 seed 2, ppo-none-g0.95
    # seed 2 and the 0.85 sweep were then still running.)
    - {name: ppo-none-g0.95, overrides: {rl.algo: ppo, rl.shaping: none, rl.gamma: 0.95,
                                        rl.frames: 1000000}}
    - {name: ppo-none-g0.99, overrides: {rl.algo: ppo, rl.shaping: none, rl.gamma: 0.99,
                                        rl.frames: 1000000}}
    # The baseline side's pick (`--select`, once ppo-none-g0.99 seed 2 landed, session 6: mean
    # 4.44e5 against 7.02e5 at 0.98; 0.85 and 0.95 never met it) on the fresh seeds 100-109,
    # declared before it runs. The shaped side's pick waits for the 0.85 sweep.
    - {name: ppo-none-g0.99-fresh, overrides: {rl.algo: ppo, rl.shaping: none, rl.gamma: 0.99,
                                              rl.frames: 1000000},
       first_seed: 100, seeds: 10}
    # The shaped side's pick (`--select`, once ppo-dclf-g0.85-b100 seed 2 landed, session 7): the
    # paper's DCLF at 0.98, beta 1 (mean 4.54e5 on seeds 0-2; at 0.85 no beta met the criterion on
    # any seed), on the fresh seeds 100-109, declared before it runs. Compared in
    # study.comparisons (headline).
    - {name: ppo-dclf-g0.98-fresh, overrides: {rl.algo: ppo, rl.shaping: dclf, rl.gamma: 0.98,
                                              rl.frames: 1000000},
       first_seed: 100, seeds: 10}
  selection:                      # the rule above as data: `ndclf study CONFIG --select`
    seeds: [0, 1, 2]
    shaped: [ppo-dclf-g0.85, ppo-dclf-g0.85-b5, ppo-dclf-g0.85-b20, ppo-dclf-g0.85-b100,
             ppo-dclf-g0.98, ppo-dclf-g0.98-b5, ppo-dclf-g0.98-b20, ppo-dclf-g0.98-b100]
    baseline: [ppo-none-g0.85, ppo-none-g0.95, ppo-none-g0.98, ppo-none-g0.99]
    headline: {ppo-none-g0.99: ppo-none-g0.99-fresh, ppo-dclf-g0.98: ppo-dclf-g0.98-fresh}
