"""examples/pendulum: the model matches Gymnasium's Pendulum-v1, and make_shaped_env shapes the
real env (TorchRL and Gymnasium versions) by -beta * (W(x') - W(x))."""

import importlib.util
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

from ndclf.rl import make_shaped_env

HERE = Path(__file__).resolve().parents[2] / "examples" / "pendulum"
_spec = importlib.util.spec_from_file_location("pendulum_example", HERE / "pendulum.py")
pend = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(pend)


def W(x):  # any potential on (theta, omega) states
    return x[:, 0].abs() + 0.1 * x[:, 1] ** 2


def test_model_matches_gymnasium_step():
    env = gym.make("Pendulum-v1")
    obs, _ = env.reset(seed=3)
    model = pend.pendulum()
    for u in (-2.0, 0.7, 2.0):
        x = pend.observation_to_state(torch.tensor(obs, dtype=torch.float64)).unsqueeze(0)
        obs, *_ = env.step(np.array([u], dtype=np.float32))
        xdot = model.dynamics(x, torch.tensor([[u]], dtype=torch.float64))[0]
        # Gymnasium: semi-implicit Euler, omega' = omega + omegadot * dt, theta' = theta +
        # omega' * dt, dt = 0.05; the observation is (cos theta', sin theta', omega')
        assert float(xdot[0]) == pytest.approx(float(x[0, 1]))  # theta-dot = omega
        omega_next = float(x[0, 1] + 0.05 * xdot[1])
        assert omega_next == pytest.approx(float(obs[2]), abs=1e-5)
        theta_next = float(x[0, 0]) + 0.05 * omega_next
        theta_obs = math.atan2(float(obs[1]), float(obs[0]))
        assert math.remainder(theta_next - theta_obs, 2 * math.pi) == pytest.approx(0.0, abs=1e-5)


def test_make_shaped_env_torchrl_reward_is_shaped():
    env = make_shaped_env("Pendulum-v1", W=W, state_fn=pend.observation_to_state, beta=2.0,
                          seed=0)
    td = env.rollout(6)
    nxt = td.get("next")
    w0 = W(td.get("state"))
    w1 = W(nxt.get("state"))
    expected = nxt.get("env_reward").squeeze(-1) - 2.0 * (w1 - w0)
    assert torch.allclose(nxt.get("reward").squeeze(-1), expected, atol=1e-5)
    assert not bool(nxt.get("failure").any())  # Pendulum-v1 only truncates


def test_make_shaped_env_gymnasium_reward_is_shaped():
    env = make_shaped_env("Pendulum-v1", W=W, state_fn=pend.observation_to_state, beta=2.0,
                          library="gymnasium", seed=0)
    obs, _ = env.reset(seed=0)
    x0 = pend.observation_to_state(torch.tensor(obs).unsqueeze(0))
    obs, reward, *_, info = env.step(np.array([1.0], dtype=np.float32))
    x1 = pend.observation_to_state(torch.tensor(obs).unsqueeze(0))
    assert reward == pytest.approx(info["env_reward"] - 2.0 * float(W(x1) - W(x0)), abs=1e-5)
    with pytest.raises(ValueError, match="library must be one of"):
        make_shaped_env("Pendulum-v1", W=W, state_fn=pend.observation_to_state, library="sb3")


def test_shipped_network_loads():
    from ndclf.neural import load_dclf
    net = load_dclf(HERE / "checkpoints")
    assert net.metadata["system"] == "pendulum"
    v = net(torch.tensor([[0.0, 0.0], [3.0, 0.0]]))
    assert float(v[0]) < float(v[1])  # upright at rest is lower than hanging down
