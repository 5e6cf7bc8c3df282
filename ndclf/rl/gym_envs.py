"""Gymnasium versions of the Dubins car and drone tasks: ``ndclf/Dubins-v0``, ``ndclf/Drone-v0``.

Importing this module registers both ids with Gymnasium::

    import gymnasium as gym
    import ndclf.rl.gym_envs  # registers ndclf/Dubins-v0 and ndclf/Drone-v0
    env = gym.make("ndclf/Dubins-v0", settings={"goal_radius": 0.3})

(or, without the import, ``gym.make("ndclf.rl.gym_envs:ndclf/Dubins-v0")``, which Gymnasium
resolves by importing the module first). They are single (unbatched) environments with numpy
observations and actions, for Stable-Baselines3, CleanRL and the like, and they run the very same
:class:`~ndclf.systems.task.ControlTask` as the batched TorchRL envs: same model, RK4 step, starts,
rewards, termination and truncation, configured by the same settings dataclasses
(:class:`~ndclf.systems.dubins.DubinsEnvSettings`, :class:`~ndclf.systems.drone.DroneEnvSettings`),
built by the system definitions (``get_definition(name).make_task(settings)``).

Spaces: actions ``Box(-1, 1, (m,), float32)`` mapped onto the control box; observations
``Box(lo, hi, (d,), float32)`` (Dubins: x₁, x₂, sin θ, cos θ; drone: the state), the state box
widened by 10% of its span (room for the one step that leaves the box). The episode
ends itself (``truncated`` after ``max_steps``), so the ids carry no extra ``TimeLimit``.
``info`` holds ``"state"`` (float32 ``(n,)``, physical units), ``"success"`` (bool),
``"failure"`` (bool: the step left the box; every termination is exactly one of success or
failure, which :class:`~ndclf.rl.shaping.DCLFShapingWrapper` reads) and ``"distance"`` (m to the
goal position). Seeding: ``reset(seed=k)`` seeds Gymnasium's
``np_random``, which draws a torch generator seed at every reset (same seed, same episode).
"""

from __future__ import annotations

from typing import Any, Optional

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces

from ndclf.systems.registry import get_definition
from ndclf.systems.task import ControlTask

DUBINS_ID = "ndclf/Dubins-v0"
DRONE_ID = "ndclf/Drone-v0"


class SystemGymEnv(gym.Env):
    """One copy of a :class:`ControlTask` behind the Gymnasium API (numpy in and out).

    Args:
        task: the task (system and settings) to run.
    """

    metadata = {"render_modes": []}

    def __init__(self, task: ControlTask):
        super().__init__()
        self.task = task
        lo, hi = task.observation_bounds()
        self.observation_space = spaces.Box(lo.numpy().astype(np.float32),
                                            hi.numpy().astype(np.float32), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (task.control_dim,), np.float32)
        self._state: Optional[torch.Tensor] = None
        self._steps = torch.zeros(1, 1, dtype=torch.int64)
        self._generator = torch.Generator()

    @property
    def settings(self):
        """The task's settings dataclass."""
        return self.task.settings

    def _info(self, state: torch.Tensor, success: bool, failure: bool = False) -> dict[str, Any]:
        return {"state": state[0].numpy().copy(), "success": bool(success),
                "failure": bool(failure), "distance": float(self.task.distance_to_goal(state)[0])}

    def _observation(self, state: torch.Tensor) -> np.ndarray:
        return self.task.observation(state)[0].numpy().astype(np.float32, copy=True)

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        """Start a new episode from the task's start distribution; returns (obs, info)."""
        super().reset(seed=seed)
        self._generator.manual_seed(int(self.np_random.integers(0, 2 ** 62)))
        self._state = self.task.sample_initial_states(1, self._generator)
        self._steps = torch.zeros(1, 1, dtype=torch.int64)
        success = bool(self.task.success(self._state)[0, 0])
        return self._observation(self._state), self._info(self._state, success)

    def step(self, action):
        """Apply ``action`` (``(m,)`` in [-1, 1]) for one dt; returns the Gymnasium 5-tuple."""
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        a = torch.as_tensor(np.asarray(action, dtype=np.float32).reshape(1, self.task.control_dim))
        with torch.no_grad():
            r = self.task.step(self._state, a, self._steps)
        self._state, self._steps = r["state"], r["steps"]
        success, failure = bool(r["success"][0, 0]), bool(r["failure"][0, 0])
        return (self._observation(self._state), float(r["reward"][0, 0]),
                bool(r["terminated"][0, 0]), bool(r["truncated"][0, 0]),
                self._info(self._state, success, failure))


class DubinsGymEnv(SystemGymEnv):
    """``ndclf/Dubins-v0``: settings a :class:`~ndclf.systems.dubins.DubinsEnvSettings`, a
    mapping of its fields or None."""

    def __init__(self, settings=None, render_mode: Optional[str] = None):
        super().__init__(get_definition("dubins").make_task(settings))
        self.render_mode = render_mode


class DroneGymEnv(SystemGymEnv):
    """``ndclf/Drone-v0``: settings a :class:`~ndclf.systems.drone.DroneEnvSettings`, a mapping
    of its fields or None."""

    def __init__(self, settings=None, render_mode: Optional[str] = None):
        super().__init__(get_definition("drone").make_task(settings))
        self.render_mode = render_mode


def register_envs() -> None:
    """Register ``ndclf/Dubins-v0`` and ``ndclf/Drone-v0`` (idempotent; runs on import)."""
    for env_id, cls in ((DUBINS_ID, "DubinsGymEnv"), (DRONE_ID, "DroneGymEnv")):
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=f"{__name__}:{cls}")


register_envs()
