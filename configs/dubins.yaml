# Dubins car (paper §V.A): v = 1 m/s, |u| <= π/4 rad/s, positions in [-5, 5] m, θ periodic.
# Pipeline: ndclf solve configs/dubins.yaml && ndclf fit configs/dubins.yaml && ndclf train configs/dubins.yaml
experiment: dubins
system: dubins
subsystems:                       # the paper's decomposition (x1, θ), (x2, θ); bounds = state box
  - {name: x1_theta, shape: [101, 72]}
  - {name: x2_theta, shape: [101, 72]}
full_grid:                        # the 3D CLVF that `rl.shaping: clvf` compares against
  name: full
  shape: [61, 61, 48]
  # The car cannot stop: the smallest control-invariant set around the goal is the circle of the
  # minimum turning radius R = v / u_max = 4/π = 1.2732 m, so the full CLVF targets
  # g = max(‖p‖ − m, 0) with m the SCIS level. m is the computed one, not the closed form: the
  # SCIS pass (ndclf.grid_solver.scis; solve_clvf(..., scis=True)) on 81×81×48 over
  # [−3, 3]² × [−π, π) with g = ‖p‖ gives m = 1.2254 (−3.8%, a lower bound), converged in 27 sweeps.
  solver: {target_offset: 1.2254151979716035}
reach:                            # minimum-time-to-reach grids `ndclf solve` also writes (issue 10):
  subsystems: true                # <grid_dir>/reach_<subsystem>.pt, read by rl.shaping: reach
  full: true                      # <grid_dir>/reach_full.pt on full_grid, rl.shaping: reach_full
  # Issue 37: the sampled-data minimum time T_Δ (reach_sampled_<name>.pt, reach_sampled_full.pt).
  # The env's Δ = 0.01 s moves the car 1 cm, a tenth of a cell: one step stays inside its cell and
  # interpolation would smear T (error ~ h²/Δ), so the solve holds each control for 10 env steps
  # (the task of acting every 0.1 s: an upper bound of T_Δ at 0.01 s, which lies within 0.1 s of
  # it). The lookahead controller still acts every 0.01 s.
  sampled: true
  hold_steps: 10
solver:
  gamma: 0.2                      # CLVF decay rate, 1/s
  dtype: float64                  # what 'auto' gives below 4D; stated so the study's grid-shaped
                                  # records (solved in float64) stay comparable
  scheme: weno5
  rk_order: 3
  tol: 1.0e-3
fit:
  hidden: [64, 64]
rl:
  algo: sac
  shaping: dclf                   # none | dclf | dclf_grid | clvf | dclf_certified | reach | reach_full
  beta: 50.0                      # = cost_scale / dt: ΔW per step then weighs like the paper's
                                  # ΔW against a per-step cost ‖p‖·dt (with beta 1 it is ~3% of r)
  gamma: 0.9                      # paper: 0.99 baseline, 0.9 shaped (override with --set rl.gamma=0.99)
  frames: 30000
  sac:                            # paper Table 1: replay 1e4, batch 256, Adam 3e-4, 2 x 256
    hidden: [256, 256]
    buffer_size: 10000
    batch_size: 256
    actor_lr: 3.0e-4
    critic_lr: 3.0e-4
study:                            # `ndclf study configs/dubins.yaml` (issue 9 protocol)
  # Crosswise discounts: the paper's pair (0.9 shaped, 0.99 baseline) and each side at the other's
  # discount, so the effect of shaping and that of the discount are separated. `baseline` names
  # the variant a shaped one is compared with (same discount). Headline pair, --seeds 10: the best
  # shaped variant and the best-tuned baseline of the sweeps (sac-reach_full-g0.9, sac-none-g0.99).
  seeds: 5
  criterion: {metric: success_rate, threshold: 0.9}
  overrides: ["rl.eval_every=1000"]
  # Compared besides each variant's same-discount `baseline` (table.md, summary rows'
  # stats.comparisons): the paper's own pairs, whose discounts differ, the headline pair (best
  # shaped variant vs best-tuned baseline) and the best-β DCLF vs that baseline.
  comparisons:
    - {variant: sac-reach_full-g0.9, against: sac-none-g0.99, label: "headline"}
    - {variant: sac-dclf-g0.9, against: sac-none-g0.99, label: "paper pair"}
    - {variant: sac-dclf-g0.9-b2, against: sac-none-g0.99, label: "best β vs tuned baseline"}
    - {variant: sac-reach_full-g0.9-fresh, against: sac-none-g0.99-fresh,
       label: "headline, fresh seeds 100-109"}
    - {variant: sac-reach_full-g0.99-fresh, against: sac-none-g0.99-fresh,
       label: "second candidate, fresh seeds 100-109"}
  variants:
    - {name: sac-none-g0.99, overrides: {rl.algo: sac, rl.shaping: none, rl.gamma: 0.99},
       claim: "3e4 steps"}
    - {name: sac-none-g0.9, overrides: {rl.algo: sac, rl.shaping: none, rl.gamma: 0.9}}
    - {name: sac-dclf-g0.9, overrides: {rl.algo: sac, rl.shaping: dclf, rl.gamma: 0.9},
       baseline: sac-none-g0.9, claim: "< 12e3 steps"}
    # After the β sweep below (3 seeds each; best: β = 2), the other W variants of the DCLF family
    # run at β = 2; the potentials of the reach task (reach, reach_full: times in s, ΔT = −dt per
    # step along the optimal path) keep β = cost_scale / dt = 50, at which β·ΔT weighs like the cost.
    - {name: sac-dclf-g0.99-b2, overrides: {rl.algo: sac, rl.shaping: dclf, rl.gamma: 0.99,
       rl.beta: 2.0}, baseline: sac-none-g0.99}
    - {name: sac-dclf_grid-g0.9-b2, overrides: {rl.algo: sac, rl.shaping: dclf_grid, rl.gamma: 0.9,
       rl.beta: 2.0}, baseline: sac-none-g0.9}
    - {name: sac-clvf-g0.9-b2, overrides: {rl.algo: sac, rl.shaping: clvf, rl.gamma: 0.9,
       rl.beta: 2.0}, baseline: sac-none-g0.9}
    - {name: sac-dclf-max-g0.9-b2, overrides: {rl.algo: sac, rl.shaping: dclf, rl.combine: max,
       rl.gamma: 0.9, rl.beta: 2.0}, baseline: sac-none-g0.9}
    # Potentials that match the reach task (issue 10): −T with T = max of the subsystems' minimum
    # times to reach the goal ball (a lower bound of the full T; `ndclf solve configs/dubins.yaml`
    # writes the grids, per the `reach:` section), the full 3D T, and the max-combination of the DCLF.
    - {name: sac-reach-g0.9, overrides: {rl.algo: sac, rl.shaping: reach, rl.gamma: 0.9},
       baseline: sac-none-g0.9}
    - {name: sac-reach_full-g0.9, overrides: {rl.algo: sac, rl.shaping: reach_full, rl.gamma: 0.9},
       baseline: sac-none-g0.9}
    - {name: sac-reach_full-g0.99, overrides: {rl.algo: sac, rl.shaping: reach_full, rl.gamma: 0.99},
       baseline: sac-none-g0.99}
    - {name: sac-dclf-max-g0.9, overrides: {rl.algo: sac, rl.shaping: dclf, rl.combine: max,
       rl.gamma: 0.9}, baseline: sac-none-g0.9}   # β = 50, one seed (run before the sweep)
    # Tuning sweeps, 3 seeds each (`--variants ... --seeds 3`), equal budgets: the shaped run's β over
    # two decades (2 ... 200; β = 50 is sac-dclf-g0.9 above) and the baseline's discount x entropy
    # coefficient (learned α or a fixed 0.05) on a grid of the same size (4 settings each).
    - {name: sac-dclf-g0.9-b2, overrides: {rl.algo: sac, rl.shaping: dclf, rl.gamma: 0.9, rl.beta: 2.0},
       baseline: sac-none-g0.9}
    - {name: sac-dclf-g0.9-b10, overrides: {rl.algo: sac, rl.shaping: dclf, rl.gamma: 0.9, rl.beta: 10.0},
       baseline: sac-none-g0.9}
    - {name: sac-dclf-g0.9-b200, overrides: {rl.algo: sac, rl.shaping: dclf, rl.gamma: 0.9, rl.beta: 200.0},
       baseline: sac-none-g0.9}
    - {name: sac-none-g0.9-a0.05, overrides: {rl.algo: sac, rl.shaping: none, rl.gamma: 0.9, rl.sac.alpha: 0.05}}
    - {name: sac-none-g0.99-a0.05, overrides: {rl.algo: sac, rl.shaping: none, rl.gamma: 0.99, rl.sac.alpha: 0.05}}
    # Issue 22 diagnosis, 3 seeds each: the shaping form, the discount and β unconfounded. The
    # paper's DCLF at β = 50 in the potential form (γ 0.9; r − β(γW(x') − W(x)), no running cost)
    # and in the difference form at γ 0.99 (running cost β(1 − γ)/γ·W ≈ 0.5·W instead of 5.6·W);
    # the decomposed reach potential likewise (potential form at 0.9, difference form at 0.99).
    - {name: sac-dclf-g0.9-pot, overrides: {rl.algo: sac, rl.shaping: dclf, rl.gamma: 0.9,
       rl.shaping_mode: potential}, baseline: sac-none-g0.9}
    - {name: sac-dclf-g0.99, overrides: {rl.algo: sac, rl.shaping: dclf, rl.gamma: 0.99},
       baseline: sac-none-g0.99}
    - {name: sac-reach-g0.9-pot, overrides: {rl.algo: sac, rl.shaping: reach, rl.gamma: 0.9,
       rl.shaping_mode: potential}, baseline: sac-none-g0.9}
    - {name: sac-reach-g0.99, overrides: {rl.algo: sac, rl.shaping: reach, rl.gamma: 0.99},
       baseline: sac-none-g0.99}
    # Issue 22 mechanisms (3 seeds each on 0-2, then the best on fresh seeds): controller-guided
    # exploration, the greedy controller of the decomposed reach W = maxᵢTᵢ (success 1.00 from the
    # task's starts, results/dubins/control.json) acting, with noise 0.3, for SAC's 1000 warm-up
    # frames and then for the first h steps of each episode, h decaying from 150 to 0 at 1e4
    # frames; with and without the reach shaping (β 50), at the baseline's tuned discount 0.99.
    - {name: sac-reach-g0.99-guide, overrides: {rl.algo: sac, rl.shaping: reach, rl.gamma: 0.99,
       rl.explore.guide: greedy, rl.explore.handover_steps: 150,
       rl.explore.handover_until: 10000}, baseline: sac-none-g0.99}
    - {name: sac-none-g0.99-guide, overrides: {rl.algo: sac, rl.shaping: none, rl.gamma: 0.99,
       rl.explore.guide: greedy, rl.explore.potential: reach, rl.explore.handover_steps: 150,
       rl.explore.handover_until: 10000}, baseline: sac-none-g0.99}
    # Issue 37: the decomposed sampled-data time maxᵢ T_Δ,ᵢ (lookahead success 0.995 at the env's
    # 100 Hz, results/dubins/control.json) shaping SAC with its own lookahead as the guide, on the
    # schedule above: the cheapest place to see whether the guide adds to a potential whose
    # controller works (declared 2026-12-24; 3 tuning seeds).
    - {name: sac-reach_sampled-g0.99-guide, overrides: {rl.algo: sac, rl.shaping: reach_sampled,
       rl.gamma: 0.99, rl.explore.guide: lookahead, rl.explore.handover_steps: 150,
       rl.explore.handover_until: 10000}, baseline: sac-none-g0.99}
    # Issue 22 diagnosis of the reach plateau (examples/diagnosis/reach_plateau.py on seed 0 at
    # 9e3 frames): the greedy controller of maxᵢTᵢ rides the max's switching surface (52% of its
    # steps within 0.05 s of T₁ = T₂; success 1.00), the learned policy rarely (10%; success 0.75,
    # ΔT per step −0.13·dt against −0.89·dt). A smooth maximum (τ = 0.1 s) credits progress of
    # both subsystems near the surface.
    - {name: sac-reach-smoothmax-g0.9, overrides: {rl.algo: sac, rl.shaping: reach,
       rl.combine: smoothmax, rl.combine_temperature: 0.1, rl.gamma: 0.9},
       baseline: sac-none-g0.9}
    # Its second setting (declared 2026-12-17 18:55, after the first's 3 seeds: 15000, 23000,
    # 15000 steps, all met, against the hard max's never, never, 18000): the same smooth maximum at
    # the baseline's tuned discount 0.99, which on the full reach grid was the better discount.
    - {name: sac-reach-smoothmax-g0.99, overrides: {rl.algo: sac, rl.shaping: reach,
       rl.combine: smoothmax, rl.combine_temperature: 0.1, rl.gamma: 0.99},
       baseline: sac-none-g0.99}
    # Issue 22 mechanism screen, the beta schedule (declared 2026-12-17 18:00, one setting, 3 seeds
    # on 0-2): shaped runs at the baseline's discount 0.99 rise early and then sit below it
    # (sac-reach-g0.99: final success 0.65, 0.80 on seeds 0, 1; sac-dclf-g0.99: 1 of 3 met 0.9, then
    # fell back), so the term fades linearly from beta 50 to 0 at 1e4 frames (the reach-shaped
    # rise is at ~5e3, the baseline meets 0.9 at ~1.5e4) and the env reward alone sets the optimum
    # after it; for the decomposed reach potential and the paper's DCLF.
    - {name: sac-reach-g0.99-decay, overrides: {rl.algo: sac, rl.shaping: reach, rl.gamma: 0.99,
       rl.beta_schedule.kind: linear, rl.beta_schedule.until: 10000}, baseline: sac-none-g0.99}
    - {name: sac-dclf-g0.99-decay, overrides: {rl.algo: sac, rl.shaping: dclf, rl.gamma: 0.99,
       rl.beta_schedule.kind: linear, rl.beta_schedule.until: 10000}, baseline: sac-none-g0.99}
    # Issue 22 headline rows on fresh seeds 100-109, never used for tuning: the best shaped
    # variant of the tuning seeds (reach_full at 0.9: IQM 7000 steps on seeds 0-9, 0.45x) and the
    # best-tuned baseline (no shaping at 0.99, the best of its 4-setting sweep).
    - {name: sac-reach_full-g0.9-fresh, overrides: {rl.algo: sac, rl.shaping: reach_full,
       rl.gamma: 0.9}, first_seed: 100, seeds: 10}   # compared in study.comparisons (headline)
    - {name: sac-none-g0.99-fresh, overrides: {rl.algo: sac, rl.shaping: none, rl.gamma: 0.99},
       first_seed: 100, seeds: 10}
    # Second candidate on the same fresh seeds (run after the first's result was known; both are
    # reported): reach_full at the baseline's discount 0.99, the better of the two reach_full
    # settings on the tuning seeds both ran (0-4: IQM 6000 against 6700 steps, final success
    # 0.85-1.00 against 0.80-1.00).
    - {name: sac-reach_full-g0.99-fresh, overrides: {rl.algo: sac, rl.shaping: reach_full,
       rl.gamma: 0.99}, first_seed: 100, seeds: 10}
