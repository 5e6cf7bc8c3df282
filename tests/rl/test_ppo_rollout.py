"""PPO's lean rollout (ndclf.rl.ppo.PPO.collect, TanhGaussianActor.explore) against what TorchRL's
Collector gathers with the ProbabilisticActor / TanhNormal it replaced: the same numbers, bit for
bit, under the same seed.

Mutations tried (each makes a test here fail): ``explore`` without the safe-tanh clamp; its
log-density with ``scale.log()`` dropped; the batch's log-probabilities stacked on the wrong dim; the rollout starting from ``env.fake_tensordict()`` instead
of a reset; the batch stacked on dim 0.
"""

import torch
from tensordict import TensorDict
from torchrl.collectors import Collector
from torchrl.envs import TransformedEnv
from torchrl.envs.utils import ExplorationType, set_exploration_type

from ndclf.rl.loop import build_train_env
from ndclf.rl.networks import _TANH_LIMIT as TANH_LIMIT
from ndclf.rl.ppo import PPO
from ndclf.rl.settings import PPOSettings, RLSettings
from toy_env import ToyEnv


def _rl(num_envs=4, fpb=24) -> RLSettings:
    ppo = PPOSettings(policy_hidden=[16, 16], value_hidden=[16], frames_per_batch=fpb,
                      minibatch_size=8, epochs=1)
    return RLSettings(algo="ppo", shaping="dclf", num_envs=num_envs, ppo=ppo).validate()


def test_explore_draws_what_the_tanh_normal_draws_bit_for_bit():
    torch.manual_seed(0)
    agent = PPO(_rl(), 3, 2).agent
    with torch.no_grad():  # large means: tanh saturates to ±1 in float32 and the clamp acts
        agent.actor.net[-1].weight[0].mul_(40.0)
    clamped = 0
    for shape in [(), (5,)]:
        for i in range(40):
            obs = torch.randn(*shape, 3) * 4
            torch.manual_seed(i)
            with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
                ref = agent.policy(TensorDict(observation=obs, batch_size=shape))
            torch.manual_seed(i)
            with torch.no_grad():
                action, log_prob = agent.actor.explore(obs)
            assert torch.equal(action, ref["action"]), (shape, i)
            assert torch.equal(log_prob, ref["action_log_prob"]), (shape, i)
            clamped += int((action.abs() == TANH_LIMIT).sum())
    assert clamped > 5


def test_log_probs_of_a_stacked_batch_equal_each_steps():
    """explore_log_prob on the pieces of many steps stacked (what PPO.collect does once per batch)
    gives explore's per-step values bit for bit, tanh saturation included."""
    torch.manual_seed(1)
    actor = PPO(_rl(), 3, 2).agent.actor
    with torch.no_grad():
        actor.net[-1].weight[0].mul_(40.0)
        layers = actor.plain_layers()
        per_step, parts = [], []
        for i in range(300):
            obs = torch.randn(4, 3) * 4
            torch.manual_seed(i)
            action, log_prob = actor.explore(obs)
            torch.manual_seed(i)
            action2, pieces = actor.explore_parts(obs, layers)
            assert torch.equal(action, action2)
            per_step.append(log_prob)
            parts.append(pieces)
        stacked = actor.explore_log_prob(*(torch.stack(p, 1) for p in zip(*parts)))
    assert torch.equal(stacked, torch.stack(per_step, 1))


def _env(rl):
    return build_train_env(lambda n, s: ToyEnv(num_envs=n, horizon=5, seed=s), rl,
                           potential=lambda x: x.abs().sum(-1))


def test_the_lean_rollout_collects_what_the_collector_collected():
    rl = _rl()
    torch.manual_seed(3)
    ppo = PPO(rl, 1, 1)
    env_a, env_b = _env(rl), _env(rl)
    assert isinstance(env_a, TransformedEnv)
    torch.manual_seed(7)
    collector = Collector(env_a, ppo.agent.policy, frames_per_batch=rl.ppo.frames_per_batch,
                          total_frames=3 * rl.ppo.frames_per_batch, trust_policy=True,
                          auto_register_policy_transforms=False)
    old = [b.clone() for b in collector]
    collector.shutdown()
    torch.manual_seed(7)
    new = list(ppo.collect(env_b, 0, 3 * rl.ppo.frames_per_batch))
    assert len(new) == len(old) == 3
    done = 0
    for a, b in zip(old, new):
        assert b.batch_size == a.batch_size == torch.Size([4, 6])  # (envs, time): time last
        keys = set(b.keys(True, True))
        assert keys <= set(a.keys(True, True))
        assert {"action", "action_log_prob", ("next", "reward"), ("next", "W")} <= keys
        for k in keys:
            assert torch.equal(a.get(k), b.get(k)), k
        done += int(b.get(("next", "done")).sum())
    assert done >= 8  # episodes ended and the envs were reset inside the batches


def test_the_rollout_stops_at_total_and_one_env_batches_are_time_only():
    rl = _rl(num_envs=1, fpb=8)
    torch.manual_seed(0)
    ppo = PPO(rl, 1, 1)
    batches = list(ppo.collect(_env(rl), 8, 32))  # resumed at 8 frames: 3 batches to 32
    assert [b.batch_size for b in batches] == [torch.Size([1, 8])] * 3
