"""Gymnasium versions: registration, env checker, equality with the batched TorchRL envs."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

import ndclf.rl.gym_envs  # noqa: F401  (registers the ids)
from ndclf.rl.envs import make_env

torch.set_num_threads(1)

IDS = ["ndclf/Dubins-v0", "ndclf/Drone-v0"]


@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_env_checker_passes_without_warnings(env_id):
    env = gym.make(env_id)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=True)
    gym_warnings = [w for w in caught if "gymnasium" in str(w.filename)]
    assert not gym_warnings, [str(w.message) for w in gym_warnings]
    assert env.spec.max_episode_steps is None  # the env truncates itself


@pytest.mark.parametrize("env_id,name", [(IDS[0], "dubins"), (IDS[1], "drone")])
def test_gym_env_follows_the_batched_env_step_for_step(env_id, name):
    genv = gym.make(env_id, settings={"max_steps": 120}).unwrapped
    tenv = make_env(name, 1, {"max_steps": 120}, seed=0)
    obs, info = genv.reset(seed=11)
    td = tenv.reset()
    td["state"] = torch.as_tensor(info["state"]).unsqueeze(0)
    rng = np.random.default_rng(0)
    for k in range(120):
        a = rng.uniform(-1, 1, genv.action_space.shape).astype(np.float32)
        obs, reward, terminated, truncated, info = genv.step(a)
        td["action"] = torch.as_tensor(a).unsqueeze(0)
        nxt = tenv.step(td)["next"]
        np.testing.assert_allclose(obs, nxt["observation"][0].numpy(), atol=1e-6)
        np.testing.assert_allclose(info["state"], nxt["state"][0].numpy(), atol=1e-6)
        assert reward == pytest.approx(nxt["reward"].item(), rel=1e-6, abs=1e-6)
        assert terminated == nxt["terminated"].item() and truncated == nxt["truncated"].item()
        assert info["success"] == nxt["success"].item()
        assert info["distance"] == pytest.approx(nxt["distance"].item(), abs=1e-6)
        if terminated or truncated:
            break
        td = nxt
    assert terminated or (truncated and k == 119)


@pytest.mark.parametrize("env_id", IDS)
def test_seeding_and_truncation(env_id):
    env = gym.make(env_id, settings={"max_steps": 15})
    o1, _ = env.reset(seed=5)
    o2, _ = env.reset(seed=5)
    o3, _ = env.reset(seed=6)
    np.testing.assert_array_equal(o1, o2)
    assert not np.array_equal(o1, o3)
    assert env.observation_space.contains(o1)
    env.reset(seed=5)
    zero = np.zeros(env.action_space.shape, np.float32)
    ends = []
    for _ in range(15):
        _, _, terminated, truncated, info = env.step(zero)
        ends.append((terminated, truncated))
        if terminated or truncated:
            break
    # starts are >= 1 m from the goal (drone: >= 1.5 m up): 15 steps cannot end otherwise
    assert ends == [(False, False)] * 14 + [(False, True)]
    assert set(info) == {"state", "success", "failure", "distance"}
    assert not info["success"] and not info["failure"]


def test_bad_settings_raise_naming_the_key():
    with pytest.raises(ValueError, match="'horizon'.*allowed keys"):
        gym.make("ndclf/Drone-v0", settings={"horizon": 3})
    with pytest.raises(ValueError, match="goal_radius"):
        gym.make("ndclf/Dubins-v0", settings={"goal_radius": 0.0})
