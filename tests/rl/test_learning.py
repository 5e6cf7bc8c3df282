"""Tests that fail when the RL pipeline is broken: a learner must learn, evaluation must count.

Mutations these tests (with tests/rl/test_sac.py) are meant to catch; each one was applied by hand
and made ``python -m pytest tests/rl`` fail:

1. the agent is fed reward 0 instead of the collected reward (``train.py``, the SAC update's
   ``"reward"``; PPO: a zero reward in the collected batch) -> ``test_sac_learns_*``,
   ``test_ppo_learns_*``;
2. every transition is stored as terminated, so nothing is bootstrapped (``train.py``, the SAC
   update's ``"terminated"``) -> ``test_sac_learns_*`` (the task's reward is the same constant on
   every step: only bootstrapping tells a good action from a bad one);
3. the evaluation reports success on every episode (``success |= … | True`` in
   ``evaluation.py``) -> ``test_evaluate_counts_scripted_outcomes_exactly`` and the
   ``reward 0`` halves of the learning tests;
4. SAC bootstraps from the online critics instead of the target critics (``sac.py``) ->
   ``test_sac.py::test_fused_loss_equals_torchrl_sacloss_after_targets_moved``;
5. the α loss without ``logp.detach()`` (``sac.py``) ->
   ``test_sac.py::test_update_gradients_equal_torchrl_losses_backpropagated_separately``.

The learning task (:class:`toy_env.GoalEnv`): a 1D integrator x' = x + 0.2·a, |a| ≤ 1, from
x₀ ~ U[-1, 1] to |x| < 0.1 within 20 steps, reward −1 on every step. The optimal policy
a = −sign(x) reaches the goal from every start in at most 5 steps; the untrained (near-constant)
deterministic policy reaches it from ~10% of the starts. With reward 0 nothing can be learned.
"""

from types import SimpleNamespace

import pytest
import torch

from ndclf.rl.evaluation import evaluate
from ndclf.rl.settings import PPOSettings, RLSettings, SACSettings
from ndclf.rl.run import prepare
from ndclf.rl.train import train as _train


def train(cfg, **kw):
    """A run of a config: prepared (without the run-folder check), then trained."""
    return _train(prepare(cfg, check_folder=False, **kw))

from toy_env import GoalEnv, ScriptedEnv

LEARNED = 0.9
# a constant action reaches the goal from at most ~55% of the starts (those on the side it moves
# towards): a run that does not learn stays below this
NOT_LEARNED = 0.75


def _cfg(tmp_path, algo, seed, frames):
    rl = RLSettings(algo=algo, shaping="none", gamma=0.9, seed=seed, frames=frames, num_envs=8,
                    eval_every=0, eval_episodes=64, checkpoint_every=0, log_every=1000,
                    log_dir=str(tmp_path / "runs"), progress=False,
                    sac=SACSettings(hidden=[32, 32], batch_size=128, buffer_size=5000,
                                    frames_per_batch=40, updates_per_batch=20,
                                    init_random_frames=200, alpha=0.02, actor_lr=1e-3,
                                    critic_lr=1e-3),
                    ppo=PPOSettings(policy_hidden=[32], value_hidden=[32], frames_per_batch=256,
                                    epochs=4, minibatch_size=64, policy_lr=3e-3, value_lr=3e-3))
    return SimpleNamespace(experiment=f"learn-{algo}", system="goal", checkpoint_path=tmp_path,
                           grid_dir=tmp_path, rl=rl)


def _factory(step_cost):
    return lambda num_envs, seed: GoalEnv(num_envs=num_envs, seed=seed, step_cost=step_cost)


def test_sac_learns_the_goal_task_and_not_with_reward_zero(tmp_path):
    # measured at these settings: success 1.0 and mean length 2.6-2.8 on seeds 0-3, ~6 s per run
    seed = 0
    learned = train(_cfg(tmp_path / "r", "sac", seed, 2000), env_factory=_factory(1.0))
    assert learned.final_eval["success_rate"] >= LEARNED, learned.final_eval
    # the optimal policy needs 2.75 steps on average over these starts; the untrained one ~18
    assert learned.final_eval["episode_length"] < 6.0
    blind = train(_cfg(tmp_path / "z", "sac", seed, 2000), env_factory=_factory(0.0))
    assert blind.final_eval["success_rate"] < NOT_LEARNED, blind.final_eval


def test_ppo_learns_the_goal_task_and_not_with_reward_zero(tmp_path):
    learned = train(_cfg(tmp_path / "r", "ppo", 0, 4096), env_factory=_factory(1.0))
    assert learned.final_eval["success_rate"] >= LEARNED, learned.final_eval
    assert learned.final_eval["episode_length"] < 6.0
    blind = train(_cfg(tmp_path / "z", "ppo", 0, 4096), env_factory=_factory(0.0))
    assert blind.final_eval["success_rate"] < NOT_LEARNED, blind.final_eval


def test_evaluate_counts_scripted_outcomes_exactly():
    lengths = [3, 5, 2, 7, 7, 4]
    kinds = ["success", "failure", "success", "timeout", "timeout", "failure"]
    rewards = [1.0, -2.0, 0.5, -0.1, -0.3, -1.0]
    env = ScriptedEnv(lengths, kinds, rewards)
    calls = []

    def act(obs):
        calls.append(obs.shape)
        return torch.zeros(obs.shape[0], 1)

    out = evaluate(env, act, seed=0)
    assert out["success_rate"] == pytest.approx(2 / 6)
    assert out["failure_rate"] == pytest.approx(2 / 6)
    assert out["timeout_rate"] == pytest.approx(2 / 6)
    returns = [r * n for r, n in zip(rewards, lengths)]
    assert out["mean_return"] == pytest.approx(sum(returns) / 6, rel=1e-6)
    assert out["episode_length"] == pytest.approx(sum(lengths) / 6)
    assert len(calls) == max(lengths)  # stops when the last copy is done
    # an episode cut by max_steps is a timeout, its return and length cut there
    cut = evaluate(ScriptedEnv([3, 5], ["success", "success"], [1.0, 1.0]), act, max_steps=4)
    assert cut["success_rate"] == 0.5 and cut["timeout_rate"] == 0.5
    assert cut["episode_length"] == pytest.approx(3.5) and cut["mean_return"] == pytest.approx(3.5)
    # rates are exact fractions: 18 successes of 20 is 0.9, not float32's 0.8999999762, so a
    # ">= 0.9" criterion holds
    twenty = evaluate(ScriptedEnv([2] * 20, ["success"] * 18 + ["failure"] * 2, [0.0] * 20), act)
    assert twenty["success_rate"] == 0.9 and twenty["failure_rate"] == 0.1
