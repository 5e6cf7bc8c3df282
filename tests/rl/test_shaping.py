"""DCLFShaping and its Gymnasium wrapper against the shaping formula on hand-made transitions."""

import math

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs import TransformedEnv

from ndclf.rl.shaping import DCLFShaping, DCLFShapingWrapper, shaping_term
from toy_env import ToyEnv


class CountingW:
    """W(x) = x₁² + 2·x₂² (any callable works); counts calls."""

    def __init__(self):
        self.calls = 0

    def __call__(self, x):
        self.calls += 1
        return x[:, 0] ** 2 + 2 * x[:, 1] ** 2


def _w(x):
    return x[..., 0] ** 2 + 2 * x[..., 1] ** 2


def _transitions():
    x = torch.tensor([[1.0, 0.0], [0.5, 0.5], [0.2, -0.1], [2.0, 1.0]])
    xn = torch.tensor([[0.8, 0.1], [0.6, 0.4], [0.0, 0.0], [2.5, 1.0]])
    r = torch.tensor([[-1.0], [-0.5], [10.0], [-3.0]])
    terminated = torch.tensor([[False], [False], [True], [False]])
    truncated = torch.tensor([[False], [True], [False], [False]])
    return x, xn, r, terminated, truncated


def _td(x, xn, r, terminated, truncated, with_w=False):
    td = TensorDict(state=x, batch_size=[4])
    if with_w:
        td["W"] = _w(x)[:, None]
    td["next"] = TensorDict(state=xn, reward=r, terminated=terminated, truncated=truncated,
                            done=terminated | truncated, batch_size=[4])
    return td


@pytest.mark.parametrize("mode", ["difference", "potential"])
@pytest.mark.parametrize("with_w", [False, True])
def test_shaped_reward_matches_formula(mode, with_w):
    x, xn, r, term, trunc = _transitions()
    beta, gamma = 0.7, 0.9
    W = CountingW()
    t = DCLFShaping(W, beta=beta, mode=mode, gamma=gamma)
    out = t._step(_td(x, xn, r, term, trunc, with_w), _td(x, xn, r, term, trunc)["next"])
    c = 1.0 if mode == "difference" else gamma
    for i in range(4):
        w, wn = _w(x[i]).item(), _w(xn[i]).item()
        wn_eff = 0.0 if term[i] else wn  # truncated row 1 keeps W(x')
        expected = r[i].item() - beta * (c * wn_eff - w)
        assert out["reward"][i].item() == pytest.approx(expected, rel=1e-6, abs=1e-6)
        assert out["env_reward"][i].item() == r[i].item()
        assert out["shaping"][i].item() == pytest.approx(expected - r[i].item(), abs=1e-6)
        assert out["W"][i].item() == pytest.approx(wn, rel=1e-6)
        assert out["delta_W"][i].item() == pytest.approx(wn_eff - w, abs=1e-6)
    assert W.calls == 1  # one call per batch step (stacked x, x' when W(x) is not cached)


def test_clipping_bounds_the_shaping_term():
    w = torch.tensor([0.0, 0.0, 5.0])
    wn = torch.tensor([10.0, 0.1, 0.0])
    term, delta = shaping_term(w, wn, torch.zeros(3, dtype=torch.bool), beta=1.0, clip=1.0)
    assert term.tolist() == pytest.approx([-1.0, -0.1, 1.0])
    assert delta.tolist() == pytest.approx([10.0, 0.1, -5.0])
    with pytest.raises(ValueError, match="mode"):
        shaping_term(w, wn, torch.zeros(3), mode="bogus")
    with pytest.raises(ValueError, match="clip"):
        DCLFShaping(_w, clip=0.0)


def test_rollout_calls_w_once_per_step_and_carries_w():
    calls = []

    def W(x):
        calls.append(x.shape[0])
        return x[:, 0] ** 2

    env = TransformedEnv(ToyEnv(num_envs=5, horizon=7), DCLFShaping(W, beta=2.0))
    env.set_seed(0)
    steps = 23
    td = env.rollout(steps, break_when_any_done=False)
    resets = 1 + int(td["next", "done"][:, :-1].any(0).sum())  # auto-resets inside the rollout
    assert len(calls) == steps + resets
    assert all(c == 5 for c in calls)
    x, xn = td["state"], td["next", "state"]
    term = td["next", "terminated"]
    expected = td["next", "env_reward"] - 2.0 * (xn ** 2 * (~term) - x ** 2)
    torch.testing.assert_close(td["next", "reward"], expected)
    # the cached W(x) is exactly W of the pre-step state (also right after partial resets)
    torch.testing.assert_close(td["W"], x ** 2)
    assert bool(td["next", "truncated"].any())


class _GymToy:
    """Minimal gymnasium env: state (2,), x' = x + a; terminates when ‖x'‖ < 0.1."""

    def __init__(self):
        import gymnasium as gym
        import numpy as np
        self.np = np
        self.observation_space = gym.spaces.Box(-10, 10, (2,))
        self.action_space = gym.spaces.Box(-1, 1, (2,))
        self.metadata, self.render_mode, self.spec = {}, None, None
        self.x = None

    def reset(self, seed=None, options=None):
        self.x = self.np.array([1.0, 0.5], dtype=self.np.float32)
        return self.x.copy(), {}

    def step(self, a):
        self.x = self.x + self.np.asarray(a, dtype=self.np.float32)
        done = bool(self.np.linalg.norm(self.x) < 0.1)
        return self.x.copy(), -1.0, done, False, {}


def test_gym_wrapper_matches_formula():
    import gymnasium as gym

    class Toy(_GymToy, gym.Env):
        pass

    W = CountingW()
    env = DCLFShapingWrapper(Toy(), W, beta=0.5, mode="potential", gamma=0.8)
    obs, _ = env.reset()
    assert W.calls == 1
    w = _w(torch.tensor(obs)).item()
    obs2, r, term, trunc, info = env.step([-0.5, 0.0])
    wn = _w(torch.tensor(obs2)).item()
    assert not term and W.calls == 2
    assert r == pytest.approx(-1.0 - 0.5 * (0.8 * wn - w), rel=1e-6)
    assert info["env_reward"] == -1.0 and info["W"] == pytest.approx(wn)
    obs3, r, term, trunc, info = env.step([-0.5, -0.5])  # lands on the origin: terminated
    assert term and info["delta_W"] == pytest.approx(-wn)
    assert r == pytest.approx(-1.0 + 0.5 * wn, rel=1e-6)
    assert math.isclose(info["shaping"], r + 1.0, rel_tol=1e-6)


@pytest.mark.parametrize("name", ["dubins", "drone"])
def test_shaped_ndclf_envs_pass_torchrl_spec_check(name):
    from torchrl.envs.utils import check_env_specs

    from ndclf.rl.envs import make_env

    env = TransformedEnv(make_env(name, 3, seed=0), DCLFShaping(lambda x: x.norm(dim=-1)))
    check_env_specs(env)  # raises if the declared keys/shapes differ from the data
    td = env.rollout(5)
    torch.testing.assert_close(td["next", "W"][..., 0], td["next", "state"].norm(dim=-1))
