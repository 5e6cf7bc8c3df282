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
"""

from __future__ import annotations

import copy
import math

import torch
from tensordict import TensorDict, TensorDictBase
from torch import nn

from ndclf.rl.networks import CriticEnsemble, TanhGaussianActor
from ndclf.rl.settings import SACSettings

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
