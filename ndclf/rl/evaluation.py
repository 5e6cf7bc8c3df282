"""Deterministic evaluation of a policy on a batch of fresh episodes.

Each of the env's N copies runs exactly one episode (until its first ``done``) under a
deterministic policy; later steps of finished copies are ignored. Metrics, all over the N
episodes:

* ``mean_return``: mean undiscounted sum of the *env* reward (``env_reward`` when the env is
  shaped, else ``reward``), so shaped and unshaped runs are compared on the same scale;
* ``success_rate``: fraction of episodes in which the goal criterion (``success``) held at some
  step (the envs terminate on success);
* ``final_distance``: mean distance to the goal at the episode's last state (the env's
  ``distance`` key when present, else the Euclidean norm of ``state``), in the state's units;
* ``episode_length``: mean number of steps.
"""

from __future__ import annotations

from typing import Callable

import torch
from tensordict import TensorDictBase
from torchrl.envs import EnvBase
from torchrl.envs.utils import step_mdp

Tensor = torch.Tensor
METRICS = ("mean_return", "success_rate", "final_distance", "episode_length")


def _distance(td: TensorDictBase) -> Tensor:
    if "distance" in td.keys():
        return td.get("distance").reshape(-1)
    return td.get("state").norm(dim=-1).reshape(-1)


@torch.no_grad()
def evaluate(env: EnvBase, act: Callable[[Tensor], Tensor], max_steps: int = 100_000,
             seed: int | None = None) -> dict[str, float]:
    """Run one deterministic episode per env copy and return the metrics of the module docstring.

    Args:
        env: a batched env (batch shape ``(N,)``) writing ``observation``, ``state``, ``success``,
            ``done`` (and ``distance``, ``env_reward`` when available).
        act: deterministic policy, observations ``(N, d)`` → actions ``(N, m)`` in [-1, 1].
        max_steps: safety cap on the episode length (episodes still running are cut there).
        seed: reseed the env before the reset (same seed, same start states).
    """
    if seed is not None:
        env.set_seed(seed)
    td = env.reset()
    n = td.batch_size.numel()
    running = torch.ones(n, dtype=torch.bool)
    ret = torch.zeros(n)
    length = torch.zeros(n, dtype=torch.long)
    success = torch.zeros(n, dtype=torch.bool)
    final = _distance(td).clone()
    for _ in range(max_steps):
        td.set("action", act(td.get("observation")))
        td = env.step(td)
        nxt = td.get("next")
        reward = nxt.get("env_reward") if "env_reward" in nxt.keys() else nxt.get("reward")
        ret += torch.where(running, reward.reshape(-1).float(), torch.zeros(()))
        length += running.long()
        success |= running & nxt.get("success").reshape(-1)
        final = torch.where(running, _distance(nxt).float(), final)
        running &= ~nxt.get("done").reshape(-1)
        if not running.any():
            break
        td = step_mdp(td)
    return {"mean_return": float(ret.mean()), "success_rate": float(success.float().mean()),
            "final_distance": float(final.mean()), "episode_length": float(length.float().mean())}
