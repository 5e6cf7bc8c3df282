"""Plain numpy single-env versions of the Dubins and drone tasks: the anchor of ``ndclf bench env``.

Written the ordinary way a Gymnasium env is written (one state, numpy float64, one RK4 step per
``step`` call in Python, like Gymnasium's own ``Pendulum-v1``), with the same dynamics, action
map, RK4 step, costs, success, box exit and truncation as :class:`ndclf.rl.envs.SystemEnv`; the
parameters (settings, exit penalty, state and control boxes) are read from the task, the
dynamics are written out again here in numpy. ``tests/rl/test_bench_numpy_envs.py`` checks a step
against the batched torch task.
"""

from __future__ import annotations

import math
from typing import Optional

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ndclf.systems.drone import GRAVITY, K_T, P0, P1, Q0
from ndclf.systems.dubins import SPEED


def _dubins_f(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    return np.array([SPEED * math.cos(x[2]), SPEED * math.sin(x[2]), u[0]])


def _drone_f(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    # state (x, y, z, vx, vy, vz, θx, θy, ωx, ωy); controls (tilt x, tilt y, thrust)
    return np.array([x[3], x[4], x[5],
                     GRAVITY * math.tan(x[6]), GRAVITY * math.tan(x[7]), K_T * u[2] - GRAVITY,
                     -P1 * x[6] + x[8], -P1 * x[7] + x[9],
                     -P0 * x[6] + Q0 * u[0], -P0 * x[7] + Q0 * u[1]])


class NumpyTaskEnv(gym.Env):
    """One copy of the Dubins or drone task in numpy (module docstring).

    Args:
        name: ``"dubins"`` or ``"drone"``.
        settings: the env settings (as for :func:`ndclf.rl.envs.make_env`).
    """

    metadata = {"render_modes": []}

    def __init__(self, name: str, settings=None):
        from ndclf.rl.envs import make_env

        task = make_env(name, 1, settings, seed=0).task
        s = task.settings
        self.name, self.settings = name, s
        self._f = {"dubins": _dubins_f, "drone": _drone_f}[name]
        sys = task.system
        self.lo, self.hi = sys.state_lo.double().numpy(), sys.state_hi.double().numpy()
        self.periodic = np.array(sys.periodic)
        clo, chi = sys.control_lo.double().numpy(), sys.control_hi.double().numpy()
        self.c_mid, self.c_half = 0.5 * (chi + clo), 0.5 * (chi - clo)
        self.exit_penalty = float(task.exit_penalty)
        self.dt, self.max_steps = float(s.dt), int(s.max_steps)
        self.action_space = spaces.Box(-1.0, 1.0, (len(clo),), np.float32)
        obs_dim = 4 if name == "dubins" else 10
        self.observation_space = spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32)
        self.x = np.zeros(len(self.lo))
        self.k = 0

    # task pieces, in numpy
    def _cost(self, x):
        if self.name == "dubins":
            return math.hypot(x[0], x[1])
        w = self.settings.cost_weights
        return float(np.linalg.norm(x if w is None else np.asarray(w) * x))

    def _success(self, x) -> bool:
        s = self.settings
        if self.name == "dubins":
            return math.hypot(x[0], x[1]) <= s.goal_radius
        return (np.linalg.norm(x[0:3]) <= s.position_tolerance
                and np.linalg.norm(x[3:6]) <= s.velocity_tolerance)

    def _obs(self, x):
        if self.name == "dubins":
            return np.array([x[0], x[1], math.sin(x[2]), math.cos(x[2])], np.float32)
        return x.astype(np.float32)

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        super().reset(seed=seed)
        s, r = self.settings, self.np_random.random(3)
        if self.name == "dubins":
            lo, hi = s.start_distance
            d, direction = lo + (hi - lo) * r[0], math.pi * (2 * r[1] - 1)
            heading = direction + math.pi + s.start_heading_offset * (2 * r[2] - 1)
            self.x = np.array([d * math.cos(direction), d * math.sin(direction), heading])
            self.x = self._wrap(self.x)
        else:
            lo, hi = s.start_height
            self.x = np.zeros(10)
            self.x[:3] = [s.start_xy * (2 * r[0] - 1), s.start_xy * (2 * r[1] - 1),
                          lo + (hi - lo) * r[2]]
        self.k = 0
        return self._obs(self.x), {}

    def _wrap(self, x):
        span = self.hi - self.lo
        return np.where(self.periodic, self.lo + np.mod(x - self.lo, span), x)

    def step(self, action):
        u = self.c_mid + self.c_half * np.clip(np.asarray(action, np.float64), -1.0, 1.0)
        x, dt, f = self.x, self.dt, self._f
        k1 = f(x, u)
        k2 = f(x + 0.5 * dt * k1, u)
        k3 = f(x + 0.5 * dt * k2, u)
        k4 = f(x + dt * k3, u)
        nxt = self._wrap(x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4))
        self.k += 1
        success = self._success(nxt)
        outside = bool(np.any(~self.periodic & ((nxt < self.lo) | (nxt > self.hi))))
        failure = outside and not success
        terminated = success or failure
        truncated = self.k >= self.max_steps and not terminated
        s = self.settings
        reward = (-s.cost_scale * self._cost(x) + s.success_bonus * success
                  - self.exit_penalty * failure)
        self.x = nxt
        return (self._obs(nxt), float(reward), terminated, truncated,
                {"success": success, "failure": failure})
