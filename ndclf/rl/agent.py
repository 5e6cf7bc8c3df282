"""What the training loop asks of an algorithm: the :class:`Agent` interface (SAC and PPO
implement it; :func:`ndclf.rl.loop.make_agent` is the one place that picks one by ``rl.algo``).

An agent owns its networks, its optimizer and the data it learns from (SAC: the replay buffer),
and answers four questions of :func:`ndclf.rl.train.train`:

* :meth:`Agent.collect` — the batches of transitions it learns from, gathered on the training
  env (SAC: TorchRL's ``Collector``, uniform random actions or the guide during the warm-up; PPO:
  a lean rollout of its own, :meth:`ndclf.rl.ppo.PPO.collect`);
* :meth:`Agent.update` — learn from one batch: the losses to log and the gradient updates made;
* :meth:`Agent.policy` — actions for observations (deterministic for the evaluations);
* :meth:`Agent.state_dict` / :meth:`Agent.load_state_dict` — what a checkpoint holds.

:func:`frames_per_batch` is the one computation of the collector batch of ``rl.algo``; the agents,
the run checks (:func:`ndclf.rl.run.check_rl_settings`) and the loop read it from here.
"""

from __future__ import annotations

from typing import Iterator, Optional, Protocol, runtime_checkable

import torch
from tensordict import TensorDictBase

from ndclf.rl.settings import RLSettings

Tensor = torch.Tensor

__all__ = ["Agent", "frames_per_batch", "rescale_reward"]


def frames_per_batch(rl: RLSettings) -> int:
    """Transitions per collected batch (all envs together): ``rl.sac.frames_per_batch`` or
    ``rl.ppo.frames_per_batch`` by ``rl.algo``.

    Raises:
        ValueError: naming the field, when it is not a multiple of ``rl.num_envs``.
    """
    fpb = rl.sac.frames_per_batch if rl.algo == "sac" else rl.ppo.frames_per_batch
    if fpb % rl.num_envs:
        section = f"rl.{rl.algo}.frames_per_batch"
        raise ValueError(f"{section} ({fpb}) must be a multiple of rl.num_envs ({rl.num_envs})")
    return fpb


def rescale_reward(batch: TensorDictBase, factor: float) -> TensorDictBase:
    """``batch`` with ``("next", "reward")`` = env_reward + ``factor``·shaping (a β schedule's
    s(t); the batch must hold ``("next", "env_reward")`` and ``("next", "shaping")``), in
    place."""
    nxt = batch.get("next")
    batch.set(("next", "reward"), nxt.get("env_reward") + nxt.get("shaping") * factor)
    return batch


@runtime_checkable
class Agent(Protocol):
    """An RL algorithm as the training loop sees it (module docstring).

    Attributes:
        algo: ``"sac"`` or ``"ppo"``.
        frames_per_batch: transitions per collected batch (:func:`frames_per_batch`).
        flush_every_batch: whether the loop writes its TensorBoard scalars after every batch
            (PPO: one update round per batch) rather than every ``rl.log_every`` updates.
        agent: the ``nn.Module`` of networks and optimizer (:class:`~ndclf.rl.sac.SACAgent`,
            :class:`~ndclf.rl.ppo.PPOAgent`).
        guided_policy: the :class:`~ndclf.rl.guide.GuidedPolicy` while collecting with a guide
            (SAC with ``rl.explore``), else None.
        scheduled: whether ``rl.beta_schedule`` rescales the shaping term.
    """

    algo: str
    frames_per_batch: int
    flush_every_batch: bool
    agent: torch.nn.Module
    guided_policy: Optional[object]
    scheduled: bool

    def collect(self, env, frames: int, total: int) -> Iterator[TensorDictBase]:
        """Batches of :attr:`frames_per_batch` transitions from ``env`` (reset first), from
        ``frames`` collected so far up to ``total``; batch shape ``(*env.batch_size, T)``, time
        last, TorchRL's layout (``"observation"``, ``"action"``, ``"next"`` with the env's
        keys). The loop tells the agent the count after each batch through :meth:`update`."""

    def update(self, batch: TensorDictBase, frames: int) -> tuple[list, int]:
        """Learn from one collected batch (``frames``: the count after it): the losses of each
        logged step (dicts/TensorDicts of detached scalars) and the gradient updates made."""

    def policy(self, obs: Tensor, deterministic: bool = True) -> Tensor:
        """Actions ``(*B, m)`` in [−1, 1] for observations ``(*B, d)`` (no autograd)."""

    def state_dict(self) -> dict:
        """The checkpoint entries: ``{"agent": training state, "replay_buffer": state or
        None}`` (:mod:`ndclf.rl.checkpoint`)."""

    def load_state_dict(self, checkpoint: dict) -> None:
        """Restore from a loaded checkpoint (:func:`ndclf.rl.checkpoint.load_checkpoint`)."""
