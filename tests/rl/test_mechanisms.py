"""Mechanisms that use W beside the shaped reward: the β schedule and controller-guided
exploration (ndclf.rl.settings.BetaScheduleSettings / ExploreSettings, ndclf.rl.guide,
ndclf.rl.loop.make_agent, the SAC agent).

Mutations tried (each makes a test here fail): a schedule that never decays (``factor`` returning
1.0); the exponential schedule without its cut at ``until``; the SAC minibatch's reward taken as
stored (``rescale_reward`` skipped); the guide replaced by the learner during the warm-up (mask all
False); the hand-over mask ``<=`` instead of ``<``; the noise drawn from the global generator.
"""

import math

import pytest
import torch
from tensordict import TensorDict

from ndclf.config import ConfigError, load_config
from ndclf.rl.guide import GuidedPolicy
from ndclf.rl.loop import SCHEDULE_KEYS, Learner
from ndclf.rl.settings import (BetaScheduleSettings, ExploreSettings, RLSettings, SACSettings)
from toy_env import ToyEnv


# ---------------------------------------------------------------------------- β schedule
def test_schedule_factors_match_their_closed_forms():
    const = BetaScheduleSettings().validate()
    lin = BetaScheduleSettings("linear", 1000).validate()
    exp = BetaScheduleSettings("exponential", 1000).validate()
    assert [const.factor(t) for t in (0, 10**6)] == [1.0, 1.0]
    assert [lin.factor(t) for t in (0, 250, 500, 1000, 5000)] == [1.0, 0.75, 0.5, 0.0, 0.0]
    assert exp.factor(0) == 1.0
    assert exp.factor(500) == pytest.approx(0.1, rel=1e-12)  # 0.01^(1/2)
    assert exp.factor(999) == pytest.approx(0.01 ** 0.999, rel=1e-12)
    assert exp.factor(1000) == 0.0 and exp.factor(2000) == 0.0


@pytest.mark.parametrize("kw, field", [({"kind": "cosine"}, "kind"),
                                       ({"kind": "linear", "until": 0}, "until"),
                                       ({"kind": "linear", "until": -5}, "until")])
def test_bad_schedules_name_the_field(kw, field):
    with pytest.raises(ValueError, match=field):
        BetaScheduleSettings(**kw).validate()


def _sac_rl(**kw) -> RLSettings:
    sac = SACSettings(hidden=[8], batch_size=4, buffer_size=64, frames_per_batch=8,
                      updates_per_batch=2, init_random_frames=8)
    return RLSettings(algo="sac", shaping="dclf", beta=2.0, sac=sac, **kw).validate()


def _batch(n: int, gen: torch.Generator) -> TensorDict:
    env_r = torch.rand(n, 1, generator=gen)
    term = torch.rand(n, 1, generator=gen) - 0.5
    nxt = TensorDict(observation=torch.rand(n, 1, generator=gen), reward=env_r + term,
                     env_reward=env_r, shaping=term, terminated=torch.zeros(n, 1, dtype=torch.bool),
                     batch_size=[n])
    return TensorDict(observation=torch.rand(n, 1, generator=gen),
                      action=torch.rand(n, 1, generator=gen), next=nxt, batch_size=[n])


@pytest.mark.parametrize("kind", ["linear", "exponential"])
def test_sac_minibatches_rebuild_the_reward_with_the_scheduled_weight(kind):
    rl = _sac_rl(beta_schedule=BetaScheduleSettings(kind, 100))
    learner = Learner(rl, 1, 1)
    assert set(SCHEDULE_KEYS) <= set(learner.replay_keys)
    seen = []
    learner.agent.update = lambda b: seen.append(b.clone()) or TensorDict({}, batch_size=[])
    gen = torch.Generator().manual_seed(0)
    for frames in (8, 50, 100):
        seen.clear()
        learner.update(_batch(8, gen), frames)
        s = rl.beta_schedule.factor(frames)
        assert len(seen) == 2
        for b in seen:
            nxt = b.get("next")
            expected = nxt.get("env_reward") + s * nxt.get("shaping")
            assert torch.equal(nxt.get("reward"), expected)
    # at `until` the term is gone: the agent learns from the env reward alone
    assert torch.equal(seen[0].get(("next", "reward")), seen[0].get(("next", "env_reward")))


def test_constant_schedule_keeps_the_stored_reward_and_keys():
    learner = Learner(_sac_rl(), 1, 1)
    assert not learner.scheduled and not set(SCHEDULE_KEYS) & set(learner.replay_keys)
    seen = []
    learner.agent.update = lambda b: seen.append(b.clone()) or TensorDict({}, batch_size=[])
    batch = _batch(8, torch.Generator().manual_seed(1))
    learner.update(batch, 8)
    stored = batch.get(("next", "reward"))
    for b in seen:  # sampled rows are rows of the stored batch, reward untouched
        r = b.get(("next", "reward")).reshape(-1)
        assert all(bool((stored.reshape(-1) == v).any()) for v in r)


# ---------------------------------------------------------------------------- guided exploration
def _controller(x):
    """A known controller: u = −3x (in the toy's units), so a = clip(−3x)."""
    return -3.0 * x


def _identity(u):
    return u.float()


def test_the_guide_fills_the_warm_up_and_the_learner_acts_after():
    from torchrl.collectors import Collector

    rl = _sac_rl(explore=ExploreSettings(guide="greedy", noise=0.0))
    learner = Learner(rl, 1, 1, guide=(_controller, _identity, False))
    assert learner.random_frames_left(0) == 0  # no uniform warm-up: the guide acts instead
    env = ToyEnv(num_envs=2, horizon=20, seed=3)
    policy = learner.collector_policy()
    learner.set_frames(0)
    collector = Collector(env, policy, frames_per_batch=8, total_frames=16, trust_policy=True,
                          auto_register_policy_transforms=False)
    batches = []
    for i, batch in enumerate(collector):
        batches.append(batch.clone())
        learner.set_frames(8 * (i + 1))  # after the first batch the warm-up (8 frames) is over
    collector.shutdown()
    warm, later = batches
    guide = (-3.0 * warm.get("state")).clamp(-1, 1)
    assert torch.equal(warm.get("action"), guide)
    later_guide = (-3.0 * later.get("state")).clamp(-1, 1)
    assert not torch.allclose(later.get("action"), later_guide)


def test_handover_guides_the_first_steps_of_each_episode():
    explore = ExploreSettings(guide="greedy", noise=0.0, handover_steps=10, handover_until=110)
    agent_action = torch.full((4, 1), 0.25)

    class Agent:
        def act(self, obs, deterministic=False):
            return agent_action.clone()

    policy = GuidedPolicy(Agent(), _controller, _identity, explore, warmup=10, seed=0)
    state = torch.tensor([[0.1], [0.2], [-0.1], [-0.2]])
    steps = torch.tensor([[0], [4], [5], [9]])
    policy.frames = 60  # h = 10·(1 − 50/100) = 5: steps 0..4 guided
    assert explore.handover(60, 10) == 5.0
    a = policy(state, state, steps)
    expected = torch.tensor([[-0.3], [-0.6], [0.25], [0.25]])
    assert torch.allclose(a, expected)
    policy.frames = 110  # hand-over over: the learner everywhere
    assert torch.equal(policy(state, state, steps), agent_action)
    policy.frames = 5    # warm-up: the guide everywhere
    assert torch.allclose(policy(state, state, steps), (-3 * state).clamp(-1, 1))
    assert policy.guided_fraction() == pytest.approx((2 + 0 + 4) / 12)


def test_guide_noise_is_seeded_and_leaves_the_global_stream_alone():
    explore = ExploreSettings(guide="greedy", noise=0.5)
    state = torch.zeros(256, 1)
    p1 = GuidedPolicy(None, _controller, _identity, explore, warmup=10, seed=4)
    p2 = GuidedPolicy(None, _controller, _identity, explore, warmup=10, seed=4)
    torch.manual_seed(0)
    before = torch.random.get_rng_state()
    a1 = p1(state, state)
    assert torch.equal(torch.random.get_rng_state(), before)
    assert torch.equal(a1, p2(state, state))
    assert a1.std().item() == pytest.approx(0.5, rel=0.15) and a1.abs().max() <= 1.0


def test_action_of_control_inverts_the_env_action_map():
    from ndclf.systems import get_definition
    from ndclf.systems.lunar_lander import action_to_control
    from ndclf.systems.task import GoalTask

    definition = get_definition("dubins")
    task = GoalTask(definition.system)
    a = torch.tensor([[-1.0], [-0.3], [0.0], [0.8]])
    u = task.control(a)
    assert torch.allclose(definition.action_of_control()(u), a, atol=1e-6)
    # Lunar Lander: its definition's hook inverts Gymnasium's action map (dead zones)
    u = torch.tensor([[0.0, 0.0], [0.75, -0.6], [1.0, 1.0]], dtype=torch.float64)
    a = get_definition("lunar_lander").action_of_control()(u)
    assert torch.allclose(action_to_control(a), u)


# ---------------------------------------------------------------------------- settings
@pytest.mark.parametrize("sets, field", [
    (["rl.algo=ppo", "rl.explore.guide=greedy"], "explore.guide"),
    (["rl.shaping=none", "rl.explore.guide=greedy"], "explore.potential"),
    (["rl.explore.guide=greedy", "rl.explore.handover_steps=50",
      "rl.explore.handover_until=500"], "explore.handover_until"),
    (["rl.explore.guide=random"], "explore.guide"),
    (["rl.explore.guide=greedy", "rl.explore.potential=bogus"], "explore.potential"),
    (["rl.explore.noise=-1"], "explore.noise"),
    (["rl.shaping=none", "rl.beta_schedule.kind=linear", "rl.beta_schedule.until=10"],
     "beta_schedule.kind"),
])
def test_bad_mechanism_settings_name_the_field(sets, field):
    with pytest.raises((ConfigError, ValueError), match=field.replace(".", r"\.")):
        load_config("configs/dubins.yaml", overrides=sets)


def test_handover_is_off_by_default_and_infinite_in_the_warm_up():
    e = ExploreSettings(guide="greedy").validate()
    assert math.isinf(e.handover(0, 100)) and e.handover(100, 100) == 0.0


# ---------------------------------------------------------------------------- the potentials table
def test_the_potentials_table_names_exactly_the_settings_kinds():
    from ndclf.potentials import kind_names
    from ndclf.rl.potentials import KINDS
    from ndclf.rl.settings import KIND_COMBINE, SHAPINGS

    assert set(SHAPINGS) == set(KINDS) == set(KIND_COMBINE) == set(kind_names())
    assert {"none", "dclf", "dclf_grid", "clvf", "dclf_certified", "reach", "reach_full"} \
        <= set(SHAPINGS)
    with pytest.raises(ValueError, match=r"^shaping must be one of 'none', 'dclf'.*; got 'nope'"):
        RLSettings(shaping="nope").validate()


def test_the_transform_and_the_gym_wrapper_follow_a_schedule():
    import gymnasium as gym

    from ndclf.rl.shaping import DCLFShaping, DCLFShapingWrapper

    W = lambda x: x[:, 0].abs()  # noqa: E731
    t = DCLFShaping(W, beta=1.0, schedule={"kind": "linear", "until": 8})
    x, xn = torch.full((4, 1), 1.0), torch.full((4, 1), 0.5)
    terms = []
    for _ in range(3):  # 4 transitions per step: s = 1, 0.5, 0 (t = 0, 4, 8)
        td = TensorDict(state=x.clone(), batch_size=[4])
        td["next"] = TensorDict(state=xn.clone(), reward=torch.zeros(4, 1),
                                terminated=torch.zeros(4, 1, dtype=torch.bool), batch_size=[4])
        terms.append(t._step(td, td["next"])["shaping"][0].item())
    assert terms == pytest.approx([0.5, 0.25, 0.0])

    class Line(gym.Env):
        observation_space = gym.spaces.Box(-10, 10, (1,))
        action_space = gym.spaces.Box(-1, 1, (1,))

        def reset(self, seed=None, options=None):
            self.x = 2.0
            return torch.tensor([self.x]).numpy(), {}

        def step(self, a):
            self.x -= 0.5
            return torch.tensor([self.x]).numpy(), 0.0, False, False, {}

    env = DCLFShapingWrapper(Line(), W, beta=1.0, schedule={"kind": "linear", "until": 2})
    env.reset()
    rewards = [env.step([0.0])[1] for _ in range(3)]
    assert rewards == pytest.approx([0.5, 0.25, 0.0])
    with pytest.raises(ValueError, match="schedule.until"):
        DCLFShaping(W, schedule={"kind": "linear", "until": 0})


def test_summary_rows_name_the_mechanisms_only_when_not_the_defaults():
    from ndclf.study.results import mechanism_keys

    defaults = RLSettings().to_dict()
    assert mechanism_keys(defaults) == {}
    rl = RLSettings(shaping="reach", combine="smoothmax", shaping_mode="potential",
                    beta_schedule=BetaScheduleSettings("linear", 100),
                    explore=ExploreSettings(guide="greedy")).validate().to_dict()
    keys = mechanism_keys(rl)
    assert keys["shaping_mode"] == "potential"
    assert keys["beta_schedule"] == {"kind": "linear", "until": 100}
    assert keys["explore"]["guide"] == "greedy" and keys["combine_temperature"] == 0.1


@pytest.mark.parametrize("shaping, combine, named", [
    ("none", None, None), ("dclf", None, "sum"), ("dclf", "max", "max"),
    ("reach", None, "max"), ("reach", "smoothmax", "smoothmax"), ("reach", "sum", "sum"),
    ("clvf", None, None), ("reach_full", None, None)])
def test_summary_rows_name_the_combination_the_run_used(shaping, combine, named):
    """A row's ``combine`` is what W was built with: the reach kind's default is the max (a row
    said "sum" for maxᵢTᵢ before), and a single full-state grid combines nothing."""
    from ndclf.study.results import _combine

    assert _combine({"shaping": shaping, "combine": combine}) == named
