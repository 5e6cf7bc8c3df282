"""Resumable training checkpoints: plain tensors and state dicts, written atomically.

A run's checkpoint is one file ``<run_dir>/checkpoint.pt`` (``torch.save`` of nested dicts of
tensors and numbers, loadable with ``torch.load(..., weights_only=True)``) plus a human-readable
``checkpoint.json`` beside it (written after it; informational only). It holds:

* ``agent``: the agent's ``training_state()`` (networks, target networks, optimizer);
* ``frames``: env transitions collected so far; ``updates``: gradient updates so far;
* ``rng``: torch's CPU generator state, numpy's MT19937 state and Python's ``random`` state,
  all as integer tensors;
* ``replay_buffer`` (SAC): TorchRL's own ``ReplayBuffer.state_dict()`` — the storage at its full
  capacity (slots past ``_len`` unwritten), the writer's cursor and write count, the sampler's
  state — restored with ``ReplayBuffer.load_state_dict()``, so the resumed buffer is the same
  buffer slot for slot and samples the same transitions from the same RNG state;
* ``replay`` (checkpoints written before ``replay_buffer``; still read on resume): the
  transitions oldest first as a flat dict of tensors (``"next.observation"`` …), see
  :func:`replay_state`.

Not stored (documented subset): the envs' mid-episode states (a resumed run starts fresh
episodes) and the collector's iterator; the frame count is exact.
"""

from __future__ import annotations

import json
import os
import random
from pathlib import Path
from typing import Optional

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase

from ndclf.files import atomic_write, atomic_write_text

CHECKPOINT_FILE = "checkpoint.pt"
METADATA_FILE = "checkpoint.json"


def rng_state() -> dict[str, torch.Tensor]:
    """torch, numpy and Python RNG states as tensors (for :func:`set_rng_state`)."""
    kind, keys, pos, has_gauss, gauss = np.random.get_state()
    version, internal, py_gauss = random.getstate()
    return {
        "torch": torch.get_rng_state(),
        "numpy_keys": torch.from_numpy(np.asarray(keys, dtype=np.int64)),
        "numpy_pos": torch.tensor([pos, has_gauss], dtype=torch.int64),
        "numpy_gauss": torch.tensor(gauss, dtype=torch.float64),
        "python": torch.tensor(internal, dtype=torch.int64),
        "python_meta": torch.tensor([version, 0 if py_gauss is None else 1], dtype=torch.int64),
        "python_gauss": torch.tensor(0.0 if py_gauss is None else py_gauss, dtype=torch.float64),
    }


def set_rng_state(state: dict[str, torch.Tensor]) -> None:
    """Restore the states saved by :func:`rng_state`."""
    torch.set_rng_state(state["torch"])
    pos, has_gauss = (int(v) for v in state["numpy_pos"])
    np.random.set_state(("MT19937", state["numpy_keys"].numpy().astype(np.uint32), pos,
                         has_gauss, float(state["numpy_gauss"])))
    version, has_py_gauss = (int(v) for v in state["python_meta"])
    random.setstate((version, tuple(int(v) for v in state["python"]),
                     float(state["python_gauss"]) if has_py_gauss else None))


def buffer_to_dict(data: TensorDictBase) -> dict[str, torch.Tensor]:
    """A flat ``{"a.b": tensor}`` dict of a tensordict of transitions (batch dim first)."""
    return {k if isinstance(k, str) else ".".join(k): v.clone()
            for k, v in data.flatten_keys(".").items()}


def buffer_from_dict(flat: dict[str, torch.Tensor]) -> TensorDict:
    """Inverse of :func:`buffer_to_dict`."""
    n = next(iter(flat.values())).shape[0] if flat else 0
    return TensorDict(dict(flat), batch_size=[n]).unflatten_keys(".")


def replay_state(buffer) -> Optional[dict[str, torch.Tensor]]:
    """The transitions of a TorchRL ``ReplayBuffer`` (round-robin writer, nothing deleted), oldest
    first, as a flat dict (None when empty): the older checkpoint format, kept for readers of it.
    Reloading them with :func:`restore_replay` gives a buffer with the same transitions in FIFO
    order, but rotated (oldest in slot 0), so it samples other transitions than the original from
    the same RNG state; :func:`replay_buffer_state` keeps the slots."""
    n = len(buffer)
    if not n:
        return None
    data = buffer.storage[:n]
    capacity = buffer.storage.max_size
    cursor = int(buffer.write_count) % capacity  # round robin: the next slot = the oldest
    if n == capacity and cursor:
        data = torch.cat([data[cursor:], data[:cursor]])
    return buffer_to_dict(data)


def restore_replay(buffer, flat: Optional[dict[str, torch.Tensor]]) -> None:
    """Refill an empty replay buffer from :func:`replay_state`."""
    if flat:
        buffer.extend(buffer_from_dict(flat))


def replay_buffer_state(buffer) -> Optional[dict]:
    """TorchRL's ``buffer.state_dict()`` (storage, writer, sampler; tensors, numbers and strings,
    loadable with ``weights_only=True``), or None for an empty buffer."""
    return buffer.state_dict() if len(buffer) else None


def restore_replay_buffer(buffer, checkpoint: dict) -> None:
    """Refill an empty replay buffer from a checkpoint: its ``replay_buffer`` state through
    ``buffer.load_state_dict`` (the same buffer slot for slot), else the older ``replay``
    transitions through :func:`restore_replay`; nothing when the checkpoint holds neither."""
    if checkpoint.get("replay_buffer") is not None:
        buffer.load_state_dict(checkpoint["replay_buffer"])
    else:
        restore_replay(buffer, checkpoint.get("replay"))


def save_checkpoint(run_dir: str | os.PathLike, *, agent_state: dict, frames: int, updates: int,
                    replay: Optional[dict[str, torch.Tensor]] = None,
                    extra: Optional[dict] = None,
                    replay_buffer: Optional[dict] = None) -> Path:
    """Write ``<run_dir>/checkpoint.pt`` atomically (temp file + ``os.replace``) and its JSON.

    Args:
        run_dir: the run folder (created if missing).
        agent_state: the agent's ``training_state()``.
        frames, updates: counters at this point.
        replay: :func:`replay_state` of the replay buffer (the older format, or None).
        replay_buffer: :func:`replay_buffer_state` of the replay buffer (or None).
        extra: JSON-able metadata for ``checkpoint.json``.
    Returns:
        the checkpoint path.
    """
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    path = run_dir / CHECKPOINT_FILE
    payload = {"agent": agent_state, "frames": int(frames), "updates": int(updates),
               "rng": rng_state()}
    if replay is not None:
        payload["replay"] = replay
    if replay_buffer is not None:
        payload["replay_buffer"] = replay_buffer
    atomic_write(path, lambda tmp: torch.save(payload, tmp))
    stored = 0 if not replay else int(next(iter(replay.values())).shape[0])
    if replay_buffer is not None:
        stored = int(replay_buffer["_storage"]["_len"])
    meta = {"frames": int(frames), "updates": int(updates), "replay_transitions": stored,
            **(extra or {})}
    atomic_write_text(run_dir / METADATA_FILE, json.dumps(meta, indent=2))
    return path


def load_checkpoint(run_dir: str | os.PathLike) -> dict:
    """Read ``<run_dir>/checkpoint.pt`` with ``weights_only=True``.

    Raises:
        FileNotFoundError: naming the missing file.
    """
    path = Path(run_dir) / CHECKPOINT_FILE
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint to resume from: {path} does not exist")
    return torch.load(path, map_location="cpu", weights_only=True)


def has_checkpoint(run_dir: str | os.PathLike) -> bool:
    """Whether ``<run_dir>/checkpoint.pt`` exists."""
    return (Path(run_dir) / CHECKPOINT_FILE).is_file()
