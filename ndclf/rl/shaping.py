"""Reward shaping by the decrease of a (decomposed) control Lyapunov function W.

The shaped reward of a transition x → x' with env reward r is

* ``"difference"`` mode: r̃ = r − β·(W(x') − W(x)),
* ``"potential"`` mode:  r̃ = r − β·(γ·W(x') − W(x))   (potential-based, keeps the optimum),

with W(x') taken as 0 when the step *terminated* (goal, crash, exit) and kept on truncation (time
limit), and the shaping term optionally clipped to [−clip, clip]. W is any callable mapping states
``(B, n)`` (physical units, paper order) to ``(B,)``: the neural DCLF, the grid-backed DCLF or a
full-dimensional grid CLVF.

:class:`DCLFShaping` is a TorchRL ``Transform`` for batched envs; :class:`DCLFShapingWrapper` is the
Gymnasium wrapper with the same behaviour. Both call W once per (batched) step: W(x) is carried
over from the previous step (or from the reset) under the key ``"W"``.
"""

from __future__ import annotations

from typing import Callable, Optional

import gymnasium as gym
import torch
from tensordict import TensorDictBase
from torchrl.data import Unbounded
from torchrl.envs.transforms import Transform

Tensor = torch.Tensor

MODES = ("difference", "potential")
#: keys written by :class:`DCLFShaping` in ``"next"`` (and ``"W"`` also at reset)
ENV_REWARD_KEY = "env_reward"
SHAPING_KEY = "shaping"
W_KEY = "W"
DELTA_W_KEY = "delta_W"


def shaping_term(w: Tensor, w_next: Tensor, terminated: Tensor, *, beta: float = 1.0,
                 mode: str = "difference", gamma: float = 0.99,
                 clip: Optional[float] = None) -> tuple[Tensor, Tensor]:
    """The additive shaping term F and the decrease ΔW of a batch of transitions.

    Args:
        w: W(x) of the pre-step states, any shape.
        w_next: W(x') of the post-step states, same shape.
        terminated: bool (or 0/1) tensor broadcastable to ``w``; where true, W(x') counts as 0.
        beta: weight β ≥ 0 (reward units per unit of W).
        mode: ``"difference"`` or ``"potential"`` (see module docstring).
        gamma: RL discount γ used by the potential mode.
        clip: clip F to [−clip, clip] (None: no clipping).

    Returns:
        ``(F, ΔW)``: F = −β·(c·W(x')·(1−terminated) − W(x)) with c = 1 (difference) or γ
        (potential), clipped; ΔW = W(x')·(1−terminated) − W(x) (unclipped, undiscounted).
        The shaped reward is r + F.
    """
    if mode not in MODES:
        raise ValueError(f"shaping mode must be one of {', '.join(map(repr, MODES))}; got {mode!r}")
    w_next = w_next.masked_fill(terminated.bool(), 0.0)
    delta = w_next - w
    if mode == "difference":
        term = delta * -beta
    else:
        term = (w_next * float(gamma) - w) * -beta
    if clip is not None:
        term = term.clamp(-clip, clip)
    return term, delta


@torch.no_grad()
def _evaluate(W: Callable[[Tensor], Tensor], state: Tensor) -> Tensor:
    """W on states of shape (*batch, n) -> (*batch, 1), float32, without autograd."""
    flat = state if state.dim() == 2 else state.reshape(-1, state.shape[-1])
    value = W(flat)
    if value.shape != flat.shape[:1]:
        raise ValueError(f"W must map states (B, n) to (B,); got {tuple(value.shape)} "
                         f"for input {tuple(flat.shape)}")
    return value.to(state.dtype).reshape(*state.shape[:-1], 1)


def check_shaping_args(mode: str, beta: float, clip: Optional[float]) -> None:
    """Raise ValueError unless mode is known, beta >= 0 and clip is None or > 0."""
    if mode not in MODES:
        raise ValueError(f"mode must be one of {', '.join(map(repr, MODES))}; got {mode!r}")
    if beta < 0:
        raise ValueError(f"beta must be >= 0, got {beta!r}")
    if clip is not None and clip <= 0:
        raise ValueError(f"clip must be > 0 or None, got {clip!r}")


class DCLFShaping(Transform):
    """TorchRL transform: replace ``reward`` by the ΔW-shaped reward (see module docstring).

    Reads the model state under ``state_key`` (float32 ``(*batch, n)``) and writes, in ``"next"``:
    ``reward`` (shaped), ``env_reward`` (the env's reward), ``shaping`` (the term F, so that
    reward = env_reward + shaping), ``W`` (W(x'), not masked) and ``delta_W`` (ΔW, W(x') masked on
    termination). At reset it writes ``W`` = W(x₀). W(x) of a step is read from the root's ``W``
    (written by the previous step or reset), so W is called once per batched step; if the root has
    no ``W`` (a hand-built tensordict) W(x) and W(x') are computed in one call on the stacked states.

    Args:
        W: callable ``(B, n) -> (B,)``. If it is an ``nn.Module`` it becomes a submodule.
        beta, mode, gamma, clip: see :func:`shaping_term`.
        state_key: key of the model state.
    """

    def __init__(self, W: Callable[[Tensor], Tensor], *, beta: float = 1.0,
                 mode: str = "difference", gamma: float = 0.99, clip: Optional[float] = None,
                 state_key: str = "state"):
        check_shaping_args(mode, beta, clip)
        super().__init__(in_keys=[state_key], out_keys=[W_KEY])
        self.W = W
        self.beta = float(beta)
        self.mode = mode
        self.gamma = float(gamma)
        self.clip = None if clip is None else float(clip)
        self.state_key = state_key

    # -- stepping
    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        x_next = next_tensordict.get(self.state_key)
        w = tensordict.get(W_KEY, None)
        if w is None:
            x = tensordict.get(self.state_key)
            both = _evaluate(self.W, torch.stack([x, x_next]))
            w, w_next = both[0], both[1]
        else:
            w_next = _evaluate(self.W, x_next)
        terminated = next_tensordict.get("terminated", None)
        if terminated is None:
            terminated = next_tensordict.get("done")
        reward = next_tensordict.get("reward")
        term, delta = shaping_term(w, w_next, terminated.reshape(w.shape), beta=self.beta,
                                   mode=self.mode, gamma=self.gamma, clip=self.clip)
        term = term.reshape(reward.shape).to(reward.dtype)
        next_tensordict.update({ENV_REWARD_KEY: reward, SHAPING_KEY: term, "reward": reward + term,
                                W_KEY: w_next, DELTA_W_KEY: delta})
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        w0 = _evaluate(self.W, tensordict_reset.get(self.state_key))
        mask = None if tensordict is None else tensordict.get("_reset", None)
        old = None if tensordict is None else tensordict.get(W_KEY, None)
        if mask is not None and old is not None:
            w0 = torch.where(mask.reshape(w0.shape), w0, old.reshape(w0.shape))
        tensordict_reset.set(W_KEY, w0)
        # declared observation keys must exist at reset too (collector buffers, step_mdp)
        for key in (DELTA_W_KEY, ENV_REWARD_KEY, SHAPING_KEY):
            tensordict_reset.set(key, torch.zeros_like(w0))
        return tensordict_reset

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        # Used on stored transitions (e.g. a replay batch): shape (…) with "next".
        if "next" in tensordict.keys():
            self._step(tensordict, tensordict.get("next"))
        return tensordict

    # -- specs
    def transform_observation_spec(self, observation_spec):
        state_spec = observation_spec[self.state_key]
        shape = (*state_spec.shape[:-1], 1)
        for key in (W_KEY, DELTA_W_KEY, ENV_REWARD_KEY, SHAPING_KEY):
            observation_spec[key] = Unbounded(shape=shape, dtype=state_spec.dtype,
                                              device=state_spec.device)
        return observation_spec


class DCLFShapingWrapper(gym.Wrapper):
    """Gymnasium wrapper with the behaviour of :class:`DCLFShaping` (for other RL libraries).

    ``step`` returns the shaped reward; ``info`` gains ``env_reward``, ``shaping``, ``W``
    (W(x')) and ``delta_W``. W is called once per step (W(x) is cached from the previous step or
    the reset).

    Args:
        env: a ``gymnasium.Env``.
        W: callable ``(B, n) -> (B,)`` on float32 torch tensors.
        beta, mode, gamma, clip: see :func:`shaping_term`.
        state_fn: ``(observation, info) -> state`` (array-like, (n,)); default: ``info["state"]``
            when present, else the observation.
    """

    def __init__(self, env, W: Callable[[Tensor], Tensor], *, beta: float = 1.0,
                 mode: str = "difference", gamma: float = 0.99, clip: Optional[float] = None,
                 state_fn: Optional[Callable] = None):
        super().__init__(env)
        check_shaping_args(mode, beta, clip)
        self.W, self.beta, self.mode, self.gamma, self.clip = W, float(beta), mode, float(gamma), clip
        self.state_fn = state_fn or (lambda obs, info: info.get("state", obs))
        self._w: Optional[Tensor] = None

    def _value(self, obs, info) -> Tensor:
        x = torch.as_tensor(self.state_fn(obs, info), dtype=torch.float32).reshape(1, -1)
        return _evaluate(self.W, x).reshape(())

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._w = self._value(obs, info)
        return obs, info

    def step(self, action):
        if self._w is None:
            raise RuntimeError("call reset() before step()")
        obs, reward, terminated, truncated, info = self.env.step(action)
        w_next = self._value(obs, info)
        term, delta = shaping_term(self._w, w_next, torch.tensor(bool(terminated)),
                                   beta=self.beta, mode=self.mode, gamma=self.gamma,
                                   clip=self.clip)
        info = dict(info, env_reward=float(reward), shaping=float(term), W=float(w_next),
                    delta_W=float(delta))
        self._w = w_next
        return obs, float(reward) + float(term), terminated, truncated, info
