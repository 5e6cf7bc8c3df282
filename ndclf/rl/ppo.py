"""Proximal policy optimization on TorchRL: GAE advantages and the clipped surrogate loss.

The policy is a :class:`~ndclf.rl.networks.TanhGaussianActor` wrapped as a TorchRL
``ProbabilisticActor`` (``TanhNormal`` over [-1, 1]^m) for the loss, the value network a
``ValueOperator``; ``torchrl.objectives.ClipPPOLoss`` and ``torchrl.objectives.value.GAE`` do the
maths. Policy and value have their own learning rates (the paper's Lunar Lander uses 2e-5 and
3e-4).

:class:`PPO` is the :class:`~ndclf.rl.agent.Agent` of ``rl.algo: ppo``. Its rollout
(:meth:`PPO.collect`) steps the env itself: per step one actor call and the draw of
:meth:`~ndclf.rl.networks.TanhGaussianActor.explore_parts`, then ``env.step_and_maybe_reset``;
the log-probabilities are computed for the whole batch at the end
(:meth:`~ndclf.rl.networks.TanhGaussianActor.explore_log_prob`). Actions and log-probabilities
are the numbers TorchRL's ``Collector`` with the ``ProbabilisticActor`` stores, bit for bit,
without a ``TanhNormal`` per step.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.modules import ProbabilisticActor, TanhNormal, ValueOperator
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from ndclf.rl.agent import frames_per_batch, rescale_reward
from ndclf.rl.networks import TanhGaussianActor, mlp
from ndclf.rl.settings import PPOSettings, RLSettings

Tensor = torch.Tensor


class PPOAgent(nn.Module):
    """Policy, value network, GAE, the clipped PPO loss and one Adam optimizer.

    Args:
        obs_dim: observation size d; action_dim: m (actions in [-1, 1]^m).
        settings: :class:`PPOSettings`.
        gamma: discount γ_RL used by GAE.

    ``policy`` is the TensorDict module to give a collector (reads ``"observation"``, writes
    ``"action"`` and its log-probability).
    """

    def __init__(self, obs_dim: int, action_dim: int, settings: PPOSettings, gamma: float):
        super().__init__()
        s = settings
        self.settings, self.gamma = s, float(gamma)
        self.actor = TanhGaussianActor(obs_dim, action_dim, s.policy_hidden)
        self.policy = ProbabilisticActor(
            TensorDictModule(self.actor, in_keys=["observation"], out_keys=["loc", "scale"]),
            in_keys=["loc", "scale"], distribution_class=TanhNormal,
            distribution_kwargs={"low": -1.0, "high": 1.0}, return_log_prob=True)
        self.value = ValueOperator(mlp(obs_dim, s.value_hidden, 1), in_keys=["observation"])
        self.advantage = GAE(gamma=self.gamma, lmbda=s.gae_lambda, value_network=self.value,
                             average_gae=False)
        self.loss = ClipPPOLoss(self.policy, self.value, clip_epsilon=s.clip_epsilon,
                                entropy_bonus=True, entropy_coeff=s.entropy_coef,
                                critic_coeff=s.critic_coef, loss_critic_type="l2",
                                normalize_advantage=s.normalize_advantage)
        self.optimizer = torch.optim.Adam(
            [{"params": list(self.actor.parameters()), "lr": s.policy_lr},
             {"params": list(self.value.parameters()), "lr": s.value_lr}])

    def update(self, batch: TensorDictBase, generator: torch.Generator | None = None
               ) -> dict[str, Tensor]:
        """PPO epochs over one on-policy batch (any batch shape, time last).

        Computes GAE in place, then ``epochs`` passes of shuffled minibatches. Returns mean
        losses over the minibatches (detached scalar tensors): ``loss_objective``,
        ``loss_critic``, ``loss_entropy``, ``entropy``, ``kl_approx``, and ``num_updates``.
        """
        s = self.settings
        with torch.no_grad():
            self.advantage(batch)
        # the minibatches hold only what the loss reads (indexing every env key cost more than
        # the loss's own tensors); the values are the same
        flat = batch.select(*self._loss_keys(), strict=False).reshape(-1)
        n = flat.shape[0]
        sums: dict[str, Tensor] = {}
        count = 0
        params = list(self.parameters())
        for _ in range(s.epochs):
            perm = torch.randperm(n, generator=generator)
            for start in range(0, n - s.minibatch_size + 1, s.minibatch_size):
                mb = flat[perm[start:start + s.minibatch_size]]
                out = self.loss(mb)
                total = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
                self.optimizer.zero_grad(set_to_none=True)
                total.backward()
                if s.max_grad_norm is not None:
                    nn.utils.clip_grad_norm_(params, s.max_grad_norm)
                self.optimizer.step()
                for key in ("loss_objective", "loss_critic", "loss_entropy", "entropy",
                            "kl_approx"):
                    if key in out.keys():
                        v = out[key].detach().mean()
                        sums[key] = sums[key] + v if key in sums else v
                count += 1
        stats = {k: v / max(count, 1) for k, v in sums.items()}
        stats["num_updates"] = torch.tensor(count)
        return stats

    def _loss_keys(self) -> list:
        """The batch entries :attr:`loss` reads once GAE has run: the actor's and critic's inputs,
        the action, its stored log-probability, advantage and value target."""
        k = self.loss.tensor_keys
        keys = {*self.policy.in_keys, *self.value.in_keys, k.action, k.sample_log_prob,
                k.advantage, k.value_target}
        return [key for key in keys if key not in ("loc", "scale")]

    @torch.no_grad()
    def act(self, obs: Tensor, deterministic: bool = False) -> Tensor:
        """Actions ``(*B, m)`` in [-1, 1] for observations ``(*B, d)``."""
        return self.actor.act(obs, deterministic)

    def training_state(self) -> dict:
        """Everything needed to resume (plain state dicts of tensors)."""
        return {"model": {"actor": self.actor.state_dict(), "value": self.value.state_dict()},
                "optimizer": self.optimizer.state_dict()}

    def load_training_state(self, state: dict) -> None:
        """Inverse of :meth:`training_state`."""
        self.actor.load_state_dict(state["model"]["actor"])
        self.value.load_state_dict(state["model"]["value"])
        self.optimizer.load_state_dict(state["optimizer"])


class PPO:
    """The :class:`~ndclf.rl.agent.Agent` of ``rl.algo: ppo``: a :class:`PPOAgent` and its lean
    rollout.

    Args:
        rl: validated RL settings (``rl.ppo``, ``rl.gamma``, ``rl.num_envs``,
            ``rl.beta_schedule``).
        obs_dim: observation size d; action_dim: m.

    Each collected batch is one PPO update (``rl.ppo.epochs`` passes of minibatches); with a β
    schedule its reward is rebuilt as env_reward + s(t)·shaping first.
    """

    algo = "ppo"
    flush_every_batch = True
    guided_policy = None

    def __init__(self, rl: RLSettings, obs_dim: int, action_dim: int):
        self.rl = rl
        self.frames_per_batch = frames_per_batch(rl)
        self.scheduled = rl.beta_schedule.kind != "constant"
        self.agent = PPOAgent(obs_dim, action_dim, rl.ppo, rl.gamma)
        self.log_prob_key = self.agent.loss.tensor_keys.sample_log_prob

    @torch.no_grad()
    def collect(self, env, frames: int, total: int):
        """Batches ``(*env.batch_size, T)`` (``T = frames_per_batch / num_envs``) of the current
        policy's transitions, from ``frames`` up to ``total``; the env is reset first. Each step
        stores ``"action"`` in the step's TensorDict, then ``env.step_and_maybe_reset``; each
        batch gets the actions' log-probabilities (the loss's ``sample_log_prob`` key) once
        stacked: the data TorchRL's ``Collector`` gathers with the ``ProbabilisticActor`` (bit
        for bit; tests check it), less the distribution's ``"loc"`` / ``"scale"``, which the
        loss recomputes."""
        steps = self.frames_per_batch // self.rl.num_envs
        actor = self.agent.actor
        td = env.reset()
        dim = len(env.batch_size)
        while frames < total:
            out, parts = [], []
            layers = actor.plain_layers()  # the weights of this batch, read once
            for _ in range(steps):
                action, pieces = actor.explore_parts(td.get("observation"), layers)
                td.set("action", action)
                step, td = env.step_and_maybe_reset(td)
                out.append(step)
                parts.append(pieces)
            frames += self.frames_per_batch
            batch = torch.stack(out, dim)
            # the log-probabilities of the whole batch at once: explore's values bit for bit
            # (explore_log_prob is exactly rounded arithmetic on the per-step pieces)
            batch.set(self.log_prob_key, actor.explore_log_prob(
                *(torch.stack(p, dim) for p in zip(*parts))))
            yield batch

    def update(self, batch: TensorDictBase, frames: int) -> tuple[list, int]:
        """One PPO update on a collected batch (``frames``: the count after it)."""
        if self.scheduled:
            batch = rescale_reward(batch, self.rl.beta_schedule.factor(frames))
        out = self.agent.update(batch)
        return [out], int(out.pop("num_updates"))

    def policy(self, obs: Tensor, deterministic: bool = True) -> Tensor:
        """Actions for observations: tanh(μ) (deterministic) or a sample."""
        return self.agent.act(obs, deterministic)

    def state_dict(self) -> dict:
        """``{"agent": PPOAgent.training_state(), "replay_buffer": None}``."""
        return {"agent": self.agent.training_state(), "replay_buffer": None}

    def load_state_dict(self, checkpoint: dict) -> None:
        """Restore the networks and optimizer from a loaded checkpoint."""
        self.agent.load_training_state(checkpoint["agent"])
