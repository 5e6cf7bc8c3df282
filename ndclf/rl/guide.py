"""Controller-guided exploration: a controller of W fills SAC's replay buffer at the start.

:class:`GuidedPolicy` is the collector's policy when ``rl.explore.guide`` is set
(:class:`~ndclf.rl.settings.ExploreSettings`). At each step it chooses, per env, between

* the guide: the greedy or CLF-QP controller of a potential W on the env's model state
  (``"state"``, physical units), mapped onto the env's action box, plus Gaussian noise of std
  ``noise`` (action units), clipped to [−1, 1];
* the learner's stochastic policy on the observation.

The guide acts on every step while fewer than ``warmup`` frames have been collected (this
replaces SAC's uniform random warm-up), then on the first h(t) steps of each episode (the env's
``"episode_step"`` counter), h decaying linearly to 0 (:meth:`ExploreSettings.handover`). The
training loop tells the policy the frame count before each batch (:attr:`GuidedPolicy.frames`).

The noise draws come from the policy's own ``torch.Generator`` (seeded from the run seed), so a
guided run is reproducible and the learner's random stream is not shifted by the guide.
"""

from __future__ import annotations

import math
from typing import Callable

import torch
from torch import nn

Tensor = torch.Tensor
#: keys the guided policy reads from the collector's tensordict
GUIDE_IN_KEYS = ("observation", "state", "episode_step")


def make_guide(W, system, kind: str, gamma: float, task=None,
               samples=None) -> Callable[[Tensor], Tensor]:
    """States ``(B, n)`` → controls ``(B, m)`` of the ``"greedy"``, ``"qp"`` or ``"lookahead"``
    controller of W (the QP asks for Ẇ ≤ −γW, reference control the system's equilibrium
    control; the lookahead steps the ``task``'s own map over the control ``samples``)."""
    from ndclf.control import clf_qp_control, equilibrium_control, greedy_control

    if kind == "greedy":
        return lambda x: greedy_control(W, system, x)
    if kind == "qp":
        u_ref = equilibrium_control(system)
        return lambda x: clf_qp_control(W, system, x, gamma=gamma, u_ref=u_ref)
    if kind == "lookahead":
        from ndclf.control.lookahead import task_lookahead
        if task is None or samples is None:
            raise ValueError(f"explore.guide='lookahead' needs the system's own task (step map) "
                             f"and control samples; {system.name!r} has none")
        return task_lookahead(W, task, samples)
    raise ValueError(f"explore.guide must be one of 'greedy', 'qp', 'lookahead'; got {kind!r}")


class GuidedPolicy(nn.Module):
    """Collector policy: guide or learner per env and step (module docstring).

    Args:
        agent: the learner, with ``act(obs, deterministic=False)``.
        controller: states ``(B, n)`` float64 → controls ``(B, m)``.
        action_fn: controls → env actions (the system definition's
            :meth:`~ndclf.systems.definition.SystemDefinition.action_of_control`).
        explore: the :class:`~ndclf.rl.settings.ExploreSettings`.
        warmup: frames during which the guide acts on every step.
        seed: seed of the noise generator.

    ``forward(observation, state, episode_step) -> action``; ``episode_step`` may be None (envs
    without a step counter) only when ``explore.handover_steps`` is 0.
    """

    def __init__(self, agent, controller, action_fn, explore, warmup: int, seed: int):
        super().__init__()
        self.agent, self.controller, self.action_fn = agent, controller, action_fn
        self.explore, self.warmup = explore, int(warmup)
        self.frames = 0
        self.generator = torch.Generator().manual_seed(int(seed) + 7919)
        self.guided_steps = 0  # steps the guide chose, for logging
        self.steps = 0

    def guide_action(self, state: Tensor) -> Tensor:
        """Noisy guide actions ``(B, m)`` in [−1, 1] for states ``(B, n)``."""
        u = self.controller(state.to(torch.float64))
        a = self.action_fn(u).to(torch.float32)
        if self.explore.noise > 0:
            a = a + self.explore.noise * torch.randn(a.shape, generator=self.generator)
        return a.clamp(-1.0, 1.0)

    def forward(self, observation: Tensor, state: Tensor, episode_step=None) -> Tensor:
        h = self.explore.handover(self.frames, self.warmup)
        batch = observation.shape[:-1]
        flat_state = state.reshape(-1, state.shape[-1])
        if math.isinf(h):
            mask = torch.ones(flat_state.shape[0], dtype=torch.bool)
        elif h <= 0:
            mask = torch.zeros(flat_state.shape[0], dtype=torch.bool)
        else:
            if episode_step is None:
                raise ValueError("explore.handover_steps > 0 needs an env that writes "
                                 "'episode_step'; this env does not (set handover_steps: 0)")
            mask = episode_step.reshape(-1) < h
        self.steps += mask.numel()
        self.guided_steps += int(mask.sum())
        if bool(mask.all()):
            return self.guide_action(flat_state).reshape(*batch, -1)
        action = self.agent.act(observation, deterministic=False)
        if bool(mask.any()):
            flat = action.reshape(-1, action.shape[-1]).clone()
            flat[mask] = self.guide_action(flat_state[mask])
            action = flat.reshape(action.shape)
        return action

    def guided_fraction(self) -> float:
        """Share of the steps since the last call that the guide chose (resets the count)."""
        frac = self.guided_steps / self.steps if self.steps else 0.0
        self.guided_steps = self.steps = 0
        return frac
