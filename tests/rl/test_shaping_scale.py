"""``ndclf scale`` / :func:`ndclf.rl.shaping_scale.shaping_scale`: the env-reward and shaping-term figures
against independent rollouts, the β = 1 override, the ``rl.shaping: none`` error and the CLI.

On configs/dubins.yaml with the shipped networks (checkpoints/dubins, rl.shaping: dclf, β = 50)
and short episodes. The independent rollouts draw the actions by the documented rule of
:func:`ndclf.rl.shaping_scale.random_action` (``−1 + 2·torch.rand((N, m), generator)`` for the [−1, 1]
action box) and count each copy's steps up to its first ``done``.
"""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from ndclf.config import load_config
from ndclf.rl.envs import make_env
from ndclf.rl.loop import build_train_env
from ndclf.rl.potentials import load_potential
from ndclf.rl.run import default_env_factory
from ndclf.rl.shaping_scale import collect_steps, shaping_scale

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "configs" / "dubins.yaml"
PIN = [f"checkpoint_dir={ROOT / 'checkpoints' / 'dubins'}"]


def _cfg(*overrides):
    return load_config(CONFIG, PIN + list(overrides))


def _rollout(env, episodes: int, seed: int, key: str) -> tuple[np.ndarray, list]:
    """``key`` of ``"next"`` at every step of each copy up to its first done (time-major, copy
    order), without resets; also the pre-step states and rewards for the cost check."""
    g = torch.Generator().manual_seed(seed)
    td = env.reset()
    alive = torch.ones(episodes, dtype=torch.bool)
    out, pairs = [], []
    while bool(alive.any()):
        td["action"] = -1.0 + 2.0 * torch.rand((episodes, 1), generator=g)
        td = env.step(td)
        nxt = td.get("next")
        out.append(nxt.get(key)[:, 0][alive])
        pairs.append((td.get("state")[alive], nxt.get("reward")[:, 0][alive]))
        alive &= ~nxt.get("done")[:, 0]
        td = nxt.exclude("reward", "done", "terminated", "truncated")
    return torch.cat(out).double().numpy(), pairs


def test_env_reward_figures_match_a_plain_env():
    """The |env reward| figures equal those of the same seeded random actions through the
    unshaped env; the reward there is −cost_scale·‖p‖ at the pre-step state (no success or exit
    within 0.5 s at 1 m/s from 1–2 m); episodes that end early (successes at 300 steps) count up
    to their end only."""
    episodes, seed = 6, 3
    for steps in (50, 300):
        cfg = _cfg(f"rl.env.max_steps={steps}")
        fig = shaping_scale(cfg, episodes, seed)
        env = make_env("dubins", episodes, settings=cfg.env_settings, seed=seed)
        r, pairs = _rollout(env, episodes, seed, "reward")
        assert fig["steps"] == r.size
        assert fig["env_reward_abs_median"] == pytest.approx(float(np.median(np.abs(r))), rel=1e-12)
        assert fig["env_reward_abs_mean"] == pytest.approx(float(np.abs(r).mean()), rel=1e-9)
        if steps == 50:
            assert r.size == episodes * steps
            cost = env.settings.cost_scale
            for state, reward in pairs:
                torch.testing.assert_close(reward, -cost * state[:, :2].norm(dim=-1))
        else:
            assert r.size < episodes * steps  # some random episodes reached the goal


def test_term_at_beta_one_scales_to_the_configured_beta():
    """β·(term at β = 1) equals the term a shaped training env at the config's β adds, step by
    step and in the figures (catches a measurement at the config's β instead of 1)."""
    episodes, seed = 5, 1
    cfg = _cfg("rl.env.max_steps=40")
    beta = cfg.rl.beta
    assert beta == 50.0
    W = load_potential(cfg)
    term = collect_steps(cfg, episodes, seed, potential=W)["term"].numpy()
    rl = dataclasses.replace(cfg.rl, num_envs=episodes, seed=seed)
    shaped = build_train_env(default_env_factory(cfg), rl, W)
    expected, _ = _rollout(shaped, episodes, seed, "shaping")
    assert term.shape == expected.shape
    np.testing.assert_allclose(beta * term, expected, rtol=1e-4, atol=1e-5)
    fig = shaping_scale(cfg, episodes, seed, potential=W)
    assert fig["term_abs_median"] * beta == pytest.approx(float(np.median(np.abs(expected))),
                                                          rel=1e-4)
    assert fig["beta_star"] == pytest.approx(fig["env_reward_abs_median"] / fig["term_abs_median"])
    assert fig["ratio_at_beta"] == pytest.approx(
        float(np.median(np.abs(expected))) / fig["env_reward_abs_median"], rel=1e-4)
    # rl.clip bounds β·term in training: the term at β = 1 is measured unclipped, the ratio
    # at the config's β clipped
    clipped = shaping_scale(_cfg("rl.env.max_steps=40", "rl.clip=0.5"), episodes, seed, potential=W)
    assert clipped["term_abs_median"] == fig["term_abs_median"] and clipped["clip"] == 0.5
    assert clipped["ratio_at_beta"] == pytest.approx(
        float(np.median(np.minimum(np.abs(expected), 0.5))) / fig["env_reward_abs_median"],
        rel=1e-4)
    assert clipped["ratio_at_beta"] < fig["ratio_at_beta"]


def test_single_copy_env_runs_its_episodes_one_after_another():
    """An env factory that takes one copy only: the episodes run in turn, with resets."""
    episodes, seed, steps = 3, 2, 30
    cfg = _cfg(f"rl.env.max_steps={steps}")

    def one_copy(num_envs, s):
        if num_envs != 1:
            raise ValueError("one copy only")
        return make_env("dubins", 1, settings=cfg.env_settings, seed=s)

    fig = shaping_scale(cfg, episodes, seed, env_factory=one_copy)
    env = make_env("dubins", 1, settings=cfg.env_settings, seed=seed)
    g = torch.Generator().manual_seed(seed)
    td, rewards = env.reset(), []
    for _ in range(episodes):
        for _ in range(steps):
            td["action"] = -1.0 + 2.0 * torch.rand((1, 1), generator=g)
            nxt = env.step(td).get("next")
            rewards.append(float(nxt.get("reward")))
            td = nxt.exclude("reward")
        assert bool(nxt.get("done"))
        td = env.reset()
    assert fig["steps"] == episodes * steps
    assert fig["env_reward_abs_median"] == pytest.approx(float(np.median(np.abs(rewards))))


def test_unshaped_config_is_a_clear_error(capsys):
    cfg = _cfg("rl.shaping=none")
    with pytest.raises(ValueError, match="rl.shaping is 'none'.*no shaping term"):
        shaping_scale(cfg, 2, 0)
    from ndclf.cli import main
    assert main(["scale", str(CONFIG), *sum((["--set", o] for o in PIN), []),
                 "--set", "rl.shaping=none", "--episodes", "2"]) == 2
    assert "rl.shaping is 'none'" in capsys.readouterr().err


def test_cli_prints_and_writes_json(tmp_path, capsys):
    from ndclf.cli import main
    out = tmp_path / "sub" / "scale.json"
    sets = ["--set", PIN[0], "--set", "rl.env.max_steps=20"]
    assert main(["scale", str(CONFIG), *sets, "--episodes", "3", "--seed", "4",
                 "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "beta* (medians equal)" in printed and "60 steps measured" in printed
    record = json.loads(out.read_text())
    assert set(record) == {"config", "overrides", "shaping", "combine", "shaping_mode",
                           "episodes", "seed", "steps", "env_reward_abs_median",
                           "env_reward_abs_mean", "term_abs_median", "term_abs_mean",
                           "beta_star", "beta", "clip", "ratio_at_beta"}
    assert record["config"] == str(CONFIG) and record["shaping"] == "dclf"
    assert (record["episodes"], record["seed"], record["steps"]) == (3, 4, 60)
    fig = shaping_scale(_cfg("rl.env.max_steps=20"), 3, 4)
    assert {k: record[k] for k in fig} == fig
    assert f"{fig['beta_star']:.6g}" in printed
