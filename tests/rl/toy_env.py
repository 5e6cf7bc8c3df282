"""Tiny batched TorchRL envs for the RL tests.

* :class:`ToyEnv` — the 1D integrator x' = x + dt·a. State x (B, 1) starts uniform in [-1, 1];
  action a in [-1, 1]; reward −|x'|·dt; terminated when |x'| < 0.05 (success) or |x'| > 2
  (failure, exit); truncated after ``horizon`` steps. Writes "observation" (= state), "state",
  "success", "failure", like ndclf's envs.
* :class:`GoalEnv` — the same integrator as a minimum-time task, for the learning tests: reward
  −``step_cost`` on *every* step (so a learner that does not bootstrap sees a constant reward and
  learns nothing), success (terminated) when |x'| < ``goal``; no failure; truncated after
  ``horizon`` steps. Known optimal policy: a = −sign(x), reaching the goal from every start in
  ⌈(|x₀| − goal)/dt⌉ ≤ 5 steps with the defaults.
* :class:`ScriptedEnv` — copy i ends at step ``lengths[i]`` with outcome ``kinds[i]``
  (``"success"``, ``"failure"`` or ``"timeout"``) and reward ``rewards[i]`` on every step,
  whatever the actions: known rates, returns and lengths for testing ``evaluate``. A "success"
  flag is also raised (without ending the episode) at step 1 of every copy whose outcome is not
  a success, as Lunar Lander's old criterion did when the lander touched down and then crashed.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase


def _flag(b):
    return Categorical(2, shape=(*b, 1), dtype=torch.bool)


class ToyEnv(EnvBase):
    """Batched 1D integrator (see module docstring)."""

    def __init__(self, num_envs: int = 4, horizon: int = 20, dt: float = 0.1, seed: int = 0):
        super().__init__(batch_size=torch.Size([num_envs]), device="cpu")
        self.horizon, self.dt = horizon, dt
        b = (num_envs,)
        self.observation_spec = Composite(
            observation=Unbounded(shape=(*b, 1)), state=Unbounded(shape=(*b, 1)),
            success=_flag(b), failure=_flag(b),
            steps=Unbounded(shape=(*b, 1), dtype=torch.int64), shape=b)
        self.action_spec = Bounded(-1.0, 1.0, shape=(*b, 1))
        self.reward_spec = Unbounded(shape=(*b, 1))
        self.done_spec = Composite({k: _flag(b) for k in ("done", "terminated", "truncated")},
                                   shape=b)
        self.rng = torch.Generator().manual_seed(seed)

    def _set_seed(self, seed):
        self.rng = torch.Generator().manual_seed(int(seed or 0))

    def _reset(self, td):
        n = self.batch_size[0]
        x = torch.rand(n, 1, generator=self.rng) * 2 - 1
        steps = torch.zeros(n, 1, dtype=torch.int64)
        false = torch.zeros(n, 1, dtype=torch.bool)
        return TensorDict(observation=x.clone(), state=x, success=(x.abs() < 0.05),
                          failure=false.clone(), steps=steps, done=false,
                          terminated=false.clone(), truncated=false.clone(),
                          batch_size=self.batch_size)

    def _step(self, td):
        x = td["state"] + self.dt * td["action"].clamp(-1, 1)
        steps = td["steps"] + 1
        success = x.abs() < 0.05
        failure = (x.abs() > 2) & ~success
        terminated = success | failure
        truncated = (steps >= self.horizon) & ~terminated
        return TensorDict(observation=x.clone(), state=x, success=success, failure=failure,
                          steps=steps, reward=-x.abs() * self.dt, done=terminated | truncated,
                          terminated=terminated, truncated=truncated, batch_size=self.batch_size)


class GoalEnv(ToyEnv):
    """Minimum-time 1D integrator task (see module docstring)."""

    def __init__(self, num_envs: int = 8, horizon: int = 20, dt: float = 0.2, goal: float = 0.1,
                 step_cost: float = 0.1, seed: int = 0):
        super().__init__(num_envs, horizon, dt, seed)
        self.goal, self.step_cost = goal, step_cost

    def _reset(self, td):
        out = super()._reset(td)
        out["success"] = torch.zeros_like(out["success"])  # starts are never in the goal here
        return out

    def _step(self, td):
        x = td["state"] + self.dt * td["action"].clamp(-1, 1)
        steps = td["steps"] + 1
        success = x.abs() < self.goal
        truncated = (steps >= self.horizon) & ~success
        false = torch.zeros_like(success)
        return TensorDict(observation=x.clone(), state=x, success=success, failure=false,
                          steps=steps, reward=torch.full_like(x, -self.step_cost),
                          done=success | truncated, terminated=success, truncated=truncated,
                          batch_size=self.batch_size)


class ScriptedEnv(ToyEnv):
    """Copies with scripted outcomes (see module docstring)."""

    def __init__(self, lengths, kinds, rewards):
        super().__init__(num_envs=len(lengths), horizon=max(lengths))
        self.lengths = torch.tensor(lengths).reshape(-1, 1)
        self.kinds = list(kinds)
        self.rewards = torch.tensor(rewards, dtype=torch.float32).reshape(-1, 1)
        self.is_success = torch.tensor([k == "success" for k in kinds]).reshape(-1, 1)
        self.is_failure = torch.tensor([k == "failure" for k in kinds]).reshape(-1, 1)

    def _step(self, td):
        steps = td["steps"] + 1
        end = steps == self.lengths
        success = end & self.is_success
        failure = end & self.is_failure
        # a success-looking state that does not end the episode (touch down, then crash)
        success = success | ((steps == 1) & ~self.is_success & (self.lengths > 1))
        terminated = end & (self.is_success | self.is_failure)
        truncated = end & ~terminated
        x = td["state"] + 0.01 * td["action"]
        return TensorDict(observation=x.clone(), state=x, success=success, failure=failure,
                          steps=steps, reward=self.rewards.clone(), done=terminated | truncated,
                          terminated=terminated, truncated=truncated, batch_size=self.batch_size)
