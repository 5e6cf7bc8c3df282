"""Lunar Lander: observation and action maps, and the identification pipeline."""

import argparse
import json
import math

import numpy as np
import pytest
import torch

from ndclf.systems import lunar_lander
from ndclf.systems.identification import (collect_lunar_lander_rollouts, fit_lunar_lander,
                                          fit_lunar_lander_with_errors, one_step_errors,
                                          semi_implicit_step, simulate_transitions, throttle_gains)
from ndclf.systems.lunar_lander import (BOX2D_COM_OFFSET, DT, HELIPAD_Y, IDENTIFIED_PARAMS,
                                        LEG_DOWN, PHYSICS_PARAMS, SCALE, WORLD_W,
                                        LunarLanderParams, action_to_control, control_to_action,
                                        observation_to_state, paper_parameters,
                                        state_to_observation)

torch.set_num_threads(1)


def test_observation_roundtrip_numpy_and_torch():
    rng = np.random.default_rng(0)
    obs = rng.uniform(-1.5, 1.5, size=(7, 3, 8))
    state = observation_to_state(obs)
    assert state.shape == (7, 3, 6)
    np.testing.assert_allclose(state_to_observation(state), obs[..., :6], atol=1e-12)
    t = torch.as_tensor(obs, dtype=torch.float64)
    torch.testing.assert_close(observation_to_state(t), torch.as_tensor(state))
    torch.testing.assert_close(state_to_observation(observation_to_state(t)), t[..., :6])
    # Level lander: the scale factors are the documented ones (x = 10 o0, vx = 5 o2, ...).
    level = np.array([0.1, 0.3, 0.2, -0.4, 0.0, 0.4])
    np.testing.assert_allclose(observation_to_state(level),
                               [1.0, 2.0, 1.0, -3.0, 0.0, 1.0], atol=1e-12)
    with pytest.raises(ValueError, match=r"obs must have shape \(\.\.\., 6 or 8\)"):
        observation_to_state(np.zeros((2, 5)))


def test_observation_matches_box2d_body():
    """The state from the observation equals the Box2D body's centre of mass, read directly."""
    import gymnasium as gym

    env = gym.make("LunarLanderContinuous-v3")
    obs, _ = env.reset(seed=3)
    rng = np.random.default_rng(3)
    try:
        for _ in range(40):
            obs, *_ = env.step(rng.uniform(-1, 1, size=2).astype(np.float32))
            body = env.unwrapped.lander
            c, v = body.worldCenter, body.linearVelocity
            rest_height = HELIPAD_Y + LEG_DOWN / SCALE + BOX2D_COM_OFFSET
            want = [c.x - WORLD_W / 2, c.y - rest_height, v.x, v.y, body.angle,
                    body.angularVelocity]
            np.testing.assert_allclose(observation_to_state(obs), want, rtol=1e-5, atol=1e-5)
    finally:
        env.close()
    assert body.localCenter.y == pytest.approx(BOX2D_COM_OFFSET, rel=1e-6)


def test_action_to_control_closed_form():
    actions = np.array([[-0.3, 0.4], [0.0, -0.5], [0.5, -0.75], [2.0, 0.6], [1e-3, -3.0]])
    want = np.array([[0.0, 0.0], [0.0, 0.0], [0.75, -0.75], [1.0, 0.6], [0.5005, -1.0]])
    np.testing.assert_allclose(action_to_control(actions), want)
    torch.testing.assert_close(action_to_control(torch.as_tensor(actions)), torch.as_tensor(want))


def test_control_to_action_inverts_on_realisable_set_and_rounds_dead_zones():
    u = np.array([[0.0, 0.0], [0.5, 0.5], [0.7, -0.9], [1.0, -0.5], [0.6, 1.0]])
    np.testing.assert_allclose(action_to_control(control_to_action(u)), u, atol=1e-5)
    # Float32, as an env receives it, keeps the engines on at the thresholds.
    a32 = control_to_action(u).astype(np.float32)
    np.testing.assert_allclose(action_to_control(a32.astype(np.float64)), u, atol=1e-5)
    dead = np.array([[0.2, 0.2], [0.3, -0.3], [0.49, 0.26], [0.1, -0.1]])
    np.testing.assert_allclose(action_to_control(control_to_action(dead)),
                               [[0.0, 0.0], [0.5, -0.5], [0.5, 0.5], [0.0, 0.0]], atol=1e-5)
    torch.testing.assert_close(control_to_action(torch.as_tensor(dead)),
                               torch.as_tensor(control_to_action(dead)))


def test_semi_implicit_step_closed_form():
    p = IDENTIFIED_PARAMS
    system = lunar_lander()
    x = torch.tensor([[1.0, 2.0, 0.5, -1.0, 0.2, 0.3]], dtype=torch.float64)
    u = torch.tensor([[0.8, -0.6]], dtype=torch.float64)
    th = 0.2
    ax = -p.main_accel * 0.8 * math.sin(th) + p.side_accel * -0.6 * math.cos(th)
    ay = -p.gravity + p.main_accel * 0.8 * math.cos(th) + p.side_accel * -0.6 * math.sin(th)
    aw = p.main_ang_accel * 0.8 + p.side_ang_accel * -0.6 + p.damping * 0.3
    vx, vy, w = 0.5 + DT * ax, -1.0 + DT * ay, 0.3 + DT * aw
    want = torch.tensor([[1.0 + DT * vx, 2.0 + DT * vy, vx, vy, th + DT * w, w]], dtype=torch.float64)
    torch.testing.assert_close(semi_implicit_step(system, x, u, DT), want)


TRUE = LunarLanderParams(main_accel=15.0, side_accel=3.0, gravity=9.0, main_ang_accel=0.7,
                         side_ang_accel=-4.0, damping=-0.5)


def test_fit_recovers_known_parameters_from_model_data():
    exact = fit_lunar_lander(simulate_transitions(TRUE, 500, seed=1))
    for name, value in TRUE.to_dict().items():
        assert getattr(exact, name) == pytest.approx(value, abs=1e-8), name
    noisy, stderr = fit_lunar_lander_with_errors(
        simulate_transitions(TRUE, 4000, seed=2, accel_noise=2.0))
    for name, value in TRUE.to_dict().items():
        err = getattr(stderr, name)
        assert 0 < err < 0.1, name
        assert abs(getattr(noisy, name) - value) < 5 * err, name


def test_throttle_gains_flat_for_the_right_map_and_trend_for_a_wrong_one():
    data = simulate_transitions(TRUE, 3000, seed=5)
    bands = throttle_gains(TRUE, data)
    for name in ("main_accel", "side_accel", "side_ang_accel"):
        np.testing.assert_allclose(bands[name], getattr(TRUE, name), rtol=1e-9)
    # Read the main throttle with a plausible wrong map, u₁' = clip(a₀, 0, 1) = 2u₁ − 1 (missing
    # the env's (· + 1)/2): the gain per band now falls with throttle instead of staying flat.
    wrong = simulate_transitions(TRUE, 3000, seed=5)
    wrong.controls[:, 0] = np.where(wrong.controls[:, 0] > 0, 2 * wrong.controls[:, 0] - 1, 0.0)
    gains = throttle_gains(TRUE, wrong, edges=(1e-9, 1 / 3, 2 / 3, 1.0))["main_accel"]
    assert gains[0] > 1.5 * gains[1] > 1.5 * 1.1 * gains[2]


def test_fit_rejects_unexciting_data():
    data = simulate_transitions(TRUE, 100, seed=0)
    data.controls[:, 1] = 0.0  # side engine never fires
    with pytest.raises(ValueError, match="do not determine"):
        fit_lunar_lander(data)
    with pytest.raises(ValueError, match="at least 10"):
        fit_lunar_lander(simulate_transitions(TRUE, 5))


def test_paper_parameters_reconstruct_coefficients():
    d = paper_parameters(TRUE, mass=2.0, inertia=0.5)
    assert d["F1"] / d["m"] == pytest.approx(TRUE.main_accel)
    assert d["l2"] * d["F2"] / d["I"] == pytest.approx(TRUE.side_ang_accel)
    assert d["D"] / d["I"] == pytest.approx(TRUE.damping)


def test_real_box2d_rollout_smoke():
    """A short real rollout: the fit is physical and beats the constant-velocity baseline."""
    train = collect_lunar_lander_rollouts(4, seed=0, progress=False)
    test = collect_lunar_lander_rollouts(2, seed=500, progress=False)
    assert 0 < len(train.free()) < len(train)  # contact steps exist and are excluded
    params = fit_lunar_lander(train)
    assert params.gravity == pytest.approx(10.0, rel=0.03)  # Gymnasium's default world gravity
    assert params.main_accel == pytest.approx(PHYSICS_PARAMS.main_accel, rel=0.05)
    assert params.side_ang_accel == pytest.approx(PHYSICS_PARAMS.side_ang_accel, rel=0.1)
    errors = one_step_errors(params, test)
    for name in ("vx", "vy", "omega"):
        assert errors["model"][name] < 0.8 * errors["constant_velocity"][name], name
    # The stored identified parameters predict this fresh data as well as its own fit, ±10 %.
    stored = one_step_errors(IDENTIFIED_PARAMS, test)
    for name in ("vx", "vy", "omega"):
        assert stored["model"][name] < 1.1 * errors["model"][name], name


def test_identify_command_writes_report(tmp_path, capsys):
    from ndclf.commands import identify

    parser = argparse.ArgumentParser()
    identify.add_arguments(parser)
    out = tmp_path / "ident" / "ll.json"
    args = parser.parse_args(["lunar_lander", "--train-episodes", "3", "--test-episodes", "2",
                              "--out", str(out), "--no-progress"])
    assert identify.main(args) == 0
    report = json.loads(out.read_text())
    assert set(report["params"]) == set(IDENTIFIED_PARAMS.to_dict())
    assert report["test_contact_free"] > 0
    assert report["errors"]["fitted_model"]["vy"] < report["errors"]["constant_velocity"]["vy"]
    printed = capsys.readouterr().out
    assert "held-out one-step RMSE" in printed and "gravity" in printed
    assert not list(out.parent.glob("*.tmp"))


def test_actions_with_equal_controls_act_identically_in_box2d():
    """In the real env (same seed, so the same engine dispersion), two actions mapped to the same
    (u₁, u₂) give the same next observation, and actions mapped to different controls do not."""
    import gymnasium as gym

    def next_obs(action):
        env = gym.make("LunarLanderContinuous-v3")
        env.reset(seed=11)
        for _ in range(5):
            obs, *_ = env.step(np.asarray(action, dtype=np.float32))
        env.close()
        return obs

    same = [([-0.5, 0.3], [0.0, -0.2]), ([1.0, -1.0], [1.7, -3.0]), ([0.4, 0.8], [0.4, 0.8 + 0.0]),
            ([-1.0, 0.6], [0.0, 0.6])]
    for a, b in same:
        assert np.allclose(action_to_control(np.array(a)), action_to_control(np.array(b)))
        np.testing.assert_array_equal(next_obs(a), next_obs(b))
    different = [([0.0, 0.0], [1e-3, 0.0]), ([0.0, 0.5], [0.0, 0.51]), ([0.2, 0.0], [0.3, 0.0])]
    for a, b in different:
        assert not np.allclose(action_to_control(np.array(a)), action_to_control(np.array(b)))
        assert not np.array_equal(next_obs(a), next_obs(b))
