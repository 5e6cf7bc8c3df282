"""Batched TorchRL envs: dynamics against closed forms and an independent RK4, MDP semantics,
auto-reset, seeding, settings validation and feasibility of the default tasks."""

import math

import numpy as np
import pytest
import scipy.linalg
import torch
from torchrl.envs import check_env_specs

from functools import partial

from ndclf.rl.envs import make_env
from ndclf.systems.drone import DroneEnvSettings
from ndclf.systems.dubins import DubinsEnvSettings
from ndclf.systems.integration import action_to_control, control_to_action

dubins_env = partial(make_env, "dubins")  # the batched envs of the two built-in tasks
drone_env = partial(make_env, "drone")

torch.set_num_threads(1)


def _rk4_reference(system, x, u, dt):
    """Textbook RK4 in float64 on ``system.dynamics`` (independent of ndclf.rl.envs)."""
    x, u = x.double(), u.double()
    f = system.dynamics
    k1 = f(x, u)
    k2 = f(x + dt / 2 * k1, u)
    k3 = f(x + dt / 2 * k2, u)
    k4 = f(x + dt * k3, u)
    return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def _physical(system, action):
    lo, hi = system.control_lo, system.control_hi
    return lo + (action.double() + 1) / 2 * (hi - lo)


def _step_from(env, state, action, steps=None):
    td = env.reset()
    td["state"] = state.float()
    if steps is not None:
        td["episode_step"] = steps
    td["action"] = action.float()
    return env.step(td)["next"]


@pytest.mark.parametrize("name", ["dubins", "drone"])
def test_specs_shapes_and_dtypes(name):
    env = make_env(name, 7, seed=0)
    check_env_specs(env)
    td = env.rollout(5)
    n, m = env.system.state_dim, env.system.control_dim
    obs_dim = {"dubins": 4, "drone": 10}[name]
    assert td.batch_size == torch.Size([7, 5])
    nxt = td["next"]
    assert nxt["state"].shape == (7, 5, n) and nxt["state"].dtype == torch.float32
    assert nxt["observation"].shape == (7, 5, obs_dim) and nxt["observation"].dtype == torch.float32
    assert td["action"].shape == (7, 5, m)
    for key in ("success", "done", "terminated", "truncated"):
        assert nxt[key].shape == (7, 5, 1) and nxt[key].dtype == torch.bool, key
    assert nxt["reward"].shape == (7, 5, 1) and nxt["reward"].dtype == torch.float32
    assert nxt["distance"].shape == (7, 5, 1)
    assert torch.equal(nxt["episode_step"][:, :, 0], torch.arange(1, 6).expand(7, 5))
    assert env.action_spec.space.low.min() == -1 and env.action_spec.space.high.max() == 1


@pytest.mark.parametrize("name", ["dubins", "drone"])
def test_step_equals_independent_rk4_of_the_model(name):
    env = make_env(name, 64, seed=1)
    g = torch.Generator().manual_seed(3)
    system = env.system
    x = system.sample_states(64, generator=g) * 0.5  # well inside the box
    a = 2 * torch.rand(64, system.control_dim, generator=g, dtype=torch.float64) - 1
    nxt = _step_from(env, x, a)
    ref = _rk4_reference(system, x.float().double(), _physical(system, a.float()), 0.01)
    ref = system.wrap(ref)
    assert torch.allclose(nxt["state"].double(), ref, atol=2e-5, rtol=1e-5)
    assert torch.allclose(nxt["observation"], env.task.observation(nxt["state"]))


def test_dubins_matches_closed_form_arc():
    """Constant turn rate u: θ = θ₀ + ut, p = p₀ + (v/u)(sin θ − sin θ₀, cos θ₀ − cos θ)."""
    env = dubins_env(3, seed=0)
    x0 = torch.tensor([[0.5, -1.0, 0.3], [1.0, 1.0, -2.0], [-1.5, 0.2, 3.0]])
    a = torch.tensor([[1.0], [-0.5], [0.25]])
    u = a[:, 0].double() * math.pi / 4
    td = env.reset()
    td["state"] = x0
    for _ in range(100):
        td["action"] = a
        td = env.step(td)["next"]
    t = 1.0
    th0 = x0[:, 2].double()
    th = th0 + u * t
    px = x0[:, 0].double() + (torch.sin(th) - torch.sin(th0)) / u
    py = x0[:, 1].double() + (torch.cos(th0) - torch.cos(th)) / u
    got = td["state"].double()
    assert torch.allclose(got[:, 0], px, atol=1e-4) and torch.allclose(got[:, 1], py, atol=1e-4)
    wrapped = torch.remainder(th + math.pi, 2 * math.pi) - math.pi
    assert torch.allclose(got[:, 2], wrapped, atol=1e-4)
    assert ((got[:, 2] >= -math.pi) & (got[:, 2] < math.pi)).all()


def test_batch_copies_are_independent():
    big = drone_env(16, seed=0)
    g = torch.Generator().manual_seed(5)
    x = big.system.sample_states(16, generator=g) * 0.3
    a = 2 * torch.rand(16, 3, generator=g) - 1
    out = _step_from(big, x, a)["state"]
    for i in (0, 7, 15):
        one = _step_from(drone_env(1, seed=0), x[i:i + 1], a[i:i + 1])["state"]
        assert torch.allclose(one[0], out[i], atol=1e-6)


def test_action_map_is_affine_onto_the_control_box():
    lo, hi = torch.tensor([0.0, -2.0]), torch.tensor([1.0, 6.0])
    a = torch.tensor([[-1.0, -1.0], [1.0, 1.0], [0.0, 0.0], [3.0, -7.0]])
    u = action_to_control(a, lo, hi)
    assert torch.allclose(u, torch.tensor([[0.0, -2.0], [1.0, 6.0], [0.5, 2.0], [1.0, -2.0]]))
    assert torch.allclose(control_to_action(u[:3], lo, hi), a[:3])


def test_reward_is_minus_scaled_cost_at_the_pre_step_state():
    env = dubins_env(2, DubinsEnvSettings(cost_scale=0.7), seed=0)
    x = torch.tensor([[1.0, 2.0, 0.1], [-3.0, 0.5, 2.0]])
    nxt = _step_from(env, x, torch.zeros(2, 1))
    expect = -0.7 * torch.linalg.vector_norm(x[:, :2], dim=-1)
    assert torch.allclose(nxt["reward"][:, 0], expect)
    assert not nxt["done"].any()
    denv = drone_env(1, DroneEnvSettings(cost_scale=0.3), seed=0)
    xd = torch.tensor([[0.5, -0.5, 2.0, 0.1, 0.0, -0.2, 0.05, 0.0, 0.3, 0.0]])
    nd = _step_from(denv, xd, torch.zeros(1, 3))
    assert torch.allclose(nd["reward"][0, 0], -0.3 * torch.linalg.vector_norm(xd))
    w = (1, 1, 1, 0, 0, 0, 0, 0, 0, 0)
    weighted = drone_env(1, DroneEnvSettings(cost_scale=0.3, cost_weights=w), seed=0)
    nw = _step_from(weighted, xd, torch.zeros(1, 3))
    assert torch.allclose(nw["reward"][0, 0], torch.tensor(-0.3 * math.sqrt(0.25 + 0.25 + 4.0)))


def test_success_terminates_with_bonus():
    env = dubins_env(2, DubinsEnvSettings(success_bonus=5.0), seed=0)
    # 0.205 m from the goal, heading straight at it: inside the 0.2 m ball after one step.
    x = torch.tensor([[0.205, 0.0, -math.pi], [1.5, 0.0, 0.0]])
    nxt = _step_from(env, x, torch.zeros(2, 1))
    assert nxt["success"][:, 0].tolist() == [True, False]
    assert nxt["terminated"][:, 0].tolist() == [True, False]
    assert nxt["done"][:, 0].tolist() == [True, False]
    assert not nxt["truncated"].any()
    assert torch.isclose(nxt["reward"][0, 0], torch.tensor(-0.5 * 0.205 + 5.0))
    assert nxt["distance"][0, 0] <= 0.2


def test_leaving_the_box_terminates_with_a_penalty_above_the_avoided_cost():
    env = dubins_env(1, seed=0)
    x = torch.tensor([[4.999, 0.0, 0.0]])
    nxt = _step_from(env, x, torch.zeros(1, 1))
    assert nxt["terminated"].item() and not nxt["truncated"].item() and not nxt["success"].item()
    penalty = -nxt["reward"].item() - 0.5 * 4.999
    # Independent bound: the largest scaled cost over sampled box states, for a whole episode.
    g = torch.Generator().manual_seed(0)
    box = env.system.sample_states(20000, generator=g)
    worst = 0.5 * torch.linalg.vector_norm(box[:, :2], dim=-1).max().item()
    assert penalty >= worst * env.settings.max_steps
    assert penalty == pytest.approx(0.5 * math.hypot(5, 5) * 300, rel=1e-5)

    denv = drone_env(1, seed=0)
    xd = torch.zeros(1, 10)
    xd[0, 2], xd[0, 5] = 3.99, 2.9  # climbing out of z <= 4
    nd = _step_from(denv, xd, torch.zeros(1, 3))
    assert nd["terminated"].item() and not nd["success"].item()
    box = denv.system.sample_states(20000, generator=g)
    worst = 0.5 * torch.linalg.vector_norm(box, dim=-1).max().item()
    assert -nd["reward"].item() >= worst * denv.settings.max_steps


def test_horizon_truncates_without_terminating():
    env = dubins_env(2, DubinsEnvSettings(max_steps=50), seed=0)
    td = env.reset()
    td["state"] = torch.tensor([[3.0, 0.0, math.pi / 2], [2.0, 2.0, 0.0]])  # circles, far away
    for k in range(50):
        td["action"] = torch.ones(2, 1)
        nxt = env.step(td)["next"]
        assert bool(nxt["truncated"].all()) == (k == 49)
        assert not nxt["terminated"].any()
        assert torch.equal(nxt["done"], nxt["truncated"])
        td = nxt


def test_partial_reset_only_restarts_flagged_copies():
    env = drone_env(4, seed=0)
    td = env.rollout(3, auto_reset=True)[:, -1]["next"].clone()
    before = td["state"].clone()
    td["_reset"] = torch.tensor([[True], [False], [True], [False]])
    out = env.reset(td)
    assert torch.equal(out["state"][[1, 3]], before[[1, 3]])
    assert torch.equal(out["episode_step"][:, 0], torch.tensor([0, 3, 0, 3]))
    fresh = out["state"][[0, 2]]
    assert (fresh[:, 3:] == 0).all() and ((fresh[:, 2] >= 1.5) & (fresh[:, 2] <= 3.0)).all()


def test_rollout_and_collector_auto_reset_done_copies():
    from torchrl.collectors import Collector

    env = dubins_env(4, DubinsEnvSettings(max_steps=20), seed=0)
    td = env.rollout(65, break_when_any_done=False)
    steps = td["next", "episode_step"][..., 0]
    assert steps.max() == 20 and steps.min() >= 1
    done = td["next", "done"][..., 0]
    # after every done the copy restarts: the next step is step 1 of a new episode
    after = steps[:, 1:][done[:, :-1]]
    assert after.numel() > 0 and (after == 1).all()

    env = dubins_env(4, DubinsEnvSettings(max_steps=20), seed=0)
    collector = Collector(env, policy=None, frames_per_batch=4 * 30, total_frames=4 * 60)
    seen = 0
    for batch in collector:
        s = batch["next", "episode_step"]
        assert s.max() <= 20 and s.min() >= 1
        seen += int(batch["next", "done"].sum())
    collector.shutdown()
    assert seen >= 8


def test_same_seed_same_rollout():
    torch.manual_seed(0)
    r1 = drone_env(8, seed=42).rollout(30, break_when_any_done=False)
    torch.manual_seed(0)
    r2 = drone_env(8, seed=42).rollout(30, break_when_any_done=False)
    torch.manual_seed(0)
    r3 = drone_env(8, seed=43).rollout(30, break_when_any_done=False)
    assert torch.equal(r1["next", "state"], r2["next", "state"])
    assert torch.equal(r1["action"], r2["action"])
    assert not torch.equal(r1["state"][:, 0], r3["state"][:, 0])


def test_start_distributions_are_as_documented():
    s = DubinsEnvSettings()
    x = dubins_env(5000, s, seed=0).reset()["state"].double()
    d = torch.linalg.vector_norm(x[:, :2], dim=-1)
    assert d.min() >= 1.0 - 1e-6 and d.max() <= 2.0 + 1e-6
    bearing = torch.atan2(-x[:, 1], -x[:, 0])
    off = torch.remainder(x[:, 2] - bearing + math.pi, 2 * math.pi) - math.pi
    assert off.abs().max() <= math.pi / 8 + 1e-5 and off.abs().max() > math.pi / 8 * 0.95
    assert ((x[:, 2] >= -math.pi) & (x[:, 2] < math.pi)).all()
    xd = drone_env(5000, seed=0).reset()["state"]
    assert (xd[:, 3:] == 0).all() and xd[:, :2].abs().max() <= 1.0
    assert xd[:, 2].min() >= 1.5 and xd[:, 2].max() <= 3.0


def test_dubins_goal_reachable_within_horizon_from_every_start():
    """Turn toward the goal at the full rate, then straight: an upper bound on the minimum time."""
    env = dubins_env(3000, seed=7)
    td = env.reset()
    # add the hardest corners of the start set: nearest start, largest heading offset
    for i, sign in enumerate((1.0, -1.0)):
        td["state"][i] = torch.tensor([1.0, 0.0, math.pi + sign * math.pi / 8])
    reached = torch.zeros(3000, dtype=torch.bool)
    for _ in range(env.settings.max_steps):
        x = td["state"]
        err = torch.remainder(torch.atan2(-x[:, 1], -x[:, 0]) - x[:, 2] + math.pi,
                              2 * math.pi) - math.pi
        td["action"] = (err / 0.05).clamp(-1, 1).unsqueeze(-1)  # saturated => full turn rate
        nxt = env.step(td)["next"]
        reached |= nxt["success"][:, 0] & ~nxt["truncated"][:, 0]
        td = nxt
    assert reached.all(), f"{int((~reached).sum())} starts missed the goal"


def _lqr(A, B, Q, R):
    P = scipy.linalg.solve_continuous_are(A, B, Q, R)
    return torch.tensor(np.linalg.solve(R, B.T @ P), dtype=torch.float32)


def test_drone_landing_reachable_within_horizon_from_every_start():
    """A saturated LQR on the linearized subsystems lands from the corners and random starts."""
    g, kt, p0, p1, q0 = 9.81, 1.1, 10.0, 8.0, 10.0
    K = _lqr(np.array([[0, 1, 0, 0], [0, 0, g, 0], [0, 0, -p1, 1], [0, 0, -p0, 0.0]]),
             np.array([[0], [0], [0], [q0]]), np.diag([10.0, 4, 1, 0.1]), np.array([[50.0]]))
    Kz = _lqr(np.array([[0, 1], [0, 0.0]]), np.array([[0], [kt]]), np.diag([10.0, 8]),
              np.array([[1.0]]))
    env = drone_env(500, seed=3)
    td = env.reset()
    corners = torch.tensor([[sx, sy, z] for sx in (-1, 1) for sy in (-1, 1) for z in (1.5, 3.0)])
    td["state"][:8, :3] = corners
    lo, hi = env.system.control_lo.float(), env.system.control_hi.float()
    reached = torch.zeros(500, dtype=torch.bool)
    failed = torch.zeros(500, dtype=torch.bool)
    for _ in range(env.settings.max_steps):
        x = td["state"]
        u = torch.cat([-(x[:, [0, 3, 6, 8]] @ K.T), -(x[:, [1, 4, 7, 9]] @ K.T),
                       g / kt - x[:, [2, 5]] @ Kz.T], -1)
        td["action"] = control_to_action(torch.maximum(torch.minimum(u, hi), lo), lo, hi)
        nxt = env.step(td)["next"]
        fresh = ~reached & ~failed
        reached |= fresh & nxt["success"][:, 0]
        failed |= fresh & (nxt["terminated"][:, 0] & ~nxt["success"][:, 0])
        td = nxt
    assert not failed.any() and reached.all()


def test_settings_validation_names_the_field():
    with pytest.raises(ValueError, match="goal_radius"):
        DubinsEnvSettings(goal_radius=-1.0).validate()
    with pytest.raises(ValueError, match="start_distance"):
        DubinsEnvSettings(start_distance=(2.0, 1.0)).validate()
    with pytest.raises(ValueError, match="max_steps"):
        DroneEnvSettings(max_steps=0).validate()
    with pytest.raises(ValueError, match="velocity_tolerance"):
        DroneEnvSettings(velocity_tolerance=0.0).validate()
    for bad in ([1.0] * 9, [0.0] * 10, [1.0] * 9 + [-1.0], [1.0] * 9 + [math.nan], "position"):
        with pytest.raises(ValueError, match="cost_weights must be None or 10 finite"):
            DroneEnvSettings(cost_weights=bad).validate()
    with pytest.raises(ValueError, match=r"'goal_radiuss'.*allowed keys: dt, max_steps"):
        make_env("dubins", 2, {"goal_radiuss": 0.3})
    with pytest.raises(ValueError, match="allowed: 'dubins', 'lunar_lander', 'drone'"):
        make_env("cartpole", 2)
    with pytest.raises(ValueError, match="num_envs"):
        make_env("dubins", 0)
    env = make_env("dubins", 2, {"goal_radius": 0.3, "start_distance": [1.0, 1.5]})
    assert env.settings.goal_radius == 0.3 and env.settings.start_distance == (1.0, 1.5)


def test_lunar_lander_state_and_success_follow_the_env():
    """Recorded episodes (fixed seed): Gymnasium's heuristic pilot lands (+100, at rest on the
    pad), engines off crashes (-100). success/failure are true only on the terminating step."""
    from gymnasium.envs.box2d.lunar_lander import heuristic

    from ndclf.rl.lunar_lander_env import landed
    from ndclf.systems.lunar_lander import LunarLanderEnvSettings
    from ndclf.systems.lunar_lander import observation_to_state

    env = make_env("lunar_lander", 1, seed=0)
    check_env_specs(env)
    gym_env = env.base_env._env
    outcomes = []
    for policy in ("heuristic", "heuristic", "engines_off"):
        td = env.reset()
        assert not td["success"].item() and not td["failure"].item()
        touched_down_before_end = False
        for _ in range(1000):
            if policy == "heuristic":
                a = torch.as_tensor(heuristic(gym_env, td["observation"].numpy()),
                                    dtype=torch.float32)
            else:
                a = torch.tensor([-1.0, 0.0])
            td["action"] = a
            nxt = env.step(td)["next"]
            ref = observation_to_state(nxt["observation"].double())
            assert nxt["state"].dtype == torch.float32
            assert torch.allclose(nxt["state"].double(), ref, atol=1e-5)
            assert torch.isclose(nxt["distance"][0].double(), ref[:2].norm(), atol=1e-5)
            if nxt["done"].item():
                break
            assert not nxt["success"].item() and not nxt["failure"].item()
            touched_down_before_end |= bool(landed(nxt["observation"], nxt["state"],
                                                   LunarLanderEnvSettings()).item())
            td = nxt
        outcomes.append((nxt["terminated"].item(), nxt["reward"].item(), nxt["success"].item(),
                         nxt["failure"].item(), touched_down_before_end))
    # the landings touch down (the old "landed at some step" criterion) before they come to rest
    assert outcomes == [(True, 100.0, True, False, True), (True, 100.0, True, False, True),
                        (True, -100.0, False, True, False)]


def test_lunar_lander_touch_down_then_crash_is_a_failure():
    """Hand-made steps: a lander on the pad, legs down, slow (the old success criterion) is a
    success only on the env's +100 at-rest termination."""
    from ndclf.rl.lunar_lander_env import landed, termination_kind
    from ndclf.systems.lunar_lander import LunarLanderEnvSettings

    s = LunarLanderEnvSettings()
    # observations: (x, y, vx, vy, θ, ω, leg1, leg2) in Gymnasium's scaled units
    obs = torch.tensor([[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0]] * 4
                       + [[0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0]])
    from ndclf.systems.lunar_lander import observation_to_state
    state = observation_to_state(obs).float()
    reward = torch.tensor([[2.0], [-100.0], [100.0], [5.0], [100.0]])
    terminated = torch.tensor([[False], [True], [True], [False], [True]])
    assert landed(obs, state, s)[:4].all()  # touched down in rows 0-3
    success, failure = termination_kind(obs, state, reward, terminated, s)
    # touched down, running | tipped over: crash | at rest on the pad | running | at rest off pad
    assert success[:, 0].tolist() == [False, False, True, False, False]
    assert failure[:, 0].tolist() == [False, True, False, False, True]
    assert not (success & failure).any() and ((success | failure) == terminated).all()


def test_lunar_lander_batched_and_settings():
    env = make_env("lunar_lander", 3, {"max_steps": 10}, seed=1)
    td = env.rollout(12, break_when_any_done=False)
    assert td["next", "state"].shape == (3, 12, 6) and td["next", "success"].shape == (3, 12, 1)
    assert td["next", "truncated"][:, 9].all() and not td["next", "truncated"][:, :9].any()
    a = make_env("lunar_lander", 1, seed=3).rollout(20)
    b = make_env("lunar_lander", 1, seed=3).reset()
    c = make_env("lunar_lander", 1, seed=4).reset()
    assert torch.equal(a[0]["state"], b["state"]) and not torch.equal(b["state"], c["state"])
    with pytest.raises(ValueError, match="success_speed"):
        make_env("lunar_lander", 1, {"success_speed": -1.0})
    with pytest.raises(ValueError, match="'wind'.*allowed keys"):
        make_env("lunar_lander", 1, {"wind": True})


def test_bench_env_writes_consistent_figures(tmp_path, capsys):
    import argparse
    import json

    from ndclf.bench import env as bench

    parser = argparse.ArgumentParser()
    bench.add_arguments(parser)
    path = tmp_path / "env.json"
    args = parser.parse_args(["--batch", "8", "--steps", "3", "--gym-steps", "5", "--repeats", "1",
                              "--envs", "dubins", "--json", str(path)])
    assert bench.main(args) == 0
    data = json.loads(path.read_text())
    row = data["envs"]["dubins"]
    rates, ratios = row["state_steps_per_s"], row["ratio_to_gym_single"]
    assert set(rates) == {"gym_single", "numpy_single", "raw_step", "env_step", "collector_step"}
    assert all(v > 0 for v in rates.values())
    for key, ratio in ratios.items():
        assert ratio == pytest.approx(rates[key] / rates["gym_single"])
    for key, ratio in row["ratio_to_numpy_single"].items():
        assert ratio == pytest.approx(rates[key] / rates["numpy_single"])
    assert set(data["provenance"]) == {"code", "versions", "cpu", "threads",
                                       "torch_determinism"}  # issue 38: bench JSON too
    assert set(ratios) == set(row["ratio_to_numpy_single"]) == {"raw_step", "env_step",
                                                               "collector_step"}
    assert row["rate_target_met"] == (rates["env_step"] >= 1e6)
    assert row["ratio_target_met"] == (rates["env_step"] >= 10 * rates["numpy_single"])
    assert "dubins" in capsys.readouterr().out


def test_wrap_periodic_stays_in_the_half_open_interval():
    from ndclf.systems.integration import wrap_periodic

    lo = torch.tensor([0.0, -math.pi, 0.0])
    hi = torch.tensor([1.0, math.pi, 2 * math.pi])
    periodic = torch.tensor([False, True, True])
    # -1e-30 on [0, 2π): float32 remainder rounds it up to exactly 2π, which must map to 0
    x = torch.tensor([[5.0, -math.pi - 1e-6, -1e-30], [5.0, math.pi, 2 * math.pi],
                      [-2.0, 3 * math.pi + 0.5, -7.0], [0.5, -1e-30, 13.0]])
    w = wrap_periodic(x, periodic, lo, hi)
    assert torch.equal(w[:, 0], x[:, 0])  # non-periodic untouched
    assert ((w[:, 1:] >= lo[1:]) & (w[:, 1:] < hi[1:])).all()
    assert torch.allclose(torch.sin(w[:, 1:]), torch.sin(x[:, 1:]), atol=1e-5)
    assert torch.allclose(torch.cos(w[:, 1:]), torch.cos(x[:, 1:]), atol=1e-5)


@pytest.mark.parametrize("env_cls", [dubins_env, drone_env])
def test_out_of_bounds_is_the_state_box_on_non_periodic_axes(env_cls):
    task = env_cls(1, seed=0).task
    system = task.system
    lo, hi = system.state_lo.float(), system.state_hi.float()
    inside = 0.5 * (lo + hi)
    assert not task.out_of_bounds(inside.unsqueeze(0)).item()
    for i in range(system.state_dim):
        for edge, step in ((lo[i], -1e-3), (hi[i], 1e-3)):
            x = inside.clone()
            x[i] = edge - step  # just inside
            assert not task.out_of_bounds(x.unsqueeze(0)).item()
            x[i] = edge + step  # just outside
            assert task.out_of_bounds(x.unsqueeze(0)).item() == (not system.periodic[i]), i


def test_env_settings_lookup_for_config_validation():
    from ndclf.rl.envs import env_definition, make_env_settings
    from ndclf.systems.lunar_lander import LunarLanderEnvSettings

    assert env_definition("drone").env_settings is DroneEnvSettings
    assert env_definition("lunar_lander").env_settings is LunarLanderEnvSettings
    s = make_env_settings("dubins", {"max_steps": 100})
    assert isinstance(s, DubinsEnvSettings) and s.max_steps == 100
    assert make_env_settings("lunar_lander", {"max_steps": 50}).max_steps == 50
    with pytest.raises(ValueError, match=r"rl\.env: unknown key\(s\) 'speed'"):
        make_env_settings("dubins", {"speed": 2.0})
    with pytest.raises(ValueError, match="allowed: 'dubins'"):
        env_definition("pendulum")
