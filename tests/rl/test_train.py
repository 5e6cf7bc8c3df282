"""Short SAC/PPO runs on Dubins: TensorBoard tags, checkpoints, kill-and-resume, determinism."""

from pathlib import Path
from types import SimpleNamespace

import pytest
import torch
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from ndclf.rl.checkpoint import load_checkpoint
from ndclf.rl.envs import make_env_settings
from ndclf.rl.settings import PPOSettings, RLSettings, SACSettings
from ndclf.rl.run import prepare
from ndclf.rl.train import train as _train


def train(cfg, **kw):
    """A run of a config: prepared (without the run-folder check), then trained."""
    return _train(prepare(cfg, check_folder=False, **kw))


COMMON_TAGS = {"train/env_reward", "train/episode_return", "shaping/term", "shaping/W",
               "shaping/delta_W", "shaping/delta_W_std", "shaping/frac_delta_W_negative",
               "eval/mean_return", "eval/success_rate", "eval/final_distance",
               "eval/episode_length", "perf/fps", "perf/updates_per_s"}
SAC_TAGS = {"loss/qvalue", "loss/actor", "loss/alpha", "train/alpha", "train/entropy"}
PPO_TAGS = {"loss/objective", "loss/critic", "loss/entropy", "train/entropy"}


def W(x):
    """A stand-in potential on Dubins states: distance of (x₁, x₂) to the goal."""
    return x[:, :2].norm(dim=-1)


class KillAfter:
    """W that raises after ``n`` calls: simulates the process being killed mid-run."""

    def __init__(self, n):
        self.n = n

    def __call__(self, x):
        self.n -= 1
        if self.n < 0:
            raise KeyboardInterrupt("killed")
        return W(x)


def _cfg(tmp_path, algo="sac", seed=0, frames=400, **rl_kw):
    rl = RLSettings(algo=algo, shaping="dclf", beta=5.0, gamma=0.9, seed=seed, frames=frames,
                    num_envs=4, eval_every=200, eval_episodes=4, checkpoint_every=200,
                    log_every=10, log_dir=str(tmp_path / "runs"), progress=False,
                    env={"max_steps": 60},
                    sac=SACSettings(hidden=[32, 32], batch_size=32, buffer_size=1000,
                                    frames_per_batch=40, init_random_frames=80),
                    ppo=PPOSettings(policy_hidden=[32], value_hidden=[32], frames_per_batch=200,
                                    epochs=2, minibatch_size=50), **rl_kw)
    return SimpleNamespace(experiment="test", system="dubins", checkpoint_path=tmp_path / "ck",
                           grid_dir=tmp_path / "grids", rl=rl,
                           env_settings=make_env_settings("dubins", rl.env))


def _tags(run_dir: Path) -> set:
    acc = EventAccumulator(str(run_dir))
    acc.Reload()
    return set(acc.Tags()["scalars"])


def test_short_sac_run_logs_tags_and_writes_checkpoint(tmp_path):
    result = train(_cfg(tmp_path), potential=W)
    assert result.frames == 400
    # one update per frame from the batch that completes the 80 random frames on: 9 batches of 40
    assert result.updates == 9 * 40
    assert [e["frames"] for e in result.evals] == [200, 400]
    assert 0.0 <= result.final_eval["success_rate"] <= 1.0
    assert result.run_dir == tmp_path / "runs" / "test" / "sac-dclf-seed0"
    missing = (COMMON_TAGS | SAC_TAGS) - _tags(result.run_dir)
    assert not missing
    ck = load_checkpoint(result.run_dir)
    assert ck["frames"] == 400 and ck["updates"] == 360
    replay = ck["replay_buffer"]  # TorchRL's ReplayBuffer.state_dict()
    assert replay["_storage"]["_len"] == 400 and replay["_writer"]["_write_count"] == 400
    assert replay["_storage"]["_storage"]["observation"].shape == (1000, 4)  # capacity
    assert replay["_storage"]["_storage"]["next.terminated"].dtype == torch.bool
    assert "final eval: success_rate=" in result.summary_line()


def test_short_ppo_run_logs_tags_and_writes_checkpoint(tmp_path):
    result = train(_cfg(tmp_path, algo="ppo"), potential=W)
    assert result.frames == 400
    assert result.updates == 2 * 2 * (200 // 50)  # batches × epochs × minibatches
    missing = (COMMON_TAGS | PPO_TAGS) - _tags(result.run_dir)
    assert not missing
    ck = load_checkpoint(result.run_dir)
    assert ck["frames"] == 400 and "replay" not in ck and "replay_buffer" not in ck
    assert set(ck["agent"]["model"]) == {"actor", "value"}


def test_kill_and_resume_reaches_the_same_frame_count(tmp_path):
    full = train(_cfg(tmp_path / "a", frames=600), potential=W)
    cfg = _cfg(tmp_path / "b", frames=600)
    with pytest.raises(KeyboardInterrupt):
        train(cfg, potential=KillAfter(110))  # 4 envs: dies in the step after frame 440
    ck = load_checkpoint(tmp_path / "b" / "runs" / "test" / "sac-dclf-seed0")
    assert ck["frames"] == 400  # the last checkpoint before the kill
    assert ck["replay_buffer"]["_storage"]["_len"] == 400
    resumed = train(cfg, resume=True, potential=W)
    assert resumed.frames == full.frames == 600
    assert resumed.updates == full.updates
    assert load_checkpoint(resumed.run_dir)["frames"] == 600


def test_resume_without_checkpoint_fails(tmp_path):
    with pytest.raises(FileNotFoundError, match="checkpoint"):
        train(_cfg(tmp_path), resume=True, potential=W)


def test_same_seed_same_first_evaluation(tmp_path):
    a = train(_cfg(tmp_path / "a", frames=200), potential=W)
    b = train(_cfg(tmp_path / "b", frames=200), potential=W)
    same = lambda e: {k: v for k, v in e.items() if k != "wall_time"}  # noqa: E731 (a clock)
    assert same(a.evals[0]) == same(b.evals[0])
    wa = load_checkpoint(a.run_dir)["agent"]["model"]
    wb = load_checkpoint(b.run_dir)["agent"]["model"]
    assert all(torch.equal(wa[k], wb[k]) for k in wa)
    c = train(_cfg(tmp_path / "c", frames=200, seed=1), potential=W)
    wc = load_checkpoint(c.run_dir)["agent"]["model"]
    assert not all(torch.equal(wa[k], wc[k]) for k in wa)


def test_a_killed_and_resumed_run_equals_one_stopped_cleanly_and_resumed(tmp_path):
    """Resume is exact: after the checkpoint at 400 frames, a run killed at 440 and resumed and a
    run that ended at 400 and was resumed with a larger budget give the same evaluations (all but
    the clock), counters and weights. (A resumed run starts fresh episodes, so it does not equal a
    run that never stopped; this is the part of resume that must not depend on the kill.)"""
    cfg_a = _cfg(tmp_path / "a", frames=400)
    train(cfg_a, potential=W)
    cfg_a.rl.frames = 600
    a = train(cfg_a, resume=True, potential=W)
    cfg_b = _cfg(tmp_path / "b", frames=600)
    with pytest.raises(KeyboardInterrupt):
        train(cfg_b, potential=KillAfter(110))
    b = train(cfg_b, resume=True, potential=W)
    same = lambda evals: [{k: v for k, v in e.items() if k != "wall_time"} for e in evals]  # noqa: E731
    assert [e["frames"] for e in a.evals] == [200, 400, 600]
    assert same(a.evals) == same(b.evals)
    assert (a.frames, a.updates, a.episodes) == (b.frames, b.updates, b.episodes)
    wa, wb = (load_checkpoint(r.run_dir)["agent"]["model"] for r in (a, b))
    assert all(torch.equal(wa[k], wb[k]) for k in wa)
