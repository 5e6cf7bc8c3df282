"""A tiny batched TorchRL env for the RL tests: the 1D integrator x' = x + dt·a.

State x (B, 1) starts uniform in [-1, 1]; action a in [-1, 1]; reward −|x'|·dt; terminated when
|x'| < 0.05 (success) or |x'| > 2 (exit); truncated after ``horizon`` steps. Writes
"observation" (= state), "state", "success", like ndclf's envs.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase


class ToyEnv(EnvBase):
    """Batched 1D integrator (see module docstring)."""

    def __init__(self, num_envs: int = 4, horizon: int = 20, dt: float = 0.1, seed: int = 0):
        super().__init__(batch_size=torch.Size([num_envs]), device="cpu")
        self.horizon, self.dt = horizon, dt
        b = (num_envs,)
        self.observation_spec = Composite(
            observation=Unbounded(shape=(*b, 1)), state=Unbounded(shape=(*b, 1)),
            success=Categorical(2, shape=(*b, 1), dtype=torch.bool),
            steps=Unbounded(shape=(*b, 1), dtype=torch.int64), shape=b)
        self.action_spec = Bounded(-1.0, 1.0, shape=(*b, 1))
        self.reward_spec = Unbounded(shape=(*b, 1))
        self.done_spec = Composite(
            {k: Categorical(2, shape=(*b, 1), dtype=torch.bool)
             for k in ("done", "terminated", "truncated")}, shape=b)
        self.rng = torch.Generator().manual_seed(seed)

    def _set_seed(self, seed):
        self.rng = torch.Generator().manual_seed(int(seed or 0))

    def _reset(self, td):
        n = self.batch_size[0]
        x = torch.rand(n, 1, generator=self.rng) * 2 - 1
        steps = torch.zeros(n, 1, dtype=torch.int64)
        false = torch.zeros(n, 1, dtype=torch.bool)
        return TensorDict(observation=x.clone(), state=x, success=(x.abs() < 0.05), steps=steps,
                          done=false, terminated=false.clone(), truncated=false.clone(),
                          batch_size=self.batch_size)

    def _step(self, td):
        x = td["state"] + self.dt * td["action"].clamp(-1, 1)
        steps = td["steps"] + 1
        success = x.abs() < 0.05
        terminated = success | (x.abs() > 2)
        truncated = (steps >= self.horizon) & ~terminated
        return TensorDict(observation=x.clone(), state=x, success=success, steps=steps,
                          reward=-x.abs() * self.dt, done=terminated | truncated,
                          terminated=terminated, truncated=truncated, batch_size=self.batch_size)
