"""``gym_shaping``: Gymnasium's own Lunar Lander shaping potential as a kind of W (issue 37).

The W is checked against the real env: on every step that does not end the episode and burns no
fuel (action (0, 0): both engines off), Gymnasium's reward is exactly shaping(s') − shaping(s),
so it must equal W(s) − W(s'). In the air (no leg contact) that holds for W on model states; with
the legs, for :meth:`GymShapingW.of_observation`.

Mutations tried (each fails a test here): the speed weight 100 -> 10; the angle term dropped;
``state_to_observation`` skipped (W on the centre of mass instead of the body origin, and on
physical instead of the env's units); the legs' sign flipped in ``of_observation``; the kind not
imported in ``ndclf.potentials``; ``_load`` not refusing another system.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch

from ndclf import potentials
from ndclf.config import load_config
from ndclf.potentials.gymnasium_shaping import GymShapingW
from ndclf.systems.lunar_lander import ENV_ID, observation_to_state

ROOT = Path(__file__).resolve().parents[2]


def _engines_off_episode(seed: int, max_steps: int = 400):
    """Observations ``(T+1, 8)``, rewards ``(T,)`` and terminated flags ``(T,)`` of one real
    episode with both engines off (no fuel term in the reward)."""
    gym = pytest.importorskip("gymnasium")
    env = gym.make(ENV_ID)
    obs, _ = env.reset(seed=seed)
    observations, rewards, terminated = [obs], [], []
    for _ in range(max_steps):
        obs, reward, term, trunc, _ = env.step(np.zeros(2, dtype=np.float32))
        observations.append(obs)
        rewards.append(reward)
        terminated.append(term)
        if term or trunc:
            break
    env.close()
    return (torch.tensor(np.stack(observations), dtype=torch.float64),
            torch.tensor(rewards, dtype=torch.float64), torch.tensor(terminated))


@pytest.mark.parametrize("seed", [0, 7])
def test_w_is_minus_the_envs_shaping(seed):
    obs, reward, terminated = _engines_off_episode(seed)
    W = GymShapingW()
    live = ~terminated  # a terminating step's reward is the ±100, not the shaping difference
    assert int(live.sum()) > 30
    # with the legs, on raw observations: every non-terminal step, touchdown included
    w_obs = W.of_observation(obs)
    diff = w_obs[:-1] - w_obs[1:]
    assert torch.allclose(diff[live], reward[live], atol=2e-4), \
        float((diff[live] - reward[live]).abs().max())
    # on model states (the W contract): the steps in the air, where no leg touches
    air = live & (obs[:-1, 6:8].sum(-1) == 0) & (obs[1:, 6:8].sum(-1) == 0)
    assert int(air.sum()) > 30
    w = W(observation_to_state(obs))
    diff = w[:-1] - w[1:]
    assert torch.allclose(diff[air], reward[air], atol=2e-4), \
        float((diff[air] - reward[air]).abs().max())
    # and it is the formula's value, not just its differences
    o = obs[0]
    expected = (100 * math.hypot(o[0], o[1]) + 100 * math.hypot(o[2], o[3]) + 100 * abs(o[4])
                - 10 * o[6] - 10 * o[7])
    assert float(w_obs[0]) == pytest.approx(float(expected), abs=1e-9)


def test_gradient_matches_finite_differences():
    W = GymShapingW()
    gen = torch.Generator().manual_seed(1)
    x = torch.rand(5, 6, generator=gen, dtype=torch.float64) * 2 - 1
    w, g = W.value_and_grad(x)
    assert w.shape == (5,) and g.shape == (5, 6)
    eps = 1e-6
    for i in range(6):
        e = torch.zeros(6, dtype=torch.float64)
        e[i] = eps
        fd = (W(x + e) - W(x - e)) / (2 * eps)
        assert torch.allclose(g[:, i], fd, atol=1e-5)
    # the norms' kink at zero: a finite (zero) gradient at the goal
    _, g0 = W.value_and_grad(torch.zeros(1, 6, dtype=torch.float64))
    assert bool(torch.isfinite(g0).all())
    with pytest.raises(ValueError, match=r"\(B, 6\)"):
        W(torch.zeros(3, 4))


def test_registered_for_lunar_lander_only(monkeypatch):
    monkeypatch.chdir(ROOT)
    import subprocess
    import sys
    # the package itself registers it (a fresh process that imports only ndclf.potentials)
    names = subprocess.run([sys.executable, "-c", "import ndclf.potentials as p; "
                            "print(' '.join(p.kind_names()))"], capture_output=True, text=True,
                           check=True, cwd=ROOT).stdout.split()
    assert "gym_shaping" in names
    assert "gym_shaping" in potentials.kind_names()
    assert "gym_shaping" in potentials.control_names()
    assert "gym_shaping" not in potentials.control_variants()  # never run by default elsewhere
    assert potentials.w_files(load_config(ROOT / "configs" / "lunar_lander.yaml"),
                              "gym_shaping") == {}
    cfg = load_config(ROOT / "configs" / "lunar_lander.yaml", ["rl.shaping=gym_shaping"])
    W = potentials.load_potential(cfg)
    assert isinstance(W, GymShapingW)
    from ndclf.systems import get_system
    assert potentials.potential_mismatch(W, get_system("lunar_lander")) is None
    with pytest.raises(ValueError, match="Lunar Lander"):
        potentials.load_kind(load_config(ROOT / "configs" / "dubins.yaml"), "gym_shaping")


def test_trains_as_rl_shaping(tmp_path):
    """``rl.shaping: gym_shaping`` goes through ``ndclf train`` on the real env (PPO, 512 steps)."""
    pytest.importorskip("gymnasium")
    import subprocess
    import sys
    sets = ["rl.shaping=gym_shaping", "rl.algo=ppo", "rl.frames=512", "rl.ppo.frames_per_batch=256",
            "rl.ppo.minibatch_size=64", "rl.num_envs=2", "rl.eval_every=512",
            "rl.eval_episodes=2", "rl.checkpoint_every=0", f"rl.log_dir={tmp_path / 'runs'}",
            f"output_dir={tmp_path / 'out'}"]
    argv = [sys.executable, "-m", "ndclf.cli", "train", str(ROOT / "configs" / "lunar_lander.yaml"),
            "--no-progress"] + [a for s in sets for a in ("--set", s)]
    out = subprocess.run(argv, capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "final eval" in out.stdout + out.stderr
    assert (tmp_path / "runs" / "lunar_lander" / "ppo-gym_shaping-seed0").is_dir()
