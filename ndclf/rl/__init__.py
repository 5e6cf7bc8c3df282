"""Shaped reinforcement learning on TorchRL: envs, ΔW reward shaping, SAC, PPO, training runs.

Heavy modules (torchrl) are imported on first use of a name, so that ``import ndclf.rl`` and the
config loader stay fast.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "RLSettings": "settings", "SACSettings": "settings", "PPOSettings": "settings",
    "DCLFShaping": "shaping", "DCLFShapingWrapper": "shaping", "shaping_term": "shaping",
    "SACAgent": "sac", "PPOAgent": "ppo", "evaluate": "evaluation",
    "save_checkpoint": "checkpoint", "load_checkpoint": "checkpoint",
    "train": "train", "TrainResult": "train", "ShapingSourceError": "potentials",
    "make_env": "envs", "SystemEnv": "envs",
    "make_shaped_env": "gym_shaping", "make_state_env": "gym_shaping",
    "ObservationState": "gym_shaping",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        return getattr(importlib.import_module(f"ndclf.rl.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module 'ndclf.rl' has no attribute {name!r}")
