"""Reward shaping by the decrease of a (decomposed) control Lyapunov function W.

The shaped reward of a transition x → x' with env reward r is

* ``"difference"`` mode: r̃ = r − β·(W̄(x') − W(x)),
* ``"potential"`` mode:  r̃ = r − β·(γ·W̄(x') − W(x))   (potential-based, keeps the optimum),

with the shaping term optionally clipped to [−clip, clip]. W̄(x') is W(x') except on a
*terminating* step, where it depends on the kind of termination (:class:`TerminalWSettings`,
``rl.terminal_W``):

* truncation (time limit, ``terminated`` false): always W(x');
* success (the goal was reached; the env's ``"success"`` flag): 0 by default (the goal's
  potential), or W(x') with ``success="value"``;
* failure (left the box, crashed; the env's ``"failure"`` flag): W(x') by default, or a stated
  bound b with ``failure=b``. With W̄(x') = 0 on a failure the difference form would pay +β·W(x) for
  failing; keeping W(x') (or an upper bound) keeps failures costly.

Every terminating transition must be exactly one of success or failure: a termination with
neither flag (or both) is an error, as is a missing ``terminated`` key (falling back on ``done``
would mask W(x') on truncations too). W is any callable mapping states ``(B, n)`` (physical units,
paper order) to ``(B,)``: the neural DCLF, the grid-backed DCLF or a full-dimensional grid CLVF.
A non-finite W (NaN or ±inf, e.g. a state far outside the grid) raises :class:`ShapingError`
naming the batch row, the episode step when the env writes one, and the state, instead of putting
NaN into rewards.

:class:`DCLFShaping` is a TorchRL ``Transform`` for batched envs; :class:`DCLFShapingWrapper` is the
Gymnasium wrapper with the same behaviour. Both call W once per (batched) step: W(x) is carried
over from the previous step (or from the reset) under the key ``"W"``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Callable, Optional, Union

import gymnasium as gym
import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torchrl.data import Unbounded
from torchrl.envs.transforms import Transform

from ndclf.rl.settings import SHAPING_MODES, BetaScheduleSettings, TerminalWSettings
from ndclf.validation import from_dict

Tensor = torch.Tensor

#: keys written by :class:`DCLFShaping` in ``"next"`` (and ``"W"`` also at reset)
ENV_REWARD_KEY = "env_reward"
SHAPING_KEY = "shaping"
W_KEY = "W"
DELTA_W_KEY = "delta_W"
#: keys of the episode step counter looked up for error messages (ndclf envs, the toy envs)
_STEP_KEYS = ("episode_step", "steps", "step_count")


class ShapingError(ValueError):
    """W is not finite on a state, or a termination is neither a success nor a failure."""


def _settings(cls, value, name: str, shape: str):
    """``cls`` from an instance (trusted: the settings were validated where they were made, the
    config loader or the code that built them) or a mapping of its fields (the one parser,
    :func:`ndclf.validation.from_dict`: a ConfigError, a ValueError, naming ``name.field``);
    ValueError naming ``name`` and the accepted ``shape`` otherwise."""
    if isinstance(value, cls):
        return value
    if isinstance(value, dict):
        return from_dict(cls, value, name)
    raise ValueError(f"{name} must be a {cls.__name__} or a mapping {shape}, got {value!r}")


def _terminal(terminal_W) -> TerminalWSettings:
    if terminal_W is None:
        return TerminalWSettings()
    return _settings(TerminalWSettings, terminal_W, "terminal_W",
                     "{success: zero | value, failure: value | <number>}")


def _schedule(schedule):
    """A validated :class:`BetaScheduleSettings` from None (no schedule), an instance or a
    mapping of its fields; a constant schedule is None (nothing to scale)."""
    if schedule is None:
        return None
    schedule = _settings(BetaScheduleSettings, schedule, "schedule",
                         "{kind: constant | linear | exponential, until: <frames>}")
    return None if schedule.kind == "constant" else schedule


def terminal_value(w_next: Tensor, terminated: Tensor, success: Optional[Tensor] = None,
                   failure: Optional[Tensor] = None, terminal_W=None) -> Tensor:
    """W̄(x'): W(x') with the terminal semantics of the module docstring applied.

    Args:
        w_next: W(x'), any shape.
        terminated: bool (or 0/1), broadcastable to ``w_next``.
        success, failure: bool flags of the kind of termination (same shape as ``terminated``);
            may be None only when no transition terminated.
        terminal_W: :class:`TerminalWSettings` or a mapping of its fields (None: defaults).
    Raises:
        ShapingError: a terminating transition that is not exactly one of success or failure, or
            terminations without the flags.
    """
    return _terminal_value(w_next, terminated, success, failure, _terminal(terminal_W))


def _terminal_value(w_next: Tensor, terminated: Tensor, success: Optional[Tensor],
                    failure: Optional[Tensor], t: TerminalWSettings) -> Tensor:
    """:func:`terminal_value` with validated settings ``t``."""
    term = terminated.bool().reshape(w_next.shape)
    if success is None or failure is None:
        if bool(term.any()):
            missing = [k for k, v in (("success", success), ("failure", failure)) if v is None]
            raise ShapingError(f"terminated transitions need the "
                               f"{' and '.join(map(repr, missing))} "
                               f"flag(s) to tell a success from a failure (rl.terminal_W); the "
                               f"env does not provide them")
        return w_next
    succ = success.bool().reshape(w_next.shape)
    fail = failure.bool().reshape(w_next.shape)
    ambiguous = term & (succ == fail)
    if bool(ambiguous.any()):
        i = ambiguous.reshape(-1).nonzero()[0, 0].item()
        raise ShapingError(f"transition {i} terminated but is "
                           f"{'both' if bool(succ.reshape(-1)[i]) else 'neither'} a success and "
                           f"a failure: every termination must be exactly one of them")
    out = w_next
    if t.success == "zero":
        out = out.masked_fill(term & succ, 0.0)
    if t.failure != "value":
        out = out.masked_fill(term & fail, float(t.failure))
    return out


def shaping_term(w: Tensor, w_next: Tensor, terminated: Tensor, *, beta: float = 1.0,
                 mode: str = "difference", gamma: float = 0.99,
                 clip: Optional[float] = None, success: Optional[Tensor] = None,
                 failure: Optional[Tensor] = None, terminal_W=None) -> tuple[Tensor, Tensor]:
    """The additive shaping term F and the decrease ΔW of a batch of transitions.

    Args:
        w: W(x) of the pre-step states, any shape.
        w_next: W(x') of the post-step states, same shape.
        terminated: bool (or 0/1) tensor broadcastable to ``w`` (true termination, not truncation).
        beta: weight β ≥ 0 (reward units per unit of W).
        mode: ``"difference"`` or ``"potential"`` (see module docstring).
        gamma: RL discount γ used by the potential mode.
        clip: clip F to [−clip, clip] (None: no clipping).
        success, failure: kind of each termination (see :func:`terminal_value`); required when
            any transition terminated.
        terminal_W: :class:`TerminalWSettings` (None: 0 on success, W(x') on failure).

    Returns:
        ``(F, ΔW)``: F = −β·(c·W̄(x') − W(x)) with c = 1 (difference) or γ (potential), clipped;
        ΔW = W̄(x') − W(x) (unclipped, undiscounted). The shaped reward is r + F.
    """
    if mode not in SHAPING_MODES:
        raise ValueError(f"shaping mode must be one of {', '.join(map(repr, SHAPING_MODES))}; "
                         f"got {mode!r}")
    w_bar = terminal_value(w_next, terminated, success, failure, terminal_W)
    return _term(w, w_bar, beta, mode, gamma, clip)


def _term(w: Tensor, w_bar: Tensor, beta: float, mode: str, gamma: float,
          clip: Optional[float]) -> tuple[Tensor, Tensor]:
    """``(F, ΔW)`` of :func:`shaping_term` from W(x) and W̄(x') (checked arguments)."""
    delta = w_bar - w
    if mode == "difference":
        term = delta * -beta
    else:
        term = (w_bar * float(gamma) - w) * -beta
    if clip is not None:
        term = term.clamp(-clip, clip)
    return term, delta


def _evaluate(W: Callable[[Tensor], Tensor], state: Tensor) -> Tensor:
    """W on states of shape (*batch, n) -> (*batch, 1), float32, without autograd."""
    if torch.is_grad_enabled():  # TorchRL's collectors step envs with grad off already
        with torch.no_grad():
            return _evaluate(W, state)
    flat = state if state.dim() == 2 else state.reshape(-1, state.shape[-1])
    value = W(flat)
    if value.shape != flat.shape[:1]:
        raise ValueError(f"W must map states (B, n) to (B,); got {tuple(value.shape)} "
                         f"for input {tuple(flat.shape)}")
    return value.to(state.dtype).reshape(*state.shape[:-1], 1)


def check_finite(value: Tensor, state: Tensor, where: str, steps: Optional[Tensor] = None) -> None:
    """Raise :class:`ShapingError` if any W value is NaN or infinite.

    Args:
        value: W values ``(*batch, 1)`` (or ``(*batch,)``).
        state: the states they were computed from, ``(*batch, n)``.
        where: what was evaluated (``"W(x')"``, ``"W(x0) at reset"``), for the message.
        steps: the env's episode step counter ``(*batch, 1)``, if known.
    """
    if _all_finite(value):
        return
    flat = value.reshape(-1)
    i = int((~torch.isfinite(flat)).nonzero()[0, 0])
    states = state.reshape(-1, state.shape[-1])
    step = "" if steps is None else f", episode step {int(steps.reshape(-1)[i])}"
    count = int((~torch.isfinite(flat)).sum())
    raise ShapingError(f"{where} is {float(flat[i])} at batch index {i}{step} (state "
                       f"{[round(float(v), 6) for v in states[i]]}); {count} of {flat.numel()} "
                       f"values are not finite. Refusing to put a non-finite shaping term into "
                       f"the reward: check that the states stay where W is defined")


def _all_finite(value: Tensor) -> bool:
    """Whether every entry is finite, by one reduction: the sum is finite only if every entry is
    (NaN and ±inf propagate); a sum overflowing on finite entries falls back to the full check."""
    return math.isfinite(float(value.sum())) or bool(torch.isfinite(value).all())


def check_shaping_args(mode: str, beta: float, clip: Optional[float]) -> None:
    """Raise ValueError unless mode is known, beta >= 0 and clip is None or > 0."""
    if mode not in SHAPING_MODES:
        raise ValueError(f"mode must be one of {', '.join(map(repr, SHAPING_MODES))}; got "
                         f"{mode!r}")
    if beta < 0:
        raise ValueError(f"beta must be >= 0, got {beta!r}")
    if clip is not None and clip <= 0:
        raise ValueError(f"clip must be > 0 or None, got {clip!r}")


class DCLFShaping(Transform):
    """TorchRL transform: replace ``reward`` by the ΔW-shaped reward (see module docstring).

    Reads (in ``"next"``) the model state (float32 ``(*batch, n)``), the env reward, ``terminated``
    and the ``success``/``failure`` flags, and from the root the carried W(x); writes, in
    ``"next"``: ``reward`` (shaped), ``env_reward`` (the env's reward), ``shaping`` (the term F, so
    that reward = env_reward + F), ``W`` (W(x'), as computed) and ``delta_W`` (ΔW = W̄(x') − W(x)).
    At reset it writes ``W`` = W(x₀). W(x) of a step is read from the root's ``W`` (written by the
    previous step or reset), so W is called once per batched step; if the root has no ``W`` (a
    hand-built tensordict) W(x) and W(x') are computed in one call on the stacked states.

    Key names are settable the TorchRL way, ``transform.set_keys(reward="r", state="x")``
    (accepted names: the fields of :class:`DCLFShaping._AcceptedKeys`); ``in_keys`` and
    ``out_keys`` list what it reads and writes.

    On stored transitions (``forward``, e.g. a replay batch), a present ``env_reward`` is taken as
    the env reward, so data from an already shaped env is re-shaped from its env reward, never
    shaped twice.

    Args:
        W: callable ``(B, n) -> (B,)``. If it is an ``nn.Module`` it becomes a submodule.
        beta, mode, gamma, clip, terminal_W: see :func:`shaping_term`.
        state_key: key of the model state (same as ``set_keys(state=...)``).
        schedule: a :class:`~ndclf.rl.settings.BetaScheduleSettings` (or a mapping of its
            fields) scaling the term by s(t), t the transitions this transform has shaped
            (None: constant). ``ndclf train`` leaves it None and applies ``rl.beta_schedule``
            where the reward is consumed instead (the replay buffer keeps the unscaled term).
    """

    @dataclass
    class _AcceptedKeys:
        """Tensordict keys read and written (``set_keys(<field>=<key>)`` changes them).

        Attributes:
            state: model state (read in ``"next"`` and, without a carried W, at the root).
            reward: env reward (read in ``"next"``), replaced by the shaped reward.
            terminated: true termination flag (read in ``"next"``).
            success, failure: kind of termination (read in ``"next"``).
            env_reward, shaping, W, delta_W: written in ``"next"`` (``W`` also at reset and read
                at the root as W(x)).
            episode_step: step counter, read only for error messages when present.
        """

        state: NestedKey = "state"
        reward: NestedKey = "reward"
        terminated: NestedKey = "terminated"
        success: NestedKey = "success"
        failure: NestedKey = "failure"
        env_reward: NestedKey = ENV_REWARD_KEY
        shaping: NestedKey = SHAPING_KEY
        W: NestedKey = W_KEY
        delta_W: NestedKey = DELTA_W_KEY
        episode_step: NestedKey = "episode_step"

    def __init__(self, W: Callable[[Tensor], Tensor], *, beta: float = 1.0,
                 mode: str = "difference", gamma: float = 0.99, clip: Optional[float] = None,
                 state_key: str = "state", terminal_W=None, schedule=None):
        check_shaping_args(mode, beta, clip)
        self.schedule = _schedule(schedule)
        self.frames = 0  # env transitions shaped so far (all batch entries), for ``schedule``
        keys = self._AcceptedKeys(state=state_key)
        super().__init__(in_keys=self._read_keys(keys), out_keys=self._written_keys(keys))
        self.tensor_keys = keys
        self.W = W
        self.beta = float(beta)
        self.mode = mode
        self.gamma = float(gamma)
        self.clip = None if clip is None else float(clip)
        self.terminal_W = _terminal(terminal_W)

    # -- keys
    @staticmethod
    def _read_keys(k) -> list:
        return [k.state, k.reward, k.terminated, k.success, k.failure, k.W]

    @staticmethod
    def _written_keys(k) -> list:
        return [k.reward, k.env_reward, k.shaping, k.W, k.delta_W]

    def set_keys(self, **kwargs) -> "DCLFShaping":
        """Rename tensordict keys, e.g. ``set_keys(reward="r")`` (None restores the default).

        Raises:
            ValueError: an unknown name (lists the accepted ones).
        """
        accepted = [f.name for f in fields(self._AcceptedKeys)]
        for name, value in kwargs.items():
            if name not in accepted:
                raise ValueError(f"{name!r} is not a key of DCLFShaping; accepted: "
                                 f"{', '.join(accepted)}")
            setattr(self.tensor_keys, name,
                    getattr(self._AcceptedKeys(), name) if value is None else value)
        self.in_keys = self._read_keys(self.tensor_keys)
        self.out_keys = self._written_keys(self.tensor_keys)
        return self

    @property
    def state_key(self) -> NestedKey:
        """Key of the model state."""
        return self.tensor_keys.state

    # -- stepping
    def _shape(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase,
               reward: Tensor) -> TensorDictBase:
        # Hot path (once per env step): W once, one sync for finiteness and one for terminations;
        # the episode step and the success/failure flags are read only when needed. The float
        # ops are those of shaping_term, so rewards are the same bit for bit.
        k = self.tensor_keys
        x_next = next_tensordict.get(k.state)
        w = tensordict.get(k.W, None)
        if w is None:
            x = tensordict.get(k.state)
            both = _evaluate(self.W, torch.stack([x, x_next]))
            w, w_next = both[0], both[1]
            if not _all_finite(w):
                check_finite(w, x, "W(x)", tensordict.get(k.episode_step, None))
        else:
            w_next = _evaluate(self.W, x_next)
        if not _all_finite(w_next):
            check_finite(w_next, x_next, "W(x')", next_tensordict.get(k.episode_step, None))
        terminated = next_tensordict.get(k.terminated, None)
        if terminated is None:
            raise KeyError(f"DCLFShaping needs the key {k.terminated!r} in 'next' (true "
                           f"termination, not truncation); the env writes only "
                           f"{sorted(map(str, next_tensordict.keys()))}. Set it with "
                           f"set_keys(terminated=...)")
        shape = w.shape
        terminated = terminated.reshape(shape)
        w_bar = w_next  # what _terminal_value returns when nothing terminated
        if bool(terminated.any()):
            success = next_tensordict.get(k.success, None)
            failure = next_tensordict.get(k.failure, None)
            w_bar = _terminal_value(w_next, terminated,
                                    None if success is None else success.reshape(shape),
                                    None if failure is None else failure.reshape(shape),
                                    self.terminal_W)
        term, delta = _term(w, w_bar, self.beta, self.mode, self.gamma, self.clip)
        term = term.reshape(reward.shape).to(reward.dtype)
        if self.schedule is not None:
            term = term * self.schedule.factor(self.frames)
            self.frames += w.numel()
        next_tensordict.update({k.env_reward: reward, k.shaping: term, k.reward: reward + term,
                                k.W: w_next, k.delta_W: delta})
        return next_tensordict

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        return self._shape(tensordict, next_tensordict,
                           next_tensordict.get(self.tensor_keys.reward))

    def _reset(self, tensordict: TensorDictBase,
               tensordict_reset: TensorDictBase) -> TensorDictBase:
        k = self.tensor_keys
        x0 = tensordict_reset.get(k.state)
        w0 = _evaluate(self.W, x0)
        mask = None if tensordict is None else tensordict.get("_reset", None)
        old = None if tensordict is None else tensordict.get(k.W, None)
        if mask is not None and old is not None:
            w0 = torch.where(mask.reshape(w0.shape), w0, old.reshape(w0.shape))
        check_finite(w0, x0, "W(x0) at reset", tensordict_reset.get(k.episode_step, None))
        tensordict_reset.set(k.W, w0)
        # declared observation keys must exist at reset too (collector buffers, step_mdp)
        for key in (k.delta_W, k.env_reward, k.shaping):
            tensordict_reset.set(key, torch.zeros_like(w0))
        return tensordict_reset

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Shape stored transitions (shape ``(…)``, with ``"next"``), e.g. a replay batch.

        The env reward is ``next.env_reward`` when present (data from a shaped env: re-shaped,
        not shaped twice), else ``next.reward``.
        """
        if "next" in tensordict.keys():
            nxt = tensordict.get("next")
            k = self.tensor_keys
            reward = nxt.get(k.env_reward, None)
            if reward is None:
                reward = nxt.get(k.reward)
            self._shape(tensordict, nxt, reward)
        return tensordict

    # -- specs
    def transform_observation_spec(self, observation_spec):
        k = self.tensor_keys
        state_spec = observation_spec[k.state]
        shape = (*state_spec.shape[:-1], 1)
        for key in (k.W, k.delta_W, k.env_reward, k.shaping):
            observation_spec[key] = Unbounded(shape=shape, dtype=state_spec.dtype,
                                              device=state_spec.device)
        return observation_spec


class DCLFShapingWrapper(gym.Wrapper):
    """Gymnasium wrapper with the behaviour of :class:`DCLFShaping` (for other RL libraries).

    ``step`` returns the shaped reward; ``info`` gains ``env_reward``, ``shaping``, ``W``
    (W(x')) and ``delta_W`` (W̄(x') − W(x)). W is called once per step (W(x) is cached from the
    previous step or the reset). On a terminating step the kind of termination comes from
    ``success_fn`` when given, else from ``info["success"]`` / ``info["failure"]`` (the ndclf
    Gymnasium envs write both); a termination whose kind is unknown raises :class:`ShapingError`.

    Args:
        env: a ``gymnasium.Env``.
        W: callable ``(B, n) -> (B,)`` on float32 torch tensors.
        beta, mode, gamma, clip, terminal_W: see :func:`shaping_term`.
        state_fn: ``(observation, info) -> state`` (array-like, (n,)); default: ``info["state"]``
            when present, else the observation.
        success_fn: ``(observation, reward, info) -> bool``, called on terminating steps only:
            True for a success, False for a failure (for envs that write no flags).
        schedule: a :class:`~ndclf.rl.settings.BetaScheduleSettings` (or a mapping) scaling the
            term by s(t), t the steps this wrapper has shaped (None: constant).
    """

    def __init__(self, env, W: Callable[[Tensor], Tensor], *, beta: float = 1.0,
                 mode: str = "difference", gamma: float = 0.99, clip: Optional[float] = None,
                 state_fn: Optional[Callable] = None, terminal_W=None,
                 success_fn: Optional[Callable] = None, schedule=None):
        super().__init__(env)
        check_shaping_args(mode, beta, clip)
        self.schedule = _schedule(schedule)
        self.frames = 0  # steps shaped so far, for ``schedule``
        self.W, self.beta, self.mode, self.gamma, self.clip = (
            W, float(beta), mode, float(gamma), clip)
        self.terminal_W = _terminal(terminal_W)
        self.state_fn = state_fn or (lambda obs, info: info.get("state", obs))
        self.success_fn = success_fn
        self._w: Optional[Tensor] = None
        self._steps = 0

    def _value(self, obs, info, where: str) -> Tensor:
        x = torch.as_tensor(self.state_fn(obs, info), dtype=torch.float32).reshape(1, -1)
        w = _evaluate(self.W, x)
        check_finite(w, x, where, torch.tensor([self._steps]))
        return w.reshape(())

    def _kind(self, obs, reward, info) -> tuple[Union[Tensor, None], Union[Tensor, None]]:
        if self.success_fn is not None:
            s = bool(self.success_fn(obs, reward, info))
            return torch.tensor(s), torch.tensor(not s)
        s, f = info.get("success"), info.get("failure")
        return (None if s is None else torch.tensor(bool(s)),
                None if f is None else torch.tensor(bool(f)))

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._steps = 0
        self._w = self._value(obs, info, "W(x0) at reset")
        return obs, info

    def step(self, action):
        if self._w is None:
            raise RuntimeError("call reset() before step()")
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._steps += 1
        w_next = self._value(obs, info, "W(x')")
        success, failure = self._kind(obs, reward, info) if terminated else (None, None)
        w_bar = _terminal_value(w_next, torch.tensor(bool(terminated)), success, failure,
                                self.terminal_W)
        term, delta = _term(self._w, w_bar, self.beta, self.mode, self.gamma, self.clip)
        if self.schedule is not None:
            term = term * self.schedule.factor(self.frames)
            self.frames += 1
        info = dict(info, env_reward=float(reward), shaping=float(term), W=float(w_next),
                    delta_W=float(delta))
        self._w = w_next
        return obs, float(reward) + float(term), terminated, truncated, info
