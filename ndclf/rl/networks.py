"""Policy and value networks shared by SAC and PPO.

* :func:`mlp` — a ReLU multilayer perceptron.
* :class:`TanhGaussianActor` — obs ``(B, d)`` → tanh-squashed Gaussian over actions in
  ``[-1, 1]^m`` (the envs' action box); reparameterized sampling with the exact log-density.
* :class:`CriticEnsemble` — K Q-networks evaluated in one batched matmul per layer,
  ``(obs (B, d), action (B, m))`` → ``(K, B)``.
"""

from __future__ import annotations

import math
from typing import Optional, Sequence

import torch
from torch import nn

Tensor = torch.Tensor

LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0
_HALF_LOG_2PI = 0.5 * math.log(2 * math.pi)
_LOG2 = math.log(2.0)
_LOG_SQRT_2PI = math.log(math.sqrt(2 * math.pi))  # as torch.distributions.Normal writes it
_TANH_LIMIT = 1.0 - torch.finfo(torch.float32).resolution  # TorchRL's safe tanh bound


def mlp(in_dim: int, hidden: Sequence[int], out_dim: int) -> nn.Sequential:
    """Linear/ReLU stack ``in_dim → hidden[0] → … → out_dim`` (no output activation)."""
    layers, d = [], in_dim
    for h in hidden:
        layers += [nn.Linear(d, h), nn.ReLU()]
        d = h
    layers.append(nn.Linear(d, out_dim))
    return nn.Sequential(*layers)


def tanh_log_abs_det(u: Tensor) -> Tensor:
    """log |d tanh(u)/du| = 2·(log 2 − u − softplus(−2u)), elementwise, stable for large |u|."""
    return 2.0 * (_LOG2 - u - nn.functional.softplus(-2.0 * u))


class TanhGaussianActor(nn.Module):
    """π(a|s): a = tanh(μ(s) + σ(s)·ε), ε ~ N(0, I); actions in [-1, 1]^m.

    ``forward(obs)`` returns ``(loc, scale)`` of the pre-tanh Gaussian, each ``(B, m)``;
    log σ is clamped to [−20, 2].
    """

    def __init__(self, obs_dim: int, action_dim: int, hidden: Sequence[int]):
        super().__init__()
        self.obs_dim, self.action_dim = int(obs_dim), int(action_dim)
        self.net = mlp(obs_dim, hidden, 2 * action_dim)

    def forward(self, obs: Tensor) -> tuple[Tensor, Tensor]:
        out = self.net(obs)
        loc, log_std = out.chunk(2, dim=-1)
        return loc, log_std.clamp(LOG_STD_MIN, LOG_STD_MAX).exp()

    def forward_plain(self, obs: Tensor, layers: Optional[list] = None) -> tuple[Tensor, Tensor]:
        """:meth:`forward` without the module calls: the same ``F.linear`` / ``F.relu`` ops on
        the same weights (so the same numbers bit for bit), for the one-observation-per-step
        rollout, where ``nn.Module`` dispatch costs more than the matmuls. ``layers``: what
        :meth:`plain_layers` returned (None: read from the network now)."""
        h = obs
        for weight, bias, relu in (self.plain_layers() if layers is None else layers):
            h = nn.functional.linear(h, weight, bias)
            if relu:
                h = nn.functional.relu(h)
        loc, log_std = h.chunk(2, dim=-1)
        return loc, log_std.clamp(LOG_STD_MIN, LOG_STD_MAX).exp()

    def plain_layers(self) -> list[tuple[Tensor, Tensor, bool]]:
        """``[(weight, bias, relu after it)]`` of the network's linear layers, in order: the
        parameters themselves (an optimizer step updates them in place), read once for a
        rollout batch instead of through ``nn.Module`` attributes at every step."""
        layers = list(self.net)
        last = len(layers) - 1
        out = []
        for i, layer in enumerate(layers):
            if isinstance(layer, nn.Linear):
                out.append([layer.weight, layer.bias, False])
            elif i < last and out:  # an activation between two linear layers: a ReLU
                out[-1][2] = True
        return [tuple(x) for x in out]

    @staticmethod
    def sample_from(loc: Tensor, scale: Tensor, noise: Optional[Tensor] = None
                    ) -> tuple[Tensor, Tensor]:
        """Reparameterized draw ``(action (B, m), log π(action) (B,))`` from given parameters."""
        eps = torch.randn_like(loc) if noise is None else noise
        u = loc + scale * eps
        log_prob = (-0.5 * eps.square() - scale.log() - _HALF_LOG_2PI - tanh_log_abs_det(u)).sum(-1)
        return torch.tanh(u), log_prob

    def sample(self, obs: Tensor) -> tuple[Tensor, Tensor]:
        """Reparameterized draw ``(action, log_prob)`` for observations ``(B, d)``."""
        loc, scale = self(obs)
        return self.sample_from(loc, scale)

    def explore(self, obs: Tensor) -> tuple[Tensor, Tensor]:
        """A draw ``(action (*B, m), log π(action) (*B,))`` for observations ``(*B, d)``, equal
        bit for bit to TorchRL's ``TanhNormal(loc, scale, low=-1, high=1)``
        ``.rsample_and_log_prob()`` under the same random state (the same noise draw
        ``empty(loc.shape).normal_()``, the same float32 operations in the same order; the
        action clamped to ±(1 − float32 resolution) like its safe tanh), without building the
        distribution: what PPO's rollout stores and its loss later scores."""
        action, parts = self.explore_parts(obs)
        return action, self.explore_log_prob(*parts)

    def explore_parts(self, obs: Tensor, layers: Optional[list] = None
                      ) -> tuple[Tensor, tuple[Tensor, ...]]:
        """The draw of :meth:`explore` and the pieces of its log-density: ``(action, (u, loc,
        scale, log scale, softplus(−2u)))``, u the pre-tanh sample. The pieces hold every
        transcendental op of the log-density (whose vectorized kernels may round otherwise on
        a longer tensor), so that :meth:`explore_log_prob` of them stacked over a rollout gives
        the per-step values bit for bit. ``layers``: :meth:`plain_layers`, read once."""
        loc, scale = self.forward_plain(obs, layers)
        eps = torch.empty(loc.shape, dtype=loc.dtype, device=loc.device).normal_()
        u = loc + eps * scale
        action = u.tanh().clamp(-_TANH_LIMIT, _TANH_LIMIT)
        return action, (u, loc, scale, scale.log(), nn.functional.softplus(-2.0 * u))

    @staticmethod
    def explore_log_prob(u: Tensor, loc: Tensor, scale: Tensor, log_scale: Tensor,
                         softplus_term: Tensor) -> Tensor:
        """log π(action) ``(*B,)`` from the pieces of :meth:`explore_parts` (any batch shape
        ``(*B, m)``): the Gaussian density of u less the tanh correction, the float32 ops of
        TorchRL's ``TanhNormal`` in its order; only exactly rounded arithmetic (sub, square,
        div, sums of m terms), so the same numbers on one step or a whole batch."""
        normal = -((u - loc) ** 2) / (2 * scale ** 2) - log_scale - _LOG_SQRT_2PI
        return normal.sum(-1) - (2.0 * (_LOG2 - u - softplus_term)).sum(-1)

    def act(self, obs: Tensor, deterministic: bool = False) -> Tensor:
        """An action ``(*B, m)``: tanh(μ) if deterministic, else a sample."""
        loc, scale = self(obs)
        if deterministic:
            return torch.tanh(loc)
        return torch.tanh(loc + scale * torch.randn_like(loc))


class CriticEnsemble(nn.Module):
    """K independent Q-networks Q_k(s, a), stored as stacked weights ``(K, in, out)``.

    Each member is initialized like ``nn.Linear`` layers of :func:`mlp`. ``forward(obs, action,
    params=None)`` → ``(K, B)``; ``params`` (a list like :meth:`layer_params`) evaluates other
    weights (target copies, detached weights) with the same code.
    """

    def __init__(self, obs_dim: int, action_dim: int, hidden: Sequence[int], num: int = 2):
        super().__init__()
        self.num = int(num)
        members = [mlp(obs_dim + action_dim, hidden, 1) for _ in range(self.num)]
        linears = [[m for m in net if isinstance(m, nn.Linear)] for net in members]
        self.weights = nn.ParameterList(
            nn.Parameter(torch.stack([ls[i].weight.detach().t() for ls in linears]))
            for i in range(len(linears[0])))
        self.biases = nn.ParameterList(
            nn.Parameter(torch.stack([ls[i].bias.detach()[None] for ls in linears]))
            for i in range(len(linears[0])))

    def layer_params(self) -> list[tuple[Tensor, Tensor]]:
        """``[(weight (K, in, out), bias (K, 1, out)), …]`` per layer."""
        return list(zip(self.weights, self.biases))

    def forward(self, obs: Tensor, action: Tensor,
                params: Optional[list[tuple[Tensor, Tensor]]] = None) -> Tensor:
        params = self.layer_params() if params is None else params
        h = torch.cat([obs, action], dim=-1)
        h = h.unsqueeze(0).expand(self.num, *h.shape)
        last = len(params) - 1
        for i, (w, b) in enumerate(params):
            h = torch.baddbmm(b, h, w)
            if i < last:
                h = torch.relu(h)
        return h.squeeze(-1)

    def member(self, k: int) -> nn.Sequential:
        """Critic ``k`` as a plain ``nn.Sequential`` taking ``cat([obs, action])`` (a copy)."""
        layers = []
        for i, (w, b) in enumerate(self.layer_params()):
            lin = nn.Linear(w.shape[1], w.shape[2])
            with torch.no_grad():
                lin.weight.copy_(w[k].t())
                lin.bias.copy_(b[k, 0])
            layers.append(lin)
            if i < len(self.weights) - 1:
                layers.append(nn.ReLU())
        return nn.Sequential(*layers)
