"""The batched Lunar Lander env and ``evaluate()`` against plain Gymnasium episodes.

Reference: each copy k of ``make_env("lunar_lander", N, seed=s)`` is Gymnasium's own
``LunarLanderContinuous-v3`` seeded with ``s + k`` (Gymnasium's vector-env seeding), so a plain
single env replayed with the same actions gives the exact observations, terminal step, return and
terminal state of every copy. Engines off (action 0) crashes in about 1.5 s (≈ 75 steps).

Mutations tried (each makes a test here fail): the vector env left in Gymnasium's default
NEXT_STEP auto-reset (the terminal observation reads as zeros, ``final_distance`` 0; the root after
a partial reset is the old terminal state); ``evaluate()`` taking ``final`` from the root instead of
``next``; ``evaluate()`` keeping ``final`` updated after a copy has ended.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

from ndclf.rl.envs import make_env
from ndclf.rl.evaluation import evaluate
from ndclf.systems.lunar_lander import ENV_ID, observation_to_state

SEED = 5


def _reference_episode(seed: int, reseed_then_reset: bool = True):
    """Plain Gymnasium, engines off: (start obs, terminal obs, return, length, terminated)."""
    env = gym.make(ENV_ID, continuous=True)
    obs, _ = env.reset(seed=seed)
    if reseed_then_reset:  # env.set_seed(s) resets with the seed; evaluate() resets again
        obs, _ = env.reset()
    start, ret = obs.copy(), 0.0
    for t in range(1000):
        obs, reward, terminated, truncated, _ = env.step(np.zeros(2, dtype=np.float32))
        ret += float(reward)
        if terminated or truncated:
            return start, obs, ret, t + 1, terminated
    raise AssertionError("engines-off episode did not end")


def _distance(obs) -> float:
    return float(np.linalg.norm(observation_to_state(np.asarray(obs, dtype=np.float64))[:2]))


@pytest.mark.parametrize("num_envs", [1, 3])
def test_evaluate_final_distance_is_the_terminal_state(num_envs):
    refs = [_reference_episode(SEED + k) for k in range(num_envs)]
    assert all(r[4] for r in refs)  # every reference episode crashes (terminated)
    env = make_env("lunar_lander", num_envs, seed=SEED)
    m = evaluate(env, lambda o: torch.zeros(*o.shape[:-1], 2), seed=SEED)
    final = np.mean([_distance(r[1]) for r in refs])
    assert final > 1.0  # a crash far from the pad's centre, not the origin
    assert m["final_distance"] == pytest.approx(final, abs=1e-4)
    assert m["episode_length"] == pytest.approx(np.mean([r[3] for r in refs]))
    assert m["mean_return"] == pytest.approx(np.mean([r[2] for r in refs]), abs=1e-3)
    assert m["failure_rate"] == 1.0 and m["success_rate"] == 0.0


def test_batched_env_terminal_step_and_partial_reset():
    """Copy 0 ends first; its terminal "next" holds its true last state, and after the partial
    reset (TorchRL's ``step_and_maybe_reset``) its root is a fresh start whose first step moves it
    by one step's worth (not the jump from the crash site back to the top of the screen)."""
    n = 2
    refs = [_reference_episode(SEED + k) for k in range(n)]
    env = make_env("lunar_lander", n, seed=SEED)
    td = env.reset()
    for k in range(n):
        assert np.allclose(td["observation"][k].numpy(), refs[k][0], atol=1e-6)
    first = min(range(n), key=lambda k: refs[k][3])
    zero = torch.zeros(n, 2)
    for t in range(refs[first][3]):
        td["action"] = zero
        td, root = env.step_and_maybe_reset(td)
        nxt = td["next"]
        if t + 1 < refs[first][3]:
            assert not nxt["done"].any()
        td = root
    assert nxt["terminated"][first].item() and nxt["failure"][first].item()
    assert np.allclose(nxt["observation"][first].numpy(), refs[first][1], atol=1e-5)
    assert nxt["distance"][first].item() == pytest.approx(_distance(refs[first][1]), abs=1e-4)
    # the reset copy starts near the top (y ≈ 9.4 m above the pad), and one step moves it < 0.1 m
    start = root["distance"][first].item()
    assert start > 8.0 and not root["done"][first].item()
    root["action"] = zero
    after = env.step(root)["next"]
    assert after["distance"][first].item() == pytest.approx(start, abs=0.1)
    assert after["reward"][first].item() != 0.0  # a real step (an ignored one pays exactly 0)
    # the copy that did not reset goes on from where it was
    assert not torch.equal(after["state"][1 - first], root["state"][1 - first])


def _engines_off(o):
    return torch.zeros(*o.shape[:-1], 2)


def test_a_reused_env_restarts_at_the_seeded_starts_after_a_partial_done():
    """An evaluation ends when each copy has ended once, usually not all on one step. The next
    ``set_seed(s); reset()`` on the same env (the next evaluation, ``ndclf control``'s second
    rollout) must hand out the seeded starts, the observations Gymnasium's reset produced. With
    TorchRL's own ``VecGymEnvTransform`` it handed back the previous step's observations of every
    copy (the Gymnasium env was reset all the same), which fails here."""
    n = 3
    refs = [_reference_episode(SEED + k) for k in range(n)]  # engines off: crashes
    lengths = [r[3] for r in refs]
    assert len(set(lengths)) > 1  # the copies end on different steps
    env = make_env("lunar_lander", n, seed=SEED)
    first = evaluate(env, _engines_off, seed=SEED)
    for _ in range(2):  # every later reset of the reused env, too
        env.set_seed(SEED)
        td = env.reset()
        for k in range(n):
            assert np.allclose(td["observation"][k].numpy(), refs[k][0], atol=1e-6), k
        assert not td["done"].any()
    again = evaluate(env, _engines_off, seed=SEED)
    assert again == first  # same seed, same episodes: the evaluation does not drift


def test_the_collectors_partial_resets_are_torchrls():
    """The full-reset change touches resets without a ``"_reset"`` mask only: the data of
    ``step_and_maybe_reset`` (what PPO's rollout and the collectors gather) equals that of the env
    built on TorchRL's own ``VecGymEnvTransform``, bit for bit, over several partial resets."""
    from torchrl.envs import TransformedEnv, VecGymEnvTransform

    def rollout(env, steps=200):
        g = torch.Generator().manual_seed(0)
        td, out = env.reset(), []
        for _ in range(steps):
            td.set("action", torch.rand(4, 2, generator=g) * 2 - 1)
            step, td = env.step_and_maybe_reset(td)
            out.append(step)
        return torch.stack(out, 1)

    ours = make_env("lunar_lander", 4, seed=SEED)
    theirs = make_env("lunar_lander", 4, seed=SEED)
    transforms = list(theirs.transform)
    theirs = TransformedEnv(theirs.base_env, VecGymEnvTransform())
    theirs.append_transform(transforms[1].clone())
    theirs.set_seed(SEED)
    a, b = rollout(ours), rollout(theirs)
    assert int(a["next", "done"].sum()) >= 4  # several copies ended and were reset
    assert (a == b).all()
