"""Deterministic evaluation of a policy on a batch of fresh episodes.

Each of the env's N copies runs exactly one episode (until its first ``done``) under a
deterministic policy (TorchRL's ``ExplorationType.DETERMINISTIC`` is set while it runs); later
steps of finished copies are ignored. Metrics, all over the N episodes:

* ``mean_return``: mean undiscounted sum of the *env* reward (``env_reward`` when the env is
  shaped, else ``reward``), so shaped and unshaped runs are compared on the same scale;
* ``success_rate``: fraction of episodes that *ended* in a success: the ``success`` flag on the
  episode's last step, which must be a termination (a success flag raised on a step that does not
  end the episode, or on a truncation, does not count);
* ``failure_rate``: fraction that ended in a termination that is not a success (the envs flag
  those ``failure``: left the box, crashed);
* ``timeout_rate``: fraction that ended without a termination (truncated, or still running at
  ``max_steps``); the three rates sum to 1;
* ``final_distance``: mean distance to the goal at the episode's last state (the env's
  ``distance`` key when present, else the Euclidean norm of ``state``), in the state's units;
* ``episode_length``: mean number of steps.

Inside ``with record_episodes() as episodes:`` every :func:`evaluate` call also appends the
states its episodes visited to ``episodes`` (one :class:`EpisodeBatch` per call), for pictures of
the evaluation (:mod:`ndclf.rl.tensorboard`). Recording reads the ``"state"`` the env writes
anyway and draws no random numbers: the metrics are the same bit for bit with or without it.
"""

from __future__ import annotations

from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass
from typing import Callable, Iterator, Optional, Union

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

Tensor = torch.Tensor
METRICS = ("mean_return", "success_rate", "failure_rate", "timeout_rate", "final_distance",
           "episode_length")


@dataclass
class EpisodeBatch:
    """The episodes of one :func:`evaluate` call, as recorded by :func:`record_episodes`.

    Attributes:
        states: ``(T + 1, N, n)`` float32, the state at the reset and after each of the T steps
            run (rows after an episode's end repeat whatever the env wrote; use ``lengths``).
        lengths: ``(N,)`` int64, steps of each episode (its states are ``states[:length + 1, i]``).
        success, failure: ``(N,)`` bool, how each episode ended (neither: timeout).
    """

    states: Tensor
    lengths: Tensor
    success: Tensor
    failure: Tensor

    def episodes(self) -> list[Tensor]:
        """Each episode's states, ``(length + 1, n)``, in env order."""
        return [self.states[: int(k) + 1, i] for i, k in enumerate(self.lengths)]


_RECORDING: ContextVar[Optional[list]] = ContextVar("ndclf_eval_recording", default=None)


@contextmanager
def record_episodes(enabled: bool = True) -> Iterator[list]:
    """Collect an :class:`EpisodeBatch` from every :func:`evaluate` call inside the block into
    the yielded list (``enabled=False``: record nothing, the list stays empty). Envs that write
    no ``"state"`` are not recorded."""
    episodes: list = []
    token = _RECORDING.set(episodes if enabled else None)
    try:
        yield episodes
    finally:
        _RECORDING.reset(token)


def _distance(td: TensorDictBase) -> Tensor:
    if "distance" in td.keys():
        return td.get("distance").reshape(-1)
    return td.get("state").norm(dim=-1).reshape(-1)


@torch.no_grad()
def evaluate(env: EnvBase, act: Union[Callable[[Tensor], Tensor], TensorDictModuleBase],
             max_steps: int = 100_000, seed: int | None = None) -> dict[str, float]:
    """Run one deterministic episode per env copy and return the metrics of the module docstring.

    Args:
        env: a batched env (batch shape ``(N,)`` or ``()``) writing ``observation``, ``state``,
            ``success``, ``terminated``, ``done`` (and ``distance``, ``env_reward`` when
            available).
        act: deterministic policy, observations ``(N, d)`` → actions ``(N, m)`` in [-1, 1]; or a
            TensorDict policy module (run under ``ExplorationType.DETERMINISTIC``).
        max_steps: safety cap on the episode length (episodes still running are cut there and
            count as timeouts).
        seed: reseed the env before the reset (same seed, same start states).
    """
    if seed is not None:
        env.set_seed(seed)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        td = env.reset()
        n = td.batch_size.numel()
        running = torch.ones(n, dtype=torch.bool)
        ret = torch.zeros(n)
        length = torch.zeros(n, dtype=torch.long)
        success = torch.zeros(n, dtype=torch.bool)
        failure = torch.zeros(n, dtype=torch.bool)
        final = _distance(td).clone()
        record = _RECORDING.get()
        if record is not None and "state" not in td.keys():
            record = None
        visited = [] if record is None else [td.get("state").reshape(n, -1).float().clone()]
        for _ in range(max_steps):
            if isinstance(act, TensorDictModuleBase):
                td = act(td)
            else:
                td.set("action", act(td.get("observation")))
            td = env.step(td)
            nxt = td.get("next")
            reward = nxt.get("env_reward") if "env_reward" in nxt.keys() else nxt.get("reward")
            ret += torch.where(running, reward.reshape(-1).float(), torch.zeros(()))
            length += running.long()
            ends = running & nxt.get("done").reshape(-1)
            term = ends & nxt.get("terminated").reshape(-1)
            succ = term & nxt.get("success").reshape(-1)
            success |= succ
            failure |= term & ~succ
            final = torch.where(running, _distance(nxt).float(), final)
            if record is not None:
                visited.append(nxt.get("state").reshape(n, -1).float().clone())
            running &= ~ends
            if not running.any():
                break
            td = step_mdp(td)
    timeout = ~(success | failure)
    if record is not None:
        record.append(EpisodeBatch(torch.stack(visited).cpu(), length.cpu(), success.cpu(),
                                   failure.cpu()))
    # rates as exact fractions k/n in double precision (a float32 mean gives 18/20 = 0.8999999762,
    # which fails a ">= 0.9" criterion)
    return {"mean_return": float(ret.mean()), "success_rate": int(success.sum()) / n,
            "failure_rate": int(failure.sum()) / n,
            "timeout_rate": int(timeout.sum()) / n,
            "final_distance": float(final.mean()), "episode_length": float(length.float().mean())}


def run_episodes(env: EnvBase, act: Callable, seed: int, max_steps: int = 100_000,
                 on_step: Optional[Callable] = None) -> tuple[Tensor, Tensor]:
    """One episode per env copy from the env's reset at ``seed``, ended as :func:`evaluate` ends
    them (a copy's first ``done``), for callers that look at every step (``ndclf control``'s
    second rollout, the diagnosis examples).

    Args:
        act: ``act(td, running) -> action`` ``(N, m)`` in [-1, 1]: ``td`` the step's input
            tensordict (its ``"state"``, ``"observation"``), ``running`` ``(N,)`` bool, the
            copies still in their episode.
        on_step: ``on_step(td, next, running)`` after each step, ``next`` the step's ``"next"``
            tensordict, ``running`` as it was before the step.
        max_steps: cap on the steps (episodes still running are cut there).
    Returns:
        ``(success, length)``: ``(N,)`` bool, episodes that ended in a success termination, and
        ``(N,)`` float, the steps of each episode.
    """
    env.set_seed(seed)
    td = env.reset()
    n = td.batch_size.numel()
    running = torch.ones(n, dtype=torch.bool)
    length = torch.zeros(n)
    success = torch.zeros(n, dtype=torch.bool)
    for _ in range(max_steps):
        td.set("action", act(td, running))
        td = env.step(td)
        nxt = td.get("next")
        if on_step is not None:
            on_step(td, nxt, running)
        length += running.float()
        ends = running & nxt.get("done").reshape(-1)
        success |= ends & nxt.get("terminated").reshape(-1) & nxt.get("success").reshape(-1)
        running &= ~ends
        if not running.any():
            break
        td = step_mdp(td)
    return success, length
