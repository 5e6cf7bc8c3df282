"""Why SAC shaped by the decomposed reach potential maxᵢTᵢ plateaus on Dubins (issue 22).

Given a trained run (its ``checkpoint.pt``), this script rolls out, from the evaluation's starts
(same seed as the run's evaluation), the learned deterministic policy and the greedy controller
of the same W, and measures on the visited states:

* **agreement**: the share of the policy's states where its steering has the sign of the greedy
  controller's (bang-bang on ∂W/∂θ), split by region (near the max's switching surface or not);
* **ΔT noise**: along the greedy controller's own rollouts each step should lower maxᵢTᵢ by dt
  (Ṫ = −1 on an optimal path of the active subsystem); the spread of ΔT/dt + 1 is the
  interpolated grid's noise, compared with the size of β·ΔT and of the env reward;
* **switching surface**: the share of transitions with |T₁ − T₂| < ``--surface`` s, where the
  max changes its active subsystem and its gradient jumps;
* **the running cost** of the difference form, β(1 − γ)/γ·W(x'), against the env reward.

Usage (after ``ndclf solve configs/dubins.yaml`` for the reach grids)::

    ndclf train configs/dubins.yaml --set rl.shaping=reach --set rl.gamma=0.9 \\
        --set rl.eval_every=1000 --set rl.log_dir=runs_diag
    python examples/diagnosis/reach_plateau.py configs/dubins.yaml runs_diag/dubins/sac-reach-seed0 \\
        --json results/dubins/diagnosis_reach.json

Writes one JSON object (``--json``) and prints it.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import torch


def rollout(env, act, seed: int, max_steps: int = 100_000):
    """States ``(T+1, N, n)``, actions ``(T, N, m)``, env rewards ``(T, N)``, alive ``(T, N)`` and
    success ``(N,)`` of one deterministic episode per env copy."""
    from ndclf.rl.evaluation import run_episodes

    states, actions, rewards, alive = [], [], [], []

    def record(td, nxt, running):
        n = running.shape[0]
        if not states:
            states.append(td.get("state").reshape(n, -1).clone())
        states.append(nxt.get("state").reshape(n, -1).clone())
        actions.append(td.get("action").reshape(n, -1).clone())
        rewards.append(nxt.get("reward").reshape(n).clone())
        alive.append(running.clone())

    success, _ = run_episodes(env, lambda td, running: act(td), seed, max_steps, on_step=record)
    return (torch.stack(states), torch.stack(actions), torch.stack(rewards), torch.stack(alive),
            success)


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("config")
    p.add_argument("run_dir", help="the trained run's folder (checkpoint.pt)")
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--surface", type=float, default=0.05,
                   help="|T1 - T2| below which a state counts as on the switching surface, s")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)

    from ndclf.config import load_config
    from ndclf.control import greedy_control
    from ndclf.rl.checkpoint import load_checkpoint
    from ndclf.rl.envs import make_env
    from ndclf.rl.sac import SACAgent
    from ndclf.rl.potentials import load_potential
    from ndclf.rl.train import EVAL_SEED_OFFSET
    from ndclf.systems import get_definition

    torch.set_num_threads(1)
    cfg = load_config(args.config, overrides=["rl.shaping=reach"])
    definition = get_definition(cfg.system)
    system = definition.system
    W = load_potential(cfg)                         # maxᵢ Tᵢ (GridDCLF, combine max)
    to_action = definition.action_of_control()
    env = make_env(cfg.system, args.episodes, cfg.env_settings,
                   seed=cfg.rl.seed + EVAL_SEED_OFFSET)
    obs_dim = env.observation_spec["observation"].shape[-1]
    agent = SACAgent(obs_dim, system.control_dim, cfg.rl.sac, 0.9)
    agent.load_training_state(load_checkpoint(args.run_dir)["agent"])
    dt = float(cfg.env_settings.dt)
    beta, gamma = cfg.rl.beta, 0.9

    def greedy_action(x):
        return to_action(greedy_control(W, system, x.to(torch.float64))).clamp(-1, 1)

    seed = cfg.rl.seed + EVAL_SEED_OFFSET
    runs = {
        "policy": rollout(env, lambda td: agent.act(td.get("observation"), deterministic=True),
                          seed),
        "greedy": rollout(env, lambda td: greedy_action(td.get("state")), seed),
    }
    out = {"config": args.config, "run_dir": str(args.run_dir), "episodes": args.episodes,
           "dt": dt, "beta": beta, "gamma": gamma, "surface_threshold_s": args.surface}
    for name, (states, actions, rewards, alive, success) in runs.items():
        T, N, n = states.shape[0] - 1, states.shape[1], states.shape[2]
        x = states[:-1][alive].to(torch.float64)
        xn = states[1:][alive].to(torch.float64)
        sub = W.subsystem_values(x)                  # (K, 2): T1, T2 per state
        if sub.shape[0] != x.shape[0]:
            sub = sub.T
        w, wn = W(x), W(xn)
        dT = (wn - w)
        on_surface = (sub[:, 0] - sub[:, 1]).abs() < args.surface
        a = actions[alive].reshape(-1)
        g = greedy_action(x.float()).reshape(-1)
        agree = torch.sign(a) == torch.sign(g)
        noise = dT / dt + 1.0
        r = rewards[alive]
        running_cost = beta * (1 - gamma) / gamma * wn
        out[name] = {
            "success_rate": float(success.float().mean()),
            "transitions": int(alive.sum()),
            "share_on_switching_surface": float(on_surface.double().mean()),
            "steering_sign_agreement_with_greedy": float(agree.double().mean()),
            "agreement_on_surface": float(agree[on_surface].double().mean())
            if on_surface.any() else None,
            "agreement_off_surface": float(agree[~on_surface].double().mean())
            if (~on_surface).any() else None,
            "mean_abs_action_minus_greedy": float((a - g).abs().mean()),
            "dT_over_dt_mean": float((dT / dt).mean()),
            "dT_noise_std": float(noise.std()),
            "dT_noise_std_off_surface": float(noise[~on_surface].std()),
            "beta_dT_abs_mean": float((beta * dT).abs().mean()),
            "beta_dT_noise_std": float((beta * dt * noise).std()),
            "env_reward_abs_mean": float(r.abs().mean()),
            "running_cost_mean": float(running_cost.mean()),
            "W_mean": float(w.mean()),
            "final_T_mean_failed": float(W(states[-1][~success].to(torch.float64)).mean())
            if (~success).any() else None,
        }
    text = json.dumps(out, indent=2)
    print(text)
    if args.json:
        Path(args.json).write_text(text + "\n")
    return out


if __name__ == "__main__":
    main()
