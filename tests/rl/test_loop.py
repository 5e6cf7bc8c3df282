"""The steps of a training run (ndclf.rl.loop) and the run folder's lock around ``train``.

Mutations tried (each makes a test here fail): episode lengths not carried across batches
(``carried`` = 0); episodes listed env-major instead of time-major (``returns[done]``); RewardSum
placed after the shaping (shaped instead of env returns); the replay buffer restored by the older
rotated format (``restore_replay(buffer, replay_state(...))``) instead of its state dict;
``crossed`` with ``>=``; ``run_lock`` not re-entrant; ``train`` without the lock.
"""

import io
import os

import pytest
import torch
from tensordict import TensorDict

from ndclf.rl.checkpoint import load_checkpoint
from ndclf.rl.loop import (EPISODE_RETURN_KEY, EpisodeStats, Learner, build_train_env, crossed)
from ndclf.rl.records import sim_seconds, step_seconds
from ndclf.rl.run_folder import RunFolderError, lock_path, run_lock
from ndclf.rl.settings import RLSettings, SACSettings
from ndclf.rl.run import run_dir_for
from ndclf.rl.run import prepare
from ndclf.rl.train import train as _train


def train(cfg, **kw):
    """A run of a config: prepared (without the run-folder check), then trained."""
    return _train(prepare(cfg, check_folder=False, **kw))

from toy_env import ToyEnv


def _reference_episodes(rewards, dones):
    """The step-by-step count (rewards, dones: lists of (N, T) batches): returns and lengths of
    finished episodes in the order they end, env order within a step."""
    n = rewards[0].shape[0]
    ret, length, out_r, out_l = torch.zeros(n), torch.zeros(n), [], []
    for r, d in zip(rewards, dones):
        for t in range(r.shape[1]):
            ret += r[:, t]
            length += 1
            for i in range(n):
                if d[i, t]:
                    out_r.append(float(ret[i])), out_l.append(float(length[i]))
                    ret[i], length[i] = 0.0, 0.0
    return out_r, out_l


def _batch(r, d, ep_return):
    nxt = TensorDict(reward=r[..., None], done=d[..., None],
                     **{EPISODE_RETURN_KEY: ep_return[..., None]}, batch_size=r.shape)
    return TensorDict(next=nxt, batch_size=r.shape)


def test_episode_stats_equal_a_step_by_step_count_across_batches():
    g = torch.Generator().manual_seed(0)
    n, steps, batches = 3, 7, 4
    rewards = [torch.rand(n, steps, generator=g) for _ in range(batches)]
    dones = [torch.rand(n, steps, generator=g) < 0.3 for _ in range(batches)]
    dones[1][:] = False  # a batch in which no episode ends: lengths carry over it
    stats, running = EpisodeStats(n), torch.zeros(n)
    for r, d in zip(rewards, dones):
        ep = torch.empty(n, steps)  # what RewardSum writes: the return so far, reset after done
        for t in range(steps):
            running = running + r[:, t]
            ep[:, t] = running
            running = torch.where(d[:, t], 0.0, running)
        stats.add_batch(_batch(r, d, ep))
    ref_r, ref_l = _reference_episodes(rewards, dones)
    assert len(ref_r) > 5
    assert torch.cat(stats.episode_returns).tolist() == pytest.approx(ref_r, abs=0, rel=1e-6)
    assert torch.cat(stats.episode_lengths).tolist() == ref_l  # exact, in the same order
    sc = stats.scalars()
    assert sc["train/episode_length"] == pytest.approx(sum(ref_l) / len(ref_l))
    assert sc["train/env_reward"] == pytest.approx(float(sum(r.sum() for r in rewards))
                                                   / (n * steps * batches))


def test_reward_sum_on_the_env_counts_the_env_reward_not_the_shaped_one():
    from torchrl.collectors import Collector

    rl = RLSettings(algo="sac", shaping="dclf", beta=3.0, gamma=0.9, num_envs=4)
    env = build_train_env(lambda n, s: ToyEnv(num_envs=n, horizon=6, seed=s), rl,
                          potential=lambda x: x.abs().sum(-1))
    torch.manual_seed(0)
    coll = Collector(env, None, frames_per_batch=4 * 10, total_frames=4 * 30)
    rewards, dones, returns = [], [], []
    for batch in coll:
        nxt = batch.get("next")
        assert not torch.equal(nxt.get("reward"), nxt.get("env_reward"))  # shaping is on
        rewards.append(nxt.get("env_reward")[..., 0])
        dones.append(nxt.get("done")[..., 0])
        returns += nxt.get(EPISODE_RETURN_KEY)[..., 0].T[dones[-1].T].tolist()
    coll.shutdown()
    ref_r, _ = _reference_episodes(rewards, dones)
    assert len(ref_r) >= 8 and returns == pytest.approx(ref_r, rel=1e-6, abs=1e-7)


def _sac_learner(capacity):
    rl = RLSettings(algo="sac", num_envs=2, sac=SACSettings(
        hidden=[16], batch_size=8, buffer_size=capacity, frames_per_batch=10,
        init_random_frames=0, updates_per_batch=3))
    return Learner(rl, 1, 1)


def _fake_batch(g, n=10):
    return TensorDict(observation=torch.randn(n, 1, generator=g),
                      action=torch.rand(n, 1, generator=g) * 2 - 1,
                      next=TensorDict(observation=torch.randn(n, 1, generator=g),
                                      reward=torch.randn(n, 1, generator=g),
                                      terminated=torch.rand(n, 1, generator=g) < 0.1,
                                      batch_size=[n]), batch_size=[n])


def test_a_restored_learner_continues_exactly_as_the_original_with_a_wrapped_buffer():
    torch.manual_seed(0)
    g = torch.Generator().manual_seed(1)
    original = _sac_learner(capacity=25)
    for i in range(4):  # 40 transitions into 25 slots: the buffer has wrapped
        original.update(_fake_batch(g), frames=10 * (i + 1))
    blob = io.BytesIO()
    torch.save(original.state_dict(), blob)
    blob.seek(0)
    restored = _sac_learner(capacity=25)
    restored.load_state_dict(torch.load(blob, weights_only=True))
    later = [_fake_batch(g) for _ in range(2)]
    rng = torch.get_rng_state()
    for i, b in enumerate(later):
        original.update(b.clone(), frames=50 + 10 * i)
    torch.set_rng_state(rng)
    for i, b in enumerate(later):
        restored.update(b.clone(), frames=50 + 10 * i)
    a, b = original.agent.state_dict(), restored.agent.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert torch.equal(original.buffer.storage[:25]["observation"],
                       restored.buffer.storage[:25]["observation"])


def test_crossed_counts_each_period_once():
    assert crossed(190, 200, 100) and crossed(199, 301, 100)
    assert not crossed(200, 290, 100) and not crossed(0, 10**6, 0)


def test_step_seconds_from_a_gymnasium_env_and_unknown_dt_is_none():
    from torchrl.envs import GymEnv, RewardSum, TransformedEnv

    env = GymEnv("Pendulum-v1")
    assert step_seconds("pendulum", env) == 0.05  # Gymnasium's Pendulum-v1 dt
    assert step_seconds("pendulum", TransformedEnv(env, RewardSum())) == 0.05
    assert step_seconds("toy", ToyEnv(num_envs=2, dt=0.25)) == 0.25
    assert step_seconds("toy", object()) != step_seconds("toy", object())  # NaN
    assert sim_seconds(40, 0.05) == pytest.approx(2.0)
    assert sim_seconds(40, float("nan")) is None and sim_seconds(40, None) is None


class _NoDtEnv(ToyEnv):
    """ToyEnv whose step length is unknown to ``step_seconds`` (as for a foreign env without a
    numeric ``dt``): its dt is a tensor."""

    def __init__(self, **kw):
        super().__init__(**kw)
        self.dt = torch.tensor(self.dt)


def _toy_cfg(tmp_path, **kw):
    from types import SimpleNamespace
    rl = RLSettings(algo="sac", shaping="none", gamma=0.9, frames=60, num_envs=2,
                    eval_every=40, eval_episodes=2, checkpoint_every=40, log_every=10,
                    log_dir=str(tmp_path / "runs"), progress=False,
                    sac=SACSettings(hidden=[16], batch_size=8, buffer_size=100,
                                    frames_per_batch=20, init_random_frames=20), **kw)
    return SimpleNamespace(experiment="t", system="toy", checkpoint_path=tmp_path,
                           grid_dir=tmp_path, rl=rl)


def test_unknown_dt_is_recorded_as_null_not_nan(tmp_path):
    import json
    cfg = _toy_cfg(tmp_path)
    res = train(cfg, env_factory=lambda n, s: _NoDtEnv(num_envs=n, seed=s))
    text = (res.run_dir / "result.json").read_text()
    assert "NaN" not in text and json.loads(text)["sim_seconds"] is None
    assert all(e["sim_seconds"] is None for e in json.loads(text)["evals"])
    rows = (res.run_dir / "evals.csv").read_text().splitlines()
    assert "nan" not in "".join(rows).lower() and rows[1].split(",")[1] == ""


def test_train_takes_the_run_folder_lock(tmp_path):
    cfg = _toy_cfg(tmp_path)
    factory = lambda n, s: ToyEnv(num_envs=n, seed=s)  # noqa: E731
    run_dir = run_dir_for(cfg)
    lock = lock_path(run_dir)
    lock.parent.mkdir(parents=True)
    lock.write_text(f"{os.getppid()} elsewhere\n")  # a live process holds it
    with pytest.raises(RunFolderError, match="in use by process"):
        train(cfg, env_factory=factory)
    assert not run_dir.exists()  # nothing written
    lock.unlink()
    seen = []
    with run_lock(run_dir):  # as `ndclf train` does: lock, then train (re-entrant)
        res = train(cfg, env_factory=factory, potential=None)
        seen.append(lock.is_file())
    assert seen == [True] and not lock.exists() and res.frames == 60
    assert load_checkpoint(run_dir)["frames"] == 60
