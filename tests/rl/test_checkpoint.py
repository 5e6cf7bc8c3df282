"""Checkpoint pieces: RNG round trip, replay snapshot order, atomic weights-only files."""

import random

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage, RandomSampler, ReplayBuffer

from ndclf.rl.checkpoint import (load_checkpoint, replay_state, restore_replay, rng_state,
                                 save_checkpoint, set_rng_state)


def _buffer(cap=10):
    return ReplayBuffer(storage=LazyTensorStorage(cap), sampler=RandomSampler(), batch_size=4)


def test_rng_state_round_trip():
    torch.manual_seed(3), np.random.seed(3), random.seed(3)
    np.random.normal()  # leaves a cached gaussian in some numpy versions
    state = rng_state()
    a = (torch.rand(3), np.random.rand(3), random.random())
    torch.manual_seed(99), np.random.seed(99), random.seed(99)
    set_rng_state(state)
    b = (torch.rand(3), np.random.rand(3), random.random())
    assert torch.equal(a[0], b[0]) and np.array_equal(a[1], b[1]) and a[2] == b[2]


def test_replay_snapshot_is_oldest_first_and_restores_fifo_order():
    rb = _buffer(10)
    rb.extend(TensorDict(a=torch.arange(13.0), batch_size=[13]))  # wrapped: holds 3..12
    flat = replay_state(rb)
    assert flat["a"].tolist() == [float(v) for v in range(3, 13)]
    fresh = _buffer(10)
    restore_replay(fresh, flat)
    fresh.extend(TensorDict(a=torch.tensor([13.0, 14.0]), batch_size=[2]))
    rb.extend(TensorDict(a=torch.tensor([13.0, 14.0]), batch_size=[2]))
    # both overwrote the two oldest transitions (3 and 4)
    assert sorted(fresh.storage[:10]["a"].tolist()) == sorted(rb.storage[:10]["a"].tolist()) \
        == [float(v) for v in range(5, 15)]
    assert replay_state(_buffer(4)) is None


def test_checkpoint_files_are_weights_only_and_atomic(tmp_path):
    rb = _buffer(10)
    rb.extend(TensorDict(a=torch.arange(4.0), b=TensorDict(c=torch.ones(4, 2), batch_size=[4]),
                         batch_size=[4]))
    net = torch.nn.Linear(2, 3)
    opt = torch.optim.Adam(net.parameters())
    net(torch.ones(1, 2)).sum().backward()
    opt.step()
    save_checkpoint(tmp_path, agent_state={"model": net.state_dict(),
                                           "optimizer": opt.state_dict()},
                    frames=40, updates=7, replay=replay_state(rb))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["checkpoint.json", "checkpoint.pt"]
    ck = load_checkpoint(tmp_path)  # weights_only=True inside
    assert ck["frames"] == 40 and ck["updates"] == 7
    assert torch.equal(ck["agent"]["model"]["weight"], net.weight.detach())
    assert ck["replay"]["b.c"].shape == (4, 2)
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        load_checkpoint(tmp_path / "missing")


def test_replay_buffer_state_round_trips_slot_for_slot_and_old_checkpoints_still_load(tmp_path):
    from ndclf.rl.checkpoint import replay_buffer_state, restore_replay_buffer
    rb = _buffer(10)
    rb.extend(TensorDict(a=torch.arange(13.0), batch_size=[13]))  # wrapped: cursor at slot 3
    save_checkpoint(tmp_path, agent_state={}, frames=13, updates=0,
                    replay_buffer=replay_buffer_state(rb))
    ck = load_checkpoint(tmp_path)  # weights_only=True
    fresh = _buffer(10)
    restore_replay_buffer(fresh, ck)
    assert torch.equal(fresh.storage[:10]["a"], rb.storage[:10]["a"])  # same slots
    assert fresh.write_count == 13
    torch.manual_seed(5)
    x = rb.sample()["a"]
    torch.manual_seed(5)
    assert torch.equal(fresh.sample()["a"], x)  # same RNG, same transitions
    legacy = _buffer(10)  # a checkpoint of the older format (flat transitions, oldest first)
    restore_replay_buffer(legacy, {"replay": replay_state(rb)})
    assert sorted(legacy.storage[:10]["a"].tolist()) == [float(v) for v in range(3, 13)]
    empty = _buffer(10)
    restore_replay_buffer(empty, {})
    assert len(empty) == 0 and replay_buffer_state(empty) is None
