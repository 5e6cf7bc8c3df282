# 10D drone (paper §V.C): subsystems (x, vx, θx, ωx), (y, vy, θy, ωy), (z, vz); no shared controls.
experiment: drone
system: drone
subsystems:
  # 31^4 first-order upwind + TVD-RK2: converges in ~2 min per 4D subsystem on one CPU
  # core (31^4 weno5/RK3 takes hours); odd counts keep the goal (origin) on a node.
  - {name: x_vx_thx_wx, shape: [31, 31, 31, 31]}
  - {name: y_vy_thy_wy, shape: [31, 31, 31, 31]}
  - {name: z_vz, shape: [101, 101]}
solver:
  gamma: 0.2
  scheme: first                   # first order is adequate at this resolution (monotone, no kinks)
  rk_order: 2                     # TVD-RK2 (forward Euler is not monotone enough here)
  tol: 1.0e-3
fit:
  hidden: [64, 64]
  max_time: null                  # no wall-clock cap: the fit depends only on the config and seed
  max_epochs: 80                  # ~1.5-2 min per subsystem on one loaded CPU core
reach:                            # minimum time to reach (issue 22 item 2): `ndclf solve configs/drone.yaml --reach-only`
  # Per-axis targets from the landing task's success (ndclf.systems.drone.reach_targets): the
  # largest LQR ellipsoid each subsystem can hold inside |p| <= 0.99*0.1/sqrt(3) m,
  # |v| <= 0.99*0.2/sqrt(3) m/s, attitude and rates bounded by the ellipsoid (holding rate < 0 is
  # checked on 4000 boundary points). The product of the three implies success, and the
  # subsystems share no states or controls, so max_i T_i is the drone's exact minimum time to it.
  subsystems: true                # <grid_dir>/reach_<subsystem>.pt, read by rl.shaping: reach
  horizon: 6.0                    # s (episodes are 5 s); nodes not reached by then get T = 6
  stay_in_box: true               # no path through states the env terminates in (|vz| > 3 m/s ...)
  grids:
    # 4D: ENO2 + TVD-RK2 in float32 (first order at 31 nodes doubles T; ENO2 is within ~15%
    # of the closed form on z at 31 nodes, for the same cost), 21 attitude/rate nodes (dt is set
    # by θ's spacing, θ' = -8θ + ω): a few minutes per grid. Inside the state box, where
    # stay_in_box changes nothing.
    - {name: x_vx_thx_wx, shape: [31, 31, 21, 21], solver: {scheme: eno2, rk_order: 2, dtype: float32}}
    - {name: y_vy_thy_wy, shape: [31, 31, 21, 21], solver: {scheme: eno2, rk_order: 2, dtype: float32}}
    # 2D: WENO5 + RK3 on a box one node-gap past |vz| <= 3 (nodes on z = -1, 0, 4 and vz = 0, ±3),
    # so the constraint bites: T(z, 0) matches the state-constrained bang-bang time within 0.01 s
    - {name: z_vz, shape: [105, 111], lo: [-1.1, -3.3], hi: [4.1, 3.3],
       solver: {scheme: weno5, rk_order: 3}}
  # Issue 37: the sampled-data minimum time T_Δ at the env's 10 Hz (`reach_sampled_<name>.pt`,
  # rl.shaping: reach_sampled, `ndclf control --W reach_sampled`), same targets. On the reach
  # grids above (0.2 m, 0.2 m/s cells against a target 0.057 m, 0.11 m/s wide) 92% of the x-axis
  # nodes stayed unreached within 6 s: the semi-Lagrangian error grows as h²/Δ, so the tilt axes
  # get their own grid, finer in position and velocity on the part of the box the task visits
  # (starts |x| <= 1 m at rest): landing points off it count as leaving (an upper bound of T_Δ).
  sampled: true
  control_samples: 7              # per control axis, vertices included, plus the hover thrust
  sampled_grids:
    - {name: x_vx_thx_wx, shape: [49, 33, 21, 21], lo: [-1.2, -1.6, -0.35, -2.8],
       hi: [1.2, 1.6, 0.35, 2.8]}
    - {name: y_vy_thy_wy, shape: [49, 33, 21, 21], lo: [-1.2, -1.6, -0.35, -2.8],
       hi: [1.2, 1.6, 0.35, 2.8]}
rl:
  algo: sac
  shaping: dclf
  beta: 8.0                       # ~ beta* of `ndclf scale configs/drone.yaml` (7.8): beta*|dW| ~ |r|
  gamma: 0.85                     # paper: 0.85 shaped, 0.97 SAC baseline, 0.95 PPO baseline
  frames: 200000                  # 2e4 s of data at dt 0.1 (paper: 1.5e3 s shaped, 3.6e3 s baseline)
  env:
    # A task unshaped SAC can learn (docs/results/drone_task_explore/): 10 Hz commands of the
    # attitude loop (the paper gives no dt; at 0.01-0.05 s no baseline run landed in 8e4 frames),
    # 5 s horizon, cost on the distance to the landing point only (moving toward it costs
    # nothing), +10 on landing. With these, SAC (discount 0.97, seed 0) landed 20/20 evaluation
    # episodes from 1.4e5 frames on. The saturated LQR lands every start in ~3 s.
    dt: 0.1
    max_steps: 50
    cost_weights: [1, 1, 1, 0, 0, 0, 0, 0, 0, 0]
    success_bonus: 10.0
  sac:                            # paper Table 1: replay 1e5, batch 256, Adam 3e-4, 2 x 64
    hidden: [64, 64]
    buffer_size: 100000
    batch_size: 256
  ppo:                            # paper Table 2: batch 128, lr 3e-4 / 3e-4, 2 x 64
    policy_hidden: [64, 64]
    value_hidden: [64, 64]
    policy_lr: 3.0e-4
    value_lr: 3.0e-4
    minibatch_size: 128
study:                            # `ndclf study configs/drone.yaml` (issue 9 protocol)
  # Crosswise discounts: paper 0.85 shaped, 0.97 SAC / 0.95 PPO baselines, each side also at the
  # other's discount. Axis of the paper's claim: seconds of data (frames × dt, dt = 0.1 s here).
  seeds: 5
  criterion: {metric: success_rate, threshold: 0.9}
  overrides: ["rl.eval_every=5000"]
  # Compared besides each variant's same-discount `baseline` (table.md, summary rows'
  # stats.comparisons): the paper's own pairs, whose discounts differ.
  comparisons:
    - {variant: sac-dclf-g0.85, against: sac-none-g0.97, label: "paper pair"}
    - {variant: ppo-dclf-g0.85, against: ppo-none-g0.95, label: "paper pair"}
    - {variant: ppo-reach-g0.95-fresh, against: ppo-none-g0.95-fresh,
       label: "headline, fresh seeds 100-109"}
    - {variant: ppo-reach_sampled-g0.95-fresh, against: ppo-none-g0.95-fresh,
       label: "issue 37 headline (T_Δ), fresh seeds 100-109"}
    - {variant: ppo-reach_sampled-g0.95, against: ppo-none-g0.95-same-commit,
       label: "issue 37 PPO screen, both sides at one commit"}
    - {variant: sac-reach_sampled-g0.97-fresh, against: sac-none-g0.97-fresh,
       label: "issue 37 SAC headline (T_Δ), fresh seeds 100-109"}
  variants:
    - {name: sac-none-g0.97, overrides: {rl.algo: sac, rl.shaping: none, rl.gamma: 0.97},
       claim: "3.6e3 s of data"}
    - {name: sac-none-g0.85, overrides: {rl.algo: sac, rl.shaping: none, rl.gamma: 0.85}}
    - {name: sac-dclf-g0.85, overrides: {rl.algo: sac, rl.shaping: dclf, rl.gamma: 0.85},
       baseline: sac-none-g0.85, claim: "1.5e3 s of data"}
    - {name: sac-dclf-g0.97, overrides: {rl.algo: sac, rl.shaping: dclf, rl.gamma: 0.97},
       baseline: sac-none-g0.97}
    - {name: ppo-none-g0.95, overrides: {rl.algo: ppo, rl.shaping: none, rl.gamma: 0.95},
       claim: "4.2e3 s of data"}
    - {name: ppo-none-g0.85, overrides: {rl.algo: ppo, rl.shaping: none, rl.gamma: 0.85}}
    - {name: ppo-dclf-g0.85, overrides: {rl.algo: ppo, rl.shaping: dclf, rl.gamma: 0.85},
       baseline: ppo-none-g0.85, claim: "1.5e3 s of data"}
    - {name: ppo-dclf-g0.95, overrides: {rl.algo: ppo, rl.shaping: dclf, rl.gamma: 0.95},
       baseline: ppo-none-g0.95}
    # Issue 22: the decomposed reach potential, exact here (the subsystems share no controls and
    # each holds its own target, so maxᵢTᵢ is the drone's minimum time to the product target;
    # `ndclf solve configs/drone.yaml --reach-only` writes the grids). β = cost_scale / dt = 5,
    # at which β·ΔT = −0.5 per step along an optimal path weighs like the cost, as on Dubins.
    # Screened on seeds 0-2 at the baselines' tuned discounts. The guided variant below is
    # declared but NOT run: at the task's 10 Hz no bang-bang controller of the reach W lands
    # (results/drone/control_reach.json: greedy of the max 0.00, of the sum 0.03; the sum's greedy
    # lands 100% only at 100 Hz), so a greedy guide would fill the buffer with crashes; a smooth
    # guide (the saturated LQR, or a QP with a smooth W) is the next step.
    - {name: ppo-reach-g0.95, overrides: {rl.algo: ppo, rl.shaping: reach, rl.gamma: 0.95,
       rl.beta: 5.0}, baseline: ppo-none-g0.95}
    - {name: sac-reach-g0.97, overrides: {rl.algo: sac, rl.shaping: reach, rl.gamma: 0.97,
       rl.beta: 5.0}, baseline: sac-none-g0.97}
    - {name: sac-reach-g0.97-guide, overrides: {rl.algo: sac, rl.shaping: reach, rl.gamma: 0.97,
       rl.beta: 5.0, rl.explore.guide: greedy, rl.explore.handover_steps: 25,
       rl.explore.handover_until: 50000}, baseline: sac-none-g0.97}
    # Issue 37: the sampled-data minimum time T_Δ at the env's 10 Hz (rl.shaping: reach_sampled,
    # maxᵢ T_Δ,ᵢ; `ndclf solve configs/drone.yaml` writes its grids). Past the controller gate:
    # its one-step lookahead lands 200/200 evaluation starts at 10 Hz (results/drone/control.json),
    # where the continuous maxᵢTᵢ's greedy lands 1/200. β = 5 as for `reach` (ΔT_Δ = −0.1 s per
    # step along an optimal path, so β·ΔT = −0.5 weighs like the cost). Screened on seeds 0-2.
    - {name: ppo-reach_sampled-g0.95, overrides: {rl.algo: ppo, rl.shaping: reach_sampled,
       rl.gamma: 0.95, rl.beta: 5.0}, baseline: ppo-none-g0.95}
    - {name: sac-reach_sampled-g0.97, overrides: {rl.algo: sac, rl.shaping: reach_sampled,
       rl.gamma: 0.97, rl.beta: 5.0}, baseline: sac-none-g0.97}
    # the lookahead guide rolls in for the first 25 steps of each episode until 5e4 frames, with
    # and without the shaping, so that the two effects separate
    - {name: sac-reach_sampled-g0.97-guide, overrides: {rl.algo: sac, rl.shaping: reach_sampled,
       rl.gamma: 0.97, rl.beta: 5.0, rl.explore.guide: lookahead, rl.explore.handover_steps: 25,
       rl.explore.handover_until: 50000}, baseline: sac-none-g0.97}
    - {name: sac-none-g0.97-guide, overrides: {rl.algo: sac, rl.shaping: none, rl.gamma: 0.97,
       rl.explore.guide: lookahead, rl.explore.potential: reach_sampled,
       rl.explore.handover_steps: 25, rl.explore.handover_until: 50000},
       baseline: sac-none-g0.97}
    # Issue 22 headline rows on fresh seeds 100-109, never used for tuning. PPO: the tuned
    # baseline (no shaping at 0.95, the best PPO baseline of seeds 0-4) and the shaped PPO variant
    # with the lowest IQM steps to success 0.9 on seeds 0-2: the exact reach potential maxᵢTᵢ at
    # 0.95, β 5 (30720, 30720, 30720; seed 2 landed after the declaration and confirmed it; the DCLF
    # at 0.95: 36864, 30720, 36864; at 0.85: 36864, 40960, 36864; the baseline: 40960, 30720, 45056).
    - {name: ppo-none-g0.95-fresh, overrides: {rl.algo: ppo, rl.shaping: none, rl.gamma: 0.95},
       first_seed: 100, seeds: 10}
    - {name: ppo-reach-g0.95-fresh, overrides: {rl.algo: ppo, rl.shaping: reach, rl.gamma: 0.95,
       rl.beta: 5.0}, first_seed: 100, seeds: 10}   # compared in study.comparisons (headline)
    # Issue 37 PPO headline on fresh seeds 100-109, declared (2026-12-24) before the PPO screen's
    # seed 2 landed: the one PPO setting of T_Δ screened, maxᵢ T_Δ,ᵢ at the tuned baseline's 0.95
    # and β 5 (seeds 0, 1: 36864, 30720 steps to success 0.9; the baseline 40960, 30720). The sum
    # was not screened for PPO (compute). Its baseline is ppo-none-g0.95-fresh as recorded (lane
    # pinned to 7e0a4bc), bit-identical at this code: results/drone/equivalence/ppo_baseline_fresh.json.
    - {name: ppo-reach_sampled-g0.95-fresh, overrides: {rl.algo: ppo, rl.shaping: reach_sampled,
       rl.gamma: 0.95, rl.beta: 5.0}, first_seed: 100, seeds: 10}
    # The PPO screen's baseline re-run on the screen's code (issue 38): ppo-none-g0.95's seeds 0-2
    # were recorded on code that parts from a5df4a2 at the second evaluation
    # (results/drone/equivalence/ppo_baseline_screen.json), so the screen pair is also compared
    # with this row, both sides at a5df4a2.
    - {name: ppo-none-g0.95-same-commit, overrides: {rl.algo: ppo, rl.shaping: none,
       rl.gamma: 0.95}, seeds: 3}
    # Issue 37 SAC headline, declared 2026-12-24 before the rest of the SAC screen lands. Rule: of
    # the SAC T_Δ settings with 3 tuning seeds recorded, the lowest IQM steps to success 0.9; so
    # far sac-reach_sampled-g0.97 (1.10e5, 1.40e5, 1.15e5: 0.86× [0.68, 0.99]); the guided one
    # never met 0.9 on seed 0. Both sides run on fresh seeds 100-109 on one commit (no SAC
    # baseline has fresh seeds recorded). Not run yet.
    - {name: sac-none-g0.97-fresh, overrides: {rl.algo: sac, rl.shaping: none, rl.gamma: 0.97},
       first_seed: 100, seeds: 10}
    - {name: sac-reach_sampled-g0.97-fresh, overrides: {rl.algo: sac, rl.shaping: reach_sampled,
       rl.gamma: 0.97, rl.beta: 5.0}, first_seed: 100, seeds: 10}
    # Issue 37: T_Δ combined by the sum, declared 2026-12-24 after both headlines were picked: a
    # screen on the tuning seeds 0-2, not a headline candidate. β 5 as for the max (along an
    # optimal path the sum falls by up to 3 × 0.1 s a step, the max by 0.1 s). Run at a5df4a2,
    # so PPO's is compared with the baseline re-run there (the SAC baseline is equivalent:
    # results/drone/equivalence/sac_baseline_screen.json).
    - {name: ppo-reach_sampled-sum-g0.95, overrides: {rl.algo: ppo, rl.shaping: reach_sampled,
       rl.combine: sum, rl.gamma: 0.95, rl.beta: 5.0}, baseline: ppo-none-g0.95-same-commit}
    - {name: sac-reach_sampled-sum-g0.97, overrides: {rl.algo: sac, rl.shaping: reach_sampled,
       rl.combine: sum, rl.gamma: 0.97, rl.beta: 5.0}, baseline: sac-none-g0.97}
