"""Shared pieces of the hardening tests: the tiny RL section and config writers (tiny budgets,
everything under a pytest ``tmp_path``)."""

import json
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[2]

#: an RL section that trains in about a second: 40 frames on 2 envs, one evaluation at the end
TINY_RL = {"algo": "sac", "shaping": "none", "frames": 40, "num_envs": 2, "eval_every": 0,
           "eval_episodes": 2, "checkpoint_every": 0, "progress": False,
           "env": {"max_steps": 10},
           "sac": {"hidden": [8], "batch_size": 8, "buffer_size": 100, "frames_per_batch": 20,
                   "init_random_frames": 20}}


def tiny_rl(tmp_path) -> dict:
    """A fresh copy of :data:`TINY_RL` with ``log_dir`` under ``tmp_path``."""
    return {**json.loads(json.dumps(TINY_RL)), "log_dir": str(tmp_path / "runs")}


def write_yaml(path: Path, data: dict) -> Path:
    """``data`` as YAML at ``path``; returns ``path``."""
    path.write_text(yaml.safe_dump(data))
    return path


def tiny_config(tmp_path, **changes) -> Path:
    """A Dubins config with the tiny RL section, its folders under ``tmp_path`` (``cfg.yaml``);
    ``changes`` replace top-level keys."""
    data = {"experiment": "t", "system": "dubins", "output_dir": str(tmp_path / "out"),
            "checkpoint_dir": str(tmp_path / "ck"),
            "subsystems": [{"name": "x1_theta", "shape": [11, 12]}],
            "rl": tiny_rl(tmp_path)}
    data.update(changes)
    return write_yaml(tmp_path / "cfg.yaml", data)
