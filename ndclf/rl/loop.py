"""Leaf pieces of a training run, which :func:`ndclf.rl.train.train` (the one owner of the loop)
calls; none of them calls back into the loop.

* :func:`build_train_env` / :func:`build_eval_env` — the (shaped) training env with TorchRL's
  ``RewardSum`` on the env's own reward, and the unshaped evaluation env;
* :class:`TrainLog` — per-step statistics and losses between TensorBoard flushes, and the flush;
* :func:`evaluate_agent` — the deterministic evaluation episodes of an agent;
* :func:`crossed` — whether a counter passed a multiple of a period in the last batch.

* :func:`make_agent` — the agent of ``rl.algo`` (SAC or PPO, :mod:`ndclf.rl.agent`), which
  collects and learns; ``Learner`` is its older name. ``frames_per_batch`` is
  :func:`ndclf.rl.agent.frames_per_batch`.

Imports: settings, agent, evaluation, tensorboard of this layer; TorchRL lazily (nothing above
``rl``).
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np
import torch
from tensordict import TensorDictBase

from ndclf.rl.agent import Agent, frames_per_batch
from ndclf.rl.evaluation import evaluate
from ndclf.rl.sac import REPLAY_KEYS, SCHEDULE_KEYS
from ndclf.rl.settings import RLSettings
from ndclf.rl.tensorboard import BatchHistograms

Tensor = torch.Tensor
__all__ = ["build_train_env", "build_eval_env", "EpisodeStats", "TrainLog", "evaluate_agent",
           "crossed", "make_agent", "Learner", "frames_per_batch", "REPLAY_KEYS", "SCHEDULE_KEYS",
           "EVAL_SEED_OFFSET", "EPISODE_RETURN_KEY", "LOSS_TAGS"]


# ---------------------------------------------------------------------------- the agent
def make_agent(rl: RLSettings, obs_dim: int, action_dim: int, guide=None) -> Agent:
    """The agent of ``rl.algo`` (:class:`~ndclf.rl.agent.Agent`): :class:`~ndclf.rl.sac.SAC` or
    :class:`~ndclf.rl.ppo.PPO`; the one place that picks between them.

    Args:
        rl: validated RL settings.
        obs_dim: observation size d; action_dim: m (actions in [−1, 1]^m).
        guide: ``(controller, action_fn, has_step_counter)`` of ``rl.explore`` (SAC only, as
            ``RLSettings.validate`` requires; see :mod:`ndclf.rl.guide`), or None.
    """
    if rl.algo == "sac":
        from ndclf.rl.sac import SAC
        return SAC(rl, obs_dim, action_dim, guide=guide)
    from ndclf.rl.ppo import PPO
    return PPO(rl, obs_dim, action_dim)


#: the agent of ``rl.algo``: the name :func:`make_agent` had before :mod:`ndclf.rl.agent`
Learner = make_agent
#: eval env seed = ``rl.seed + EVAL_SEED_OFFSET (+ round)``: evaluation starts differ from
#: training's
EVAL_SEED_OFFSET = 1_000_003
#: where ``RewardSum`` writes the running episode return of the env's own reward
EPISODE_RETURN_KEY = "episode_reward"
#: agent loss/statistic names -> TensorBoard tags
LOSS_TAGS = {"loss_qvalue": "loss/qvalue", "loss_actor": "loss/actor", "loss_alpha": "loss/alpha",
             "alpha": "train/alpha", "entropy": "train/entropy",
             "loss_objective": "loss/objective", "loss_critic": "loss/critic",
             "loss_entropy": "loss/entropy", "kl_approx": "train/kl_approx"}


# ---------------------------------------------------------------------------- envs
def build_train_env(env_factory: Callable, rl: RLSettings, potential=None, env=None):
    """``env`` (default ``env_factory(rl.num_envs, rl.seed)``, the raw training env) with
    ``RewardSum`` (the episode return of the env's reward under :data:`EPISODE_RETURN_KEY`, summed
    before shaping) and, when ``potential`` is given, :class:`~ndclf.rl.shaping.DCLFShaping` after
    it.

    Cost of ``RewardSum`` (collector loop alone, random actions, shaped Dubins, one thread,
    other core busy): 1 env 885 vs 911 frames/s (hand-summed vs RewardSum,
    noise), 64 envs 36.0e3 vs 34.3e3 (−5%); in a training run the updates dominate. The
    returns are the same bit for bit (the same float32 sums in the same order).
    """
    from torchrl.envs import Compose, RewardSum, TransformedEnv

    from ndclf.rl.shaping import DCLFShaping
    transforms = [RewardSum(in_keys=["reward"], out_keys=[EPISODE_RETURN_KEY])]
    if potential is not None:
        transforms.append(DCLFShaping(potential, beta=rl.beta, mode=rl.shaping_mode,
                                      gamma=rl.gamma, clip=rl.clip, terminal_W=rl.terminal_W))
    if env is None:
        env = env_factory(rl.num_envs, rl.seed)
    return TransformedEnv(env, Compose(*transforms))


def build_eval_env(env_factory: Callable, rl: RLSettings):
    """The unshaped evaluation env: ``rl.eval_episodes`` copies, or one for envs that have one
    copy only (Lunar Lander; its episodes then run one by one)."""
    try:
        return env_factory(rl.eval_episodes, rl.seed + EVAL_SEED_OFFSET)
    except ValueError:
        return env_factory(1, rl.seed + EVAL_SEED_OFFSET)


# ---------------------------------------------------------------------------- statistics
class EpisodeStats:
    """Running sums of per-step statistics between TensorBoard flushes (tensors: no host sync
    except one ``done.any()`` per batch).

    Episode returns of the env's own reward are TorchRL's ``RewardSum`` (:data:`EPISODE_RETURN_KEY`
    of the training env, read at the steps where an episode ends); episode lengths are counted
    here per env across batches. Episodes are listed in the order they end (time-major, env
    order within a step), so the means equal a step-by-step count bit for bit.
    """

    def __init__(self, num_envs: int):
        self.running_length = torch.zeros(num_envs)
        self.reset()

    def reset(self) -> None:
        """Forget the sums (after a flush); the running episode lengths are kept."""
        self.sums: dict[str, Tensor] = {}
        self.count = 0
        self.episode_returns: list[Tensor] = []
        self.episode_lengths: list[Tensor] = []

    def _add(self, key: str, value: Tensor) -> None:
        self.sums[key] = self.sums[key] + value if key in self.sums else value

    def add_batch(self, batch: TensorDictBase) -> None:
        """Add a collector batch, shape ``(num_envs, T)`` (or ``(T,)`` for one env)."""
        nxt = batch.get("next")
        env_r = nxt.get("env_reward") if "env_reward" in nxt.keys() else nxt.get("reward")
        self._add("train/env_reward", env_r.sum())
        if "shaping" in nxt.keys():
            dw = nxt.get("delta_W")
            self._add("shaping/term", nxt.get("shaping").sum())
            self._add("shaping/W", nxt.get("W").sum())
            self._add("shaping/delta_W", dw.sum())
            self._add("shaping/delta_W_sq", dw.square().sum())
            self._add("shaping/frac_delta_W_negative", (dw < 0).float().sum())
        self.count += env_r.numel()
        n_envs = self.running_length.shape[0]
        done = nxt.get("done").reshape(n_envs, -1)
        steps = done.shape[1]
        if not bool(done.any()):
            self.running_length += steps
            return
        t = torch.arange(steps).expand(n_envs, steps)
        last_end = torch.where(done, t, -1).cummax(dim=1).values  # last end at or before t
        prev_end = torch.cat([torch.full((n_envs, 1), -1), last_end[:, :-1]], dim=1)
        carried = torch.where(prev_end < 0, self.running_length[:, None], 0.0)
        length = (t - prev_end).to(self.running_length.dtype) + carried
        returns = nxt.get(EPISODE_RETURN_KEY).reshape(n_envs, steps)
        self.episode_returns.append(returns.T[done.T])
        self.episode_lengths.append(length.T[done.T])
        tail = last_end[:, -1]
        self.running_length = torch.where(tail < 0, self.running_length + steps,
                                          (steps - 1 - tail).to(self.running_length.dtype))

    def scalars(self) -> dict[str, float]:
        """Means per env step (``train/env_reward``, ``shaping/*``) and per finished episode
        (``train/episode_return``, ``train/episode_length``) since the last reset."""
        out = {}
        if self.count:
            for k, v in self.sums.items():
                if k != "shaping/delta_W_sq":
                    out[k] = float(v) / self.count
            if "shaping/delta_W_sq" in self.sums:
                var = (float(self.sums["shaping/delta_W_sq"]) / self.count
                       - out["shaping/delta_W"] ** 2)
                out["shaping/delta_W_std"] = math.sqrt(max(var, 0.0))
        if self.episode_returns:
            out["train/episode_return"] = float(torch.cat(self.episode_returns).mean())
            out["train/episode_length"] = float(torch.cat(self.episode_lengths).mean())
        return out


class TrainLog:
    """Statistics and losses between TensorBoard flushes, and the flush itself (x axis: frames).

    Args:
        writer: a ``SummaryWriter``; num_envs: envs of the training env; frames, updates: the
            counters at the start (the rates ``perf/fps``, ``perf/updates_per_s`` count from them).
        log_every: flush every this many updates (``rl.log_every``); every_batch: flush after
            every batch as well (the agent's ``flush_every_batch``: PPO).
    """

    def __init__(self, writer, num_envs: int, frames: int, updates: int, clock=None, *,
                 log_every: int = 100, every_batch: bool = False):
        import time
        self.writer = writer
        self.log_every, self.every_batch = int(log_every), bool(every_batch)
        self.clock = clock or time.perf_counter
        self.stats = EpisodeStats(num_envs)
        self.histograms = BatchHistograms()  # hist/* (ndclf.rl.tensorboard)
        self.loss_sums: dict[str, Tensor] = {}
        self.loss_count = 0
        self.last_t, self.last_frames, self.last_updates = self.clock(), frames, updates

    def add(self, batch: TensorDictBase, losses: list) -> None:
        """Add a collected batch and the losses of the updates made on it."""
        self.stats.add_batch(batch)
        self.histograms.add(batch)
        for out in losses:
            for k, v in out.items():
                self.loss_sums[k] = self.loss_sums[k] + v if k in self.loss_sums else v
            self.loss_count += 1

    def due(self, frames: int, updates: int, total: int) -> bool:
        """Flush every ``log_every`` updates, after every batch with ``every_batch``, and at the
        end (``frames >= total``)."""
        return (updates - self.last_updates >= self.log_every or frames >= total
                or self.every_batch)

    def flush(self, frames: int, updates: int) -> dict[str, float]:
        """Write the means since the last flush at step ``frames``; returns them."""
        now = self.clock()
        dt = max(now - self.last_t, 1e-9)
        scalars = self.stats.scalars()
        for k, v in self.loss_sums.items():
            scalars[LOSS_TAGS.get(k, f"loss/{k}")] = float(v) / max(self.loss_count, 1)
        scalars["perf/fps"] = (frames - self.last_frames) / dt
        scalars["perf/updates_per_s"] = (updates - self.last_updates) / dt
        for k, v in scalars.items():
            self.writer.add_scalar(k, v, frames)
        self.histograms.write(self.writer, frames)
        self.stats.reset()
        self.loss_sums, self.loss_count = {}, 0
        self.last_t, self.last_frames, self.last_updates = now, frames, updates
        return scalars


# ---------------------------------------------------------------------------- evaluation
def evaluate_agent(agent, eval_env, rl: RLSettings) -> dict[str, float]:
    """``rl.eval_episodes`` deterministic episodes of ``agent.policy`` (an
    :class:`~ndclf.rl.agent.Agent`), in as few batched rounds as the env allows (round ``i``
    reseeded with ``rl.seed + EVAL_SEED_OFFSET + i``); the metrics of
    :func:`ndclf.rl.evaluation.evaluate`, averaged over the rounds."""
    per = eval_env.batch_size.numel() or 1
    rounds = math.ceil(rl.eval_episodes / per)
    results = [evaluate(eval_env, lambda o: agent.policy(o, deterministic=True),
                        seed=rl.seed + EVAL_SEED_OFFSET + i) for i in range(rounds)]
    return {k: float(np.mean([r[k] for r in results])) for k in results[0]}


def crossed(before: int, after: int, every: int) -> bool:
    """Whether a counter going from ``before`` to ``after`` passed a multiple of ``every``
    (``every`` 0: never)."""
    return bool(every) and after // every > before // every
