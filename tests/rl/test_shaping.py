"""DCLFShaping and its Gymnasium wrapper against the shaping formula on hand-made transitions.

Every kind of transition (running, truncated, success, failure) in both shaping modes and the
three terminal settings, with the expected reward written out independently of the code; the
errors (missing ``terminated``, unknown kinds, non-finite W); keys (``set_keys``); stored data is
never shaped twice.
"""

import math

import gymnasium as gym
import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.envs import TransformedEnv

from ndclf.rl.settings import RLSettings, TerminalWSettings
from ndclf.rl.shaping import DCLFShaping, DCLFShapingWrapper, ShapingError, shaping_term
from toy_env import ToyEnv


class CountingW:
    """W(x) = x₁² + 2·x₂² (any callable works); counts calls."""

    def __init__(self):
        self.calls = 0

    def __call__(self, x):
        self.calls += 1
        return x[:, 0] ** 2 + 2 * x[:, 1] ** 2


def _w(x):
    return float(x[0] ** 2 + 2 * x[1] ** 2)


# rows: running, truncated, success, failure (exit)
KINDS = ["running", "truncated", "success", "failure"]
X = torch.tensor([[1.0, 0.0], [0.5, 0.5], [0.2, -0.1], [2.0, 1.0]])
XN = torch.tensor([[0.8, 0.1], [0.6, 0.4], [0.05, 0.0], [2.5, 1.0]])
R = torch.tensor([[-1.0], [-0.5], [10.0], [-3.0]])
TERMINATED = torch.tensor([[False], [False], [True], [True]])
TRUNCATED = torch.tensor([[False], [True], [False], [False]])
SUCCESS = torch.tensor([[False], [False], [True], [False]])
FAILURE = torch.tensor([[False], [False], [False], [True]])
TERMINALS = {"default": TerminalWSettings(), "success_value": TerminalWSettings(success="value"),
             "failure_bound": TerminalWSettings(failure=20.0)}


def _expected_w_next(kind, wn, terminal):
    """W̄(x') per kind, written out from the documented semantics."""
    if kind == "success":
        return 0.0 if terminal.success == "zero" else wn
    if kind == "failure":
        return wn if terminal.failure == "value" else float(terminal.failure)
    return wn  # running and truncated keep W(x')


def _td(with_w=False, **drop):
    td = TensorDict(state=X.clone(), batch_size=[4])
    if with_w:
        td["W"] = torch.tensor([[_w(x)] for x in X])
    nxt = dict(state=XN.clone(), reward=R.clone(), terminated=TERMINATED.clone(),
               truncated=TRUNCATED.clone(), done=TERMINATED | TRUNCATED, success=SUCCESS.clone(),
               failure=FAILURE.clone(), episode_step=torch.tensor([[3], [7], [2], [5]]))
    for k in drop:
        nxt.pop(k)
    td["next"] = TensorDict(nxt, batch_size=[4])
    return td


@pytest.mark.parametrize("terminal", list(TERMINALS))
@pytest.mark.parametrize("mode", ["difference", "potential"])
@pytest.mark.parametrize("with_w", [False, True])
def test_shaped_reward_matches_formula_for_every_kind(terminal, mode, with_w):
    beta, gamma = 0.7, 0.9
    t_set = TERMINALS[terminal]
    W = CountingW()
    t = DCLFShaping(W, beta=beta, mode=mode, gamma=gamma, terminal_W=t_set)
    td = _td(with_w)
    out = t._step(td, td["next"])
    c = 1.0 if mode == "difference" else gamma
    for i, kind in enumerate(KINDS):
        w, wn = _w(X[i]), _w(XN[i])
        wn_eff = _expected_w_next(kind, wn, t_set)
        expected = R[i].item() - beta * (c * wn_eff - w)
        assert out["reward"][i].item() == pytest.approx(expected, rel=1e-6, abs=1e-6), kind
        assert out["env_reward"][i].item() == R[i].item()
        assert out["shaping"][i].item() == pytest.approx(expected - R[i].item(), abs=1e-6)
        assert out["W"][i].item() == pytest.approx(wn, rel=1e-6)
        assert out["delta_W"][i].item() == pytest.approx(wn_eff - w, abs=1e-6)
    assert W.calls == 1  # one call per batch step (stacked x, x' when W(x) is not cached)


def test_failure_is_never_paid_for_in_the_difference_form():
    # the measured defect: with W(x') = 0 on failures, leaving the box earned +beta * W(x)
    x, xn = torch.tensor([[4.9, 0.0]]), torch.tensor([[5.05, 0.0]])
    td = TensorDict(state=x, batch_size=[1])
    td["next"] = TensorDict(state=xn, reward=torch.tensor([[-100.0]]),
                            terminated=torch.tensor([[True]]), success=torch.tensor([[False]]),
                            failure=torch.tensor([[True]]), batch_size=[1])
    out = DCLFShaping(CountingW(), beta=50.0)._step(td, td["next"])
    # shaping = -50 (W(x') - W(x)) = -50 (5.05² - 4.9²) < 0: failing costs more, not less
    assert out["shaping"].item() == pytest.approx(-50.0 * (5.05 ** 2 - 4.9 ** 2), rel=1e-5)
    assert out["reward"].item() < -100.0


def test_termination_kinds_are_required_and_exclusive():
    t = DCLFShaping(CountingW())
    with pytest.raises(KeyError, match="'terminated'"):
        td = _td(terminated=True)
        t._step(td, td["next"])
    with pytest.raises(ShapingError, match="'success' and 'failure'"):
        td = _td(success=True, failure=True)
        t._step(td, td["next"])
    td = _td()
    td["next", "failure"][2] = True  # the success row is also flagged a failure
    with pytest.raises(ShapingError, match="transition 2 terminated but is both"):
        t._step(td, td["next"])
    td = _td()
    td["next", "failure"][3] = False
    with pytest.raises(ShapingError, match="transition 3 terminated but is neither"):
        t._step(td, td["next"])
    # no termination: the flags are not needed (shaping_term on running transitions only)
    term, delta = shaping_term(torch.zeros(2), torch.ones(2), torch.zeros(2, dtype=torch.bool))
    assert term.tolist() == [-1.0, -1.0]


def test_terminal_settings_are_validated():
    with pytest.raises(ValueError, match="terminal_W.failure: failure must be 'value' or a finite "
                                         "number"):
        DCLFShaping(CountingW(), terminal_W={"failure": -1.0})
    with pytest.raises(ValueError, match=r"terminal_W: unknown key\(s\) 'sucess'; allowed keys: "
                                         r"success, failure"):
        DCLFShaping(CountingW(), terminal_W={"sucess": "zero"})
    with pytest.raises(ValueError, match="terminal_W.success must be one of 'zero', 'value'"):
        RLSettings(terminal_W=TerminalWSettings(success="one")).validate()
    with pytest.raises(ValueError, match="terminal_W must be a mapping"):
        RLSettings(terminal_W="zero").validate()


def test_clipping_bounds_the_shaping_term():
    w = torch.tensor([0.0, 0.0, 5.0])
    wn = torch.tensor([10.0, 0.1, 0.0])
    term, delta = shaping_term(w, wn, torch.zeros(3, dtype=torch.bool), beta=1.0, clip=1.0)
    assert term.tolist() == pytest.approx([-1.0, -0.1, 1.0])
    assert delta.tolist() == pytest.approx([10.0, 0.1, -5.0])
    with pytest.raises(ValueError, match="mode"):
        shaping_term(w, wn, torch.zeros(3), mode="bogus")
    with pytest.raises(ValueError, match="clip"):
        DCLFShaping(CountingW(), clip=0.0)


def test_stored_data_is_not_shaped_twice():
    t = DCLFShaping(CountingW(), beta=0.5)
    td = _td(with_w=True)
    t._step(td, td["next"])
    once = td["next", "reward"].clone()
    assert not torch.equal(once, R)
    t(td)  # forward on stored transitions: shapes env_reward again, same result
    torch.testing.assert_close(td["next", "reward"], once)
    torch.testing.assert_close(td["next", "env_reward"], R)
    plain = _td(with_w=True)
    t(plain)  # unshaped stored data: shaped from its reward
    torch.testing.assert_close(plain["next", "reward"], once)


def test_keys_are_settable_and_described():
    t = DCLFShaping(CountingW())
    assert t.in_keys == ["state", "reward", "terminated", "success", "failure", "W"]
    assert t.out_keys == ["reward", "env_reward", "shaping", "W", "delta_W"]
    t.set_keys(reward="r", terminated="term", state="x", shaping="F")
    assert t.in_keys[:3] == ["x", "r", "term"] and "F" in t.out_keys
    td = _td(with_w=True)
    nxt = td["next"]
    nxt.rename_key_("reward", "r")
    nxt.rename_key_("terminated", "term")
    nxt.rename_key_("state", "x")
    td.rename_key_("state", "x")
    t._step(td, nxt)
    ref = DCLFShaping(CountingW())
    td2 = _td(with_w=True)
    ref._step(td2, td2["next"])
    torch.testing.assert_close(nxt["r"], td2["next", "reward"])
    torch.testing.assert_close(nxt["F"], td2["next", "shaping"])
    with pytest.raises(ValueError, match="'rewrd' is not a key of DCLFShaping; accepted: state"):
        t.set_keys(rewrd="r")
    t.set_keys(reward=None)
    assert t.tensor_keys.reward == "reward"


def test_non_finite_w_raises_naming_the_step_and_state():
    def W(x):
        out = x[:, 0] ** 2
        return torch.where(x[:, 0] > 2.2, torch.full_like(out, math.nan), out)

    t = DCLFShaping(W)
    td = _td(with_w=True)
    with pytest.raises(ShapingError, match=r"W\(x'\) is nan at batch index 3, episode step 5 "
                                           r"\(state \[2.5, 1.0\]\)"):
        t._step(td, td["next"])
    inf_w = DCLFShaping(lambda x: 1.0 / (x[:, 0] - 0.05))  # +inf at the success row's state
    with pytest.raises(ShapingError, match="is inf at batch index 2"):
        td = _td(with_w=True)
        inf_w._step(td, td["next"])
    # in a rollout: the toy env's states start in [-1, 1]; W is NaN beyond |x| > 0.5
    env = TransformedEnv(ToyEnv(num_envs=3, horizon=50),
                         DCLFShaping(lambda x: torch.where(x[:, 0].abs() > 0.5,
                                                           torch.tensor(math.nan), x[:, 0] ** 2)))
    env.set_seed(0)
    with pytest.raises(ShapingError, match=r"(W\(x0\) at reset|W\(x'\)) is nan at batch index"):
        env.rollout(50, break_when_any_done=False)


class _ScriptedGym(gym.Env):
    """Plays back a list of (obs, reward, terminated, truncated, info) steps."""

    observation_space = gym.spaces.Box(-10, 10, (2,))
    action_space = gym.spaces.Box(-1, 1, (2,))

    def __init__(self, x0, steps):
        self.x0, self.steps = np.asarray(x0, np.float32), steps

    def reset(self, seed=None, options=None):
        self.k = 0
        return self.x0.copy(), {}

    def step(self, action):
        obs, r, term, trunc, info = self.steps[self.k]
        self.k += 1
        return np.asarray(obs, np.float32), r, term, trunc, dict(info)


@pytest.mark.parametrize("terminal", list(TERMINALS))
@pytest.mark.parametrize("mode", ["difference", "potential"])
def test_gym_wrapper_matches_formula_for_every_kind(terminal, mode):
    beta, gamma = 0.5, 0.8
    t_set = TERMINALS[terminal]
    c = 1.0 if mode == "difference" else gamma
    for i, kind in enumerate(KINDS):
        info = {"success": kind == "success", "failure": kind == "failure"}
        steps = [(XN[i].tolist(), R[i].item(), kind in ("success", "failure"),
                  kind == "truncated", info)]
        W = CountingW()
        env = DCLFShapingWrapper(_ScriptedGym(X[i].tolist(), steps), W, beta=beta, mode=mode,
                                 gamma=gamma, terminal_W=t_set)
        env.reset()
        _, r, term, trunc, out = env.step(np.zeros(2))
        w, wn = _w(X[i]), _w(XN[i])
        wn_eff = _expected_w_next(kind, wn, t_set)
        expected = R[i].item() - beta * (c * wn_eff - w)
        assert r == pytest.approx(expected, rel=1e-5, abs=1e-5), kind
        assert out["env_reward"] == R[i].item() and out["W"] == pytest.approx(wn, rel=1e-6)
        assert out["delta_W"] == pytest.approx(wn_eff - w, abs=1e-5)
        assert math.isclose(out["shaping"], r - R[i].item(), rel_tol=1e-5, abs_tol=1e-5)
        assert W.calls == 2  # reset + one step


def test_gym_wrapper_kind_from_success_fn_and_errors():
    crash = [([3.0, 0.0], -100.0, True, False, {})]
    with pytest.raises(ShapingError, match="'success' and 'failure'"):
        env = DCLFShapingWrapper(_ScriptedGym([2.0, 0.0], crash), CountingW())
        env.reset()
        env.step(np.zeros(2))
    env = DCLFShapingWrapper(_ScriptedGym([2.0, 0.0], crash), CountingW(), beta=1.0,
                             success_fn=lambda obs, r, info: r > 0)
    env.reset()
    _, r, *_ = env.step(np.zeros(2))
    assert r == pytest.approx(-100.0 - (9.0 - 4.0))  # a failure keeps W(x') = 9
    nan = [([math.nan, 0.0], -1.0, False, False, {})] * 3
    env = DCLFShapingWrapper(_ScriptedGym([0.0, 0.0], nan), CountingW())
    env.reset()
    with pytest.raises(ShapingError, match=r"W\(x'\) is nan at batch index 0, episode step 1"):
        env.step(np.zeros(2))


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
    success = td["next", "success"] & td["next", "terminated"]
    expected = td["next", "env_reward"] - 2.0 * (xn ** 2 * (~success) - x ** 2)
    torch.testing.assert_close(td["next", "reward"], expected)
    # the cached W(x) is exactly W of the pre-step state (also right after partial resets)
    torch.testing.assert_close(td["W"], x ** 2)
    assert bool(td["next", "truncated"].any()) and bool(success.any())


@pytest.mark.parametrize("name", ["dubins", "drone"])
def test_shaped_ndclf_envs_pass_torchrl_spec_check(name):
    from torchrl.envs.utils import check_env_specs

    from ndclf.rl.envs import make_env

    env = TransformedEnv(make_env(name, 3, seed=0), DCLFShaping(lambda x: x.norm(dim=-1)))
    check_env_specs(env)  # raises if the declared keys/shapes differ from the data
    td = env.rollout(5)
    torch.testing.assert_close(td["next", "W"][..., 0], td["next", "state"].norm(dim=-1))


def _toy_dclf():
    from ndclf.neural.dclf import DCLF
    from ndclf.neural.model import SubsystemCLVF
    net = SubsystemCLVF([-2.0], [2.0], [False], scale=3.0, epsilon=0.01, hidden=[16, 16],
                        generator=torch.Generator().manual_seed(0))
    return DCLF([net], [(0,)], 1)


def _fitted_dubins_dclf():
    from pathlib import Path

    from ndclf.neural.dclf import load_dclf
    path = Path(__file__).resolve().parents[2] / "checkpoints" / "dubins"
    if not (path / "dclf.json").is_file():
        pytest.skip("no Dubins checkpoint")
    return load_dclf(path)


@pytest.mark.parametrize("setup", ["toy", "dubins"])
@pytest.mark.parametrize("mode,clip,terminal", [("difference", None, None),
                                                ("potential", None, {"failure": 20.0}),
                                                ("difference", 0.05, {"success": "value"})])
def test_dclf_rollout_rewards_are_bit_identical_to_shaping_term(setup, mode, clip, terminal):
    """The transform's hot path (W(x) carried from the previous step or the reset, terminal
    kinds read only on terminations) gives, bit for bit, what shaping_term gives on W(x) and
    W(x') computed afresh: rewards, terms, ΔW and the carried W, over resets of every kind."""
    from ndclf.rl.envs import make_env

    if setup == "toy":
        W, base, n, steps = _toy_dclf(), ToyEnv(num_envs=8, horizon=12, dt=0.3), 8, 80
    else:
        W, n, steps = _fitted_dubins_dclf(), 5, 80
        base = make_env("dubins", n, seed=0, settings={  # short episodes ending every way
            "dt": 0.5, "max_steps": 12, "start_distance": (1.0, 4.5),
            "start_heading_offset": math.pi})
    env = TransformedEnv(base, DCLFShaping(W, beta=7.0, mode=mode, gamma=0.9, clip=clip,
                                           terminal_W=terminal))
    env.set_seed(0)
    torch.manual_seed(0)
    td = env.rollout(steps, break_when_any_done=False)
    nxt = td["next"]
    for kind in ("truncated", "success", "failure"):
        assert bool(nxt[kind].any()), kind
    for t in range(steps):
        with torch.no_grad():
            w = W(td["state"][:, t]).unsqueeze(-1)  # batch n, as in the env step
            wn = W(nxt["state"][:, t]).unsqueeze(-1)
        term, delta = shaping_term(w, wn, nxt["terminated"][:, t], beta=7.0, mode=mode,
                                   gamma=0.9, clip=clip, success=nxt["success"][:, t],
                                   failure=nxt["failure"][:, t], terminal_W=terminal)
        assert torch.equal(td["W"][:, t], w), t  # the carried W(x), also right after resets
        assert torch.equal(nxt["W"][:, t], wn), t
        assert torch.equal(nxt["delta_W"][:, t], delta), t
        assert torch.equal(nxt["shaping"][:, t], term), t
        assert torch.equal(nxt["reward"][:, t], nxt["env_reward"][:, t] + term), t
