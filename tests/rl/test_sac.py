"""The fused SAC loss against torchrl.objectives.SACLoss on the same batch and random draws."""

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.modules import ProbabilisticActor, TanhNormal, ValueOperator
from torchrl.objectives import SACLoss, ValueEstimators

from ndclf.rl.networks import CriticEnsemble, TanhGaussianActor
from ndclf.rl.sac import SACAgent
from ndclf.rl.settings import SACSettings


class _Q(nn.Module):
    def __init__(self, seq):
        super().__init__()
        self.seq = seq

    def forward(self, obs, action):
        return self.seq(torch.cat([obs, action], -1))


def _batch(n=64, d=3, m=2, seed=1):
    g = torch.Generator().manual_seed(seed)
    return dict(observation=torch.randn(n, d, generator=g),
                action=torch.rand(n, m, generator=g) * 2 - 1,
                reward=torch.randn(n, generator=g),
                next_observation=torch.randn(n, d, generator=g),
                terminated=torch.rand(n, generator=g) < 0.2)


def _torchrl_loss(agent, gamma):
    """TorchRL's SACLoss on the agent's actor (shared), critics and *target* critics (copied)."""
    actor = ProbabilisticActor(
        TensorDictModule(agent.actor, in_keys=["observation"], out_keys=["loc", "scale"]),
        in_keys=["loc", "scale"], distribution_class=TanhNormal,
        distribution_kwargs={"low": -1.0, "high": 1.0}, return_log_prob=False)
    q = ValueOperator(_Q(agent.critics.member(0)), in_keys=["observation", "action"])
    loss = SACLoss(actor, q, num_qvalue_nets=agent.critics.num, loss_function="l2",
                   alpha_init=float(agent.alpha), target_entropy=agent.target_entropy)
    loss.make_value_estimator(ValueEstimators.TD0, gamma=gamma)
    for params, critics in ((loss.qvalue_network_params, agent.critics),
                            (loss.target_qvalue_network_params, agent.target_critics)):
        for k in range(critics.num):
            member = critics.member(k)
            for name, p in params.flatten_keys(".").items():
                idx = int(name.split(".")[-2])
                src = getattr(member[idx], name.split(".")[-1])
                p.data[k].copy_(src.detach())
    return loss


def _td(b):
    n = b["observation"].shape[0]
    td = TensorDict(observation=b["observation"], action=b["action"], batch_size=[n])
    td["next"] = TensorDict(observation=b["next_observation"], reward=b["reward"][:, None],
                            terminated=b["terminated"][:, None], done=b["terminated"][:, None],
                            batch_size=[n])
    return td


def _moved_agent(gamma, **kw):
    """An agent whose target critics differ from its critics (as after some updates)."""
    torch.manual_seed(0)
    agent = SACAgent(3, 2, SACSettings(hidden=[32, 32], alpha_init=0.3, **kw), gamma)
    g = torch.Generator().manual_seed(7)
    with torch.no_grad():
        for p in agent.target_critics.parameters():
            p.add_(0.3 * torch.randn(p.shape, generator=g))
    return agent


def test_fused_loss_equals_torchrl_sacloss_after_targets_moved():
    gamma = 0.9
    agent = _moved_agent(gamma)
    b = _batch()
    loss = _torchrl_loss(agent, gamma)
    torch.manual_seed(123)
    ref = loss(_td(b))
    torch.manual_seed(123)
    ours = agent.losses(b)
    for key in ("loss_qvalue", "loss_actor", "loss_alpha", "alpha", "entropy"):
        torch.testing.assert_close(ours[key], ref[key], rtol=1e-4, atol=1e-5)
    # the targets matter: bootstrapping from the online critics gives a different critic loss
    online = SACAgent(3, 2, SACSettings(hidden=[32, 32], alpha_init=0.3), gamma)
    online.load_state_dict(agent.state_dict())
    online.target_critics.load_state_dict(agent.critics.state_dict())
    torch.manual_seed(123)
    assert not torch.allclose(online.losses(b)["loss_qvalue"], ref["loss_qvalue"], rtol=1e-2)


def test_update_gradients_equal_torchrl_losses_backpropagated_separately():
    """The gradients one fused ``update()`` applies, parameter by parameter, against TorchRL's
    three losses each backpropagated on its own (actor <- loss_actor, critics <- loss_qvalue,
    log α <- loss_alpha)."""
    gamma = 0.9
    agent = _moved_agent(gamma)
    b = _batch()
    loss = _torchrl_loss(agent, gamma)
    torch.manual_seed(123)
    ref = loss(_td(b))
    actor_params = list(agent.actor.parameters())
    g_actor = torch.autograd.grad(ref["loss_actor"], actor_params, retain_graph=True)
    q_params = dict(loss.qvalue_network_params.flatten_keys(".").items())
    g_q = dict(zip(q_params, torch.autograd.grad(ref["loss_qvalue"], list(q_params.values()),
                                                 retain_graph=True)))
    (g_alpha,) = torch.autograd.grad(ref["loss_alpha"], [loss.log_alpha])
    torch.manual_seed(123)
    agent.update(b)
    for p, g in zip(actor_params, g_actor):
        torch.testing.assert_close(p.grad, g, rtol=1e-4, atol=1e-6)
    checked = 0
    for name, g in g_q.items():
        layer, kind = int(name.split(".")[-2]) // 2, name.split(".")[-1]
        if kind == "weight":  # ours (K, in, out), TorchRL's (K, out, in)
            torch.testing.assert_close(agent.critics.weights[layer].grad, g.transpose(1, 2),
                                       rtol=1e-4, atol=1e-6)
        else:  # ours (K, 1, out)
            torch.testing.assert_close(agent.critics.biases[layer].grad[:, 0], g,
                                       rtol=1e-4, atol=1e-6)
        checked += 1
    assert checked == 2 * 3  # three layers, weight and bias
    torch.testing.assert_close(agent.log_alpha.grad, g_alpha.reshape(()), rtol=1e-4, atol=1e-6)
    assert float(g_alpha.abs()) > 0 and all(float(g.abs().sum()) > 0 for g in g_actor)


def test_fused_loss_equals_torchrl_sacloss():
    torch.manual_seed(0)
    gamma = 0.9
    agent = SACAgent(3, 2, SACSettings(hidden=[32, 32], alpha_init=0.3), gamma)
    b = _batch()
    loss = _torchrl_loss(agent, gamma)
    td = TensorDict(observation=b["observation"], action=b["action"], batch_size=[64])
    td["next"] = TensorDict(observation=b["next_observation"], reward=b["reward"][:, None],
                            terminated=b["terminated"][:, None], done=b["terminated"][:, None],
                            batch_size=[64])
    torch.manual_seed(123)
    ref = loss(td)
    torch.manual_seed(123)
    ours = agent.losses(b)
    for key in ("loss_qvalue", "loss_actor", "loss_alpha", "alpha", "entropy"):
        torch.testing.assert_close(ours[key], ref[key], rtol=1e-4, atol=1e-5)
    # same actor gradient
    g_ref = torch.autograd.grad(ref["loss_actor"], list(agent.actor.parameters()))
    g_ours = torch.autograd.grad(ours["loss_actor"], list(agent.actor.parameters()))
    for a, b_ in zip(g_ours, g_ref):
        torch.testing.assert_close(a, b_, rtol=1e-4, atol=1e-5)


def test_actor_loss_does_not_move_critics_and_targets_lerp():
    torch.manual_seed(0)
    agent = SACAgent(3, 2, SACSettings(hidden=[16], tau=0.25), 0.99)
    b = _batch()
    out = agent.losses(b)
    grads = torch.autograd.grad(out["loss_actor"], list(agent.critics.parameters()),
                                allow_unused=True)
    assert all(g is None for g in grads)
    before_t = [p.clone() for p in agent.target_critics.parameters()]
    agent.update(b)
    for t0, t1, p in zip(before_t, agent.target_critics.parameters(), agent.critics.parameters()):
        torch.testing.assert_close(t1, 0.75 * t0 + 0.25 * p.detach())


def test_log_prob_matches_torch_distributions():
    torch.manual_seed(0)
    loc, scale = torch.randn(50, 2), torch.rand(50, 2) + 0.2
    eps = torch.randn(50, 2)
    a, logp = TanhGaussianActor.sample_from(loc, scale, eps)
    ref = torch.distributions.TransformedDistribution(
        torch.distributions.Independent(torch.distributions.Normal(loc, scale), 1),
        [torch.distributions.TanhTransform()])
    torch.testing.assert_close(logp, ref.log_prob(a), rtol=1e-4, atol=1e-4)


def test_critic_ensemble_members_are_independent_mlps():
    torch.manual_seed(0)
    c = CriticEnsemble(3, 1, [8, 8], num=3)
    obs, act = torch.randn(5, 3), torch.randn(5, 1)
    q = c(obs, act)
    assert q.shape == (3, 5)
    for k in range(3):
        torch.testing.assert_close(q[k], c.member(k)(torch.cat([obs, act], -1)).squeeze(-1))
    assert not torch.allclose(q[0], q[1])


def test_fixed_alpha_is_not_learned():
    agent = SACAgent(3, 2, SACSettings(hidden=[8], alpha=0.05), 0.99)
    before = float(agent.alpha)
    agent.update(_batch())
    assert float(agent.alpha) == pytest.approx(before) == pytest.approx(0.05)


def test_tensordict_batches_equal_dict_batches():
    agent = _moved_agent(0.9)
    b = _batch()
    torch.manual_seed(5)
    a = agent.losses(b)
    torch.manual_seed(5)
    t = agent.losses(_td(b))
    for key in a:
        torch.testing.assert_close(a[key], t[key])
    out = agent.update(_td(b))
    assert isinstance(out, TensorDict) and out["loss_qvalue"].shape == ()
