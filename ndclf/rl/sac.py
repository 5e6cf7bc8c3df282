"""Soft actor-critic: a fused loss module equivalent to TorchRL's ``SACLoss`` (v2, no value net).

One update on a batch of transitions (s, a, r, s', terminated):

* target  y = r + γ·(1 − terminated)·min_k [Q'_k(s', a') − α·log π(a'|s')],  a' ~ π(·|s');
* critic  L_Q = mean_B Σ_k (Q_k(s, a) − y)²         (TorchRL ``loss_function="l2"``);
* actor   L_π = mean_B [α·log π(ã|s) − min_k Q_k(s, ã)],  ã ~ π(·|s), critics' weights detached;
* alpha   L_α = mean_B [−log α·(log π(ã|s) + H̄)]      (skipped when α is fixed);
* targets θ' ← θ' + τ·(θ − θ').

Why fused: the K critics run as one batched matmul per layer, the next-state actor pass runs
without autograd, the three losses share one backward and one fused Adam step, and the target update
is one ``_foreach_lerp_``. The random draws are taken in the order TorchRL's SACLoss takes them
(next state first), so with the same seed both give the same numbers (tests check this).

:class:`SAC` is the :class:`~ndclf.rl.agent.Agent` of ``rl.algo: sac``: a :class:`SACAgent`, its
uniform replay buffer and TorchRL's ``Collector`` (uniform random actions, or the guide of
``rl.explore``, during the warm-up).
"""

from __future__ import annotations

import copy
import math

import torch
from tensordict import TensorDict, TensorDictBase
from torch import nn

from ndclf.rl.agent import frames_per_batch, rescale_reward
from ndclf.rl.networks import CriticEnsemble, TanhGaussianActor
from ndclf.rl.settings import RLSettings, SACSettings

Tensor = torch.Tensor


def _adam(groups: list[dict]) -> torch.optim.Adam:
    """Adam with the fastest implementation available (fused on CPU in torch >= 2.4)."""
    try:
        return torch.optim.Adam(groups, fused=True)
    except (RuntimeError, TypeError):
        return torch.optim.Adam(groups, foreach=True)


def _flat_batch(batch) -> dict:
    """A TorchRL transition TensorDict (or a flat dict, returned as is) as the flat dict."""
    if isinstance(batch, TensorDictBase):
        return {"observation": batch.get("observation"), "action": batch.get("action"),
                "reward": batch.get(("next", "reward")),
                "next_observation": batch.get(("next", "observation")),
                "terminated": batch.get(("next", "terminated"))}
    return batch


class SACAgent(nn.Module):
    """Actor, K critics, their target copies, the entropy coefficient and one optimizer.

    Args:
        obs_dim: observation size d.
        action_dim: action size m (actions in [-1, 1]^m).
        settings: :class:`SACSettings` (networks, learning rates, τ, α).
        gamma: discount γ_RL.

    Batches are TensorDicts in TorchRL's layout (``observation``, ``action``, ``("next",
    "reward")``, ``("next", "observation")``, ``("next", "terminated")``, batch ``(B,)``, as a
    replay buffer samples them) or plain dicts of tensors: ``observation (B, d)``, ``action (B,
    m)``, ``reward (B,)``, ``next_observation (B, d)``, ``terminated (B,)`` (bool or 0/1).
    """

    def __init__(self, obs_dim: int, action_dim: int, settings: SACSettings, gamma: float):
        super().__init__()
        s = settings
        self.settings, self.gamma = s, float(gamma)
        self.actor = TanhGaussianActor(obs_dim, action_dim, s.hidden)
        self.critics = CriticEnsemble(obs_dim, action_dim, s.hidden, s.num_critics)
        self.target_critics = copy.deepcopy(self.critics).requires_grad_(False)
        self.learn_alpha = s.alpha is None
        alpha0 = s.alpha_init if self.learn_alpha else s.alpha
        self.log_alpha = nn.Parameter(torch.tensor(math.log(max(alpha0, 1e-30))),
                                      requires_grad=self.learn_alpha)
        self.target_entropy = float(-action_dim if s.target_entropy is None else s.target_entropy)
        groups = [{"params": list(self.actor.parameters()), "lr": s.actor_lr},
                  {"params": list(self.critics.parameters()), "lr": s.critic_lr}]
        if self.learn_alpha:
            groups.append({"params": [self.log_alpha], "lr": s.alpha_lr})
        self.optimizer = _adam(groups)
        self._online = list(self.critics.parameters())
        self._target = list(self.target_critics.parameters())

    @property
    def alpha(self) -> Tensor:
        """Current entropy coefficient α (a detached scalar tensor)."""
        return self.log_alpha.detach().exp()

    def losses(self, batch: dict[str, Tensor]) -> dict[str, Tensor]:
        """The three SAC losses on a batch (see module docstring), plus ``entropy`` = −mean log π.

        Returns a dict of scalar tensors ``loss_qvalue``, ``loss_actor``, ``loss_alpha``,
        ``entropy``, ``alpha``; the losses carry gradients.
        """
        batch = _flat_batch(batch)
        obs, nxt = batch["observation"], batch["next_observation"]
        n = obs.shape[0]
        alpha = self.alpha
        # one draw for both samples, next state first (TorchRL's order); the next-state actor
        # pass runs without autograd so the actor's backward covers only the B rows that matter
        eps = torch.randn(2 * n, self.actor.action_dim, dtype=obs.dtype)
        with torch.no_grad():
            a_next, logp_next = TanhGaussianActor.sample_from(*self.actor(nxt), eps[:n])
            q_next = self.target_critics(nxt, a_next)
            v_next = (q_next - alpha * logp_next).min(0).values
            not_term = 1.0 - batch["terminated"].reshape(n).to(v_next.dtype)
            target = batch["reward"].reshape(n) + self.gamma * not_term * v_next
        a_pi, logp = TanhGaussianActor.sample_from(*self.actor(obs), eps[n:])
        q = self.critics(obs, batch["action"])
        loss_q = (q - target).square().sum(0).mean()
        detached = [(w.detach(), b.detach()) for w, b in self.critics.layer_params()]
        q_pi = self.critics(obs, a_pi, detached).min(0).values
        loss_actor = (alpha * logp - q_pi).mean()
        if self.learn_alpha:
            loss_alpha = (-self.log_alpha * (logp.detach() + self.target_entropy)).mean()
        else:
            loss_alpha = torch.zeros((), dtype=logp.dtype)
        return {"loss_qvalue": loss_q, "loss_actor": loss_actor, "loss_alpha": loss_alpha,
                "entropy": -logp.detach().mean(), "alpha": alpha}

    def update(self, batch) -> TensorDict:
        """One gradient step on all three losses and a soft target update on a batch (TensorDict
        or dict, see the class docstring); returns the losses of :meth:`losses` as a TensorDict
        of detached scalar tensors (no host sync)."""
        out = self.losses(batch)
        total = out["loss_qvalue"] + out["loss_actor"] + out["loss_alpha"]
        self.optimizer.zero_grad(set_to_none=True)
        total.backward()
        self.optimizer.step()
        with torch.no_grad():
            torch._foreach_lerp_(self._target, self._online, self.settings.tau)
        return TensorDict({k: v.detach() for k, v in out.items()}, batch_size=[])

    @torch.no_grad()
    def act(self, obs: Tensor, deterministic: bool = False) -> Tensor:
        """Actions ``(*B, m)`` in [-1, 1] for observations ``(*B, d)``."""
        return self.actor.act(obs, deterministic)

    def training_state(self) -> dict:
        """Everything needed to resume (plain state dicts of tensors)."""
        return {"model": self.state_dict(), "optimizer": self.optimizer.state_dict()}

    def load_training_state(self, state: dict) -> None:
        """Inverse of :meth:`training_state`."""
        self.load_state_dict(state["model"])
        self.optimizer.load_state_dict(state["optimizer"])


#: the entries of a transition the SAC replay buffer stores (TorchRL layout)
REPLAY_KEYS = ("observation", "action", ("next", "observation"), ("next", "reward"),
               ("next", "terminated"))
#: stored besides with a β schedule: the reward is rebuilt as env_reward + s(t)·shaping
SCHEDULE_KEYS = (("next", "env_reward"), ("next", "shaping"))


class _ExplorePolicy(nn.Module):
    """observation → stochastic action of an agent (for the collector)."""

    def __init__(self, agent):
        super().__init__()
        self.agent = agent

    def forward(self, obs: Tensor) -> Tensor:
        return self.agent.act(obs, deterministic=False)


class SAC:
    """The :class:`~ndclf.rl.agent.Agent` of ``rl.algo: sac``.

    Every collected transition goes into a uniform replay buffer (``LazyTensorStorage`` of
    ``rl.sac.buffer_size``, :data:`REPLAY_KEYS`; with a β schedule also :data:`SCHEDULE_KEYS`);
    once ``rl.sac.init_random_frames`` frames are in, each batch is followed by
    ``updates_per_batch`` gradient steps on sampled minibatches (default: one per collected
    frame).

    Args:
        rl: validated RL settings; obs_dim: observation size d; action_dim: m.
        guide: ``(controller, action_fn, has_step_counter)`` for ``rl.explore`` (see
            :mod:`ndclf.rl.guide`; ``has_step_counter``: the env writes ``"episode_step"``), or
            None.
    """

    algo = "sac"
    flush_every_batch = False

    def __init__(self, rl: RLSettings, obs_dim: int, action_dim: int, guide=None):
        from torchrl.data import LazyTensorStorage, RandomSampler, ReplayBuffer

        self.rl = rl
        self.frames_per_batch = frames_per_batch(rl)
        self.scheduled = rl.beta_schedule.kind != "constant"
        self.guide = guide
        self.replay_keys = REPLAY_KEYS + (SCHEDULE_KEYS if self.scheduled else ())
        self.guided_policy = None  # the GuidedPolicy of collector_policy(), with a guide
        self.agent = SACAgent(obs_dim, action_dim, rl.sac, rl.gamma)
        self.buffer = ReplayBuffer(storage=LazyTensorStorage(rl.sac.buffer_size),
                                   sampler=RandomSampler(), batch_size=rl.sac.batch_size)
        self.updates_per_batch = (self.frames_per_batch if rl.sac.updates_per_batch is None
                                  else rl.sac.updates_per_batch)

    def collector_policy(self):
        """The exploring policy as a TensorDict module (observation → action; with a guide, the
        :class:`~ndclf.rl.guide.GuidedPolicy`, kept as :attr:`guided_policy`)."""
        from tensordict.nn import TensorDictModule
        if self.guide is not None:
            from ndclf.rl.guide import GUIDE_IN_KEYS, GuidedPolicy
            controller, action_fn, step_key = self.guide
            self.guided_policy = GuidedPolicy(self.agent, controller, action_fn, self.rl.explore,
                                              self.rl.sac.init_random_frames, self.rl.seed)
            keys = list(GUIDE_IN_KEYS) if step_key else list(GUIDE_IN_KEYS[:2])
            return TensorDictModule(self.guided_policy, in_keys=keys, out_keys=["action"])
        return TensorDictModule(_ExplorePolicy(self.agent), in_keys=["observation"],
                                out_keys=["action"])

    def set_frames(self, frames: int) -> None:
        """Tell the guided policy (if any) how many frames have been collected."""
        if self.guided_policy is not None:
            self.guided_policy.frames = frames

    def random_frames_left(self, frames: int) -> int:
        """Uniform random-action frames still to collect at ``frames`` (0 with a guide, which
        acts during the warm-up instead)."""
        if self.guide is not None:
            return 0
        return max(0, self.rl.sac.init_random_frames - frames)

    def collect(self, env, frames: int, total: int):
        """TorchRL's ``Collector`` batches from ``frames`` up to ``total`` (uniform random
        actions until ``rl.sac.init_random_frames`` frames are in, unless a guide acts)."""
        from torchrl.collectors import Collector
        init_random = self.random_frames_left(frames)
        collector = Collector(env, self.collector_policy(), frames_per_batch=self.frames_per_batch,
                              total_frames=total - frames, init_random_frames=init_random or None,
                              device=self.rl.device, trust_policy=True,
                              auto_register_policy_transforms=False)
        self.set_frames(frames)
        try:
            yield from collector
        finally:
            collector.shutdown()

    def update(self, batch: TensorDictBase, frames: int) -> tuple[list, int]:
        """Store the batch; after the warm-up, ``updates_per_batch`` gradient steps on
        minibatches sampled from the buffer (their reward rebuilt with s(t) under a β
        schedule). ``frames``: the count after the batch."""
        self.set_frames(frames)
        self.buffer.extend(batch.reshape(-1).select(*self.replay_keys))
        if frames < self.rl.sac.init_random_frames:
            return [], 0
        if self.scheduled:
            factor = self.rl.beta_schedule.factor(frames)
            outs = [self.agent.update(rescale_reward(self.buffer.sample(), factor))
                    for _ in range(self.updates_per_batch)]
        else:
            outs = [self.agent.update(self.buffer.sample())  # REPLAY_KEYS, TorchRL layout
                    for _ in range(self.updates_per_batch)]
        return outs, self.updates_per_batch

    def policy(self, obs: Tensor, deterministic: bool = True) -> Tensor:
        """Actions for observations: tanh(μ) (deterministic) or a sample."""
        return self.agent.act(obs, deterministic)

    def state_dict(self) -> dict:
        """``{"agent": SACAgent.training_state(), "replay_buffer": TorchRL state or None}``."""
        from ndclf.rl.checkpoint import replay_buffer_state
        return {"agent": self.agent.training_state(),
                "replay_buffer": replay_buffer_state(self.buffer)}

    def load_state_dict(self, checkpoint: dict) -> None:
        """Restore the networks, optimizer and replay buffer from a loaded checkpoint."""
        from ndclf.rl.checkpoint import restore_replay_buffer
        self.agent.load_training_state(checkpoint["agent"])
        restore_replay_buffer(self.buffer, checkpoint)
