"""The numpy anchor of ``ndclf bench env`` steps like the batched torch task."""

import numpy as np
import pytest
import torch

from ndclf.bench.numpy_envs import NumpyTaskEnv
from ndclf.rl.envs import make_env


@pytest.mark.parametrize("name,settings", [
    ("dubins", None), ("drone", None),
    ("drone", {"cost_weights": [1, 1, 1, 0.5, 0.5, 0.5, 0, 0, 0, 0], "dt": 0.05})])
def test_numpy_step_equals_the_torch_task(name, settings):
    env = NumpyTaskEnv(name, settings)
    task = make_env(name, 1, settings, seed=0).task
    rng = np.random.default_rng(0)
    lo, hi = env.lo, env.hi
    checked = {"running": 0, "failure": 0}
    for i in range(40):
        x = lo + (hi - lo) * rng.random(len(lo))
        if i % 2:  # near the box edge: some steps leave it
            x[0] = hi[0] - 1e-3
        x = x * (0.3 if name == "drone" and not i % 2 else 1.0)
        a = rng.uniform(-1, 1, env.action_space.shape)
        env.x, env.k = x.copy(), 3
        obs, reward, terminated, truncated, info = env.step(a)
        ref = task.step(torch.tensor(x, dtype=torch.float64)[None],
                        torch.tensor(a, dtype=torch.float64)[None],
                        torch.tensor([[3]]))
        np.testing.assert_allclose(env.x, ref["state"][0].numpy(), rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(obs, task.observation(ref["state"])[0].float().numpy(),
                                   rtol=1e-5, atol=1e-5)
        assert reward == pytest.approx(float(ref["reward"][0, 0]), rel=1e-9, abs=1e-9)
        assert (terminated, truncated, info["success"], info["failure"]) == tuple(
            bool(ref[k][0, 0]) for k in ("terminated", "truncated", "success", "failure"))
        checked["failure" if info["failure"] else "running"] += 1
    assert checked["failure"] > 0 and checked["running"] > 0
    obs, _ = env.reset(seed=1)
    assert env.observation_space.shape == obs.shape
