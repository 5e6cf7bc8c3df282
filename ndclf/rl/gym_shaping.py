"""Shape a Gymnasium env someone else wrote: :func:`make_shaped_env`.

The env keeps its own dynamics, reward, termination and time limit. The caller gives W (any
callable from model states ``(B, n)`` to ``(B,)``: a DCLF, a grid, a ``ValueGrid``), ``state_fn``
(observation ``(..., d)`` -> model state ``(..., n)``, torch tensors, physical units — as
:func:`ndclf.systems.lunar_lander.observation_to_state` does for Lunar Lander) and, when the env
terminates episodes, ``success_fn`` saying which terminations are successes. The terminal semantics
are those of :mod:`ndclf.rl.shaping`: on a success W(x') counts as 0 (``terminal_W``), on a failure
W(x') is kept; without ``success_fn`` every termination is a failure. Truncations (time limits)
always keep W(x').

With ``library="torchrl"`` the result is ``TransformedEnv(GymEnv(env_id), Compose(ObservationState,
[ActionScaling], DCLFShaping))``: :class:`ObservationState` writes ``"state"``, ``"success"``,
``"failure"`` and ``"distance"`` (the norm of the state, for the evaluation's final distance) beside
``"observation"``. With ``library="gymnasium"`` it is the Gymnasium env wrapped in
:class:`~ndclf.rl.shaping.DCLFShapingWrapper` (rewards shaped; ``info`` gains ``W``, ``delta_W``…).
"""

from __future__ import annotations

import math
import numbers
from typing import Callable, Optional

import torch
from tensordict import TensorDictBase
from torchrl.data import Categorical, Composite, Unbounded
from torchrl.envs import Transform

Tensor = torch.Tensor
StateFn = Callable[[Tensor], Tensor]
SuccessFn = Callable[[Tensor, Tensor], Tensor]
LIBRARIES = ("torchrl", "gymnasium")


class ObservationState(Transform):
    """Writes ``"state"`` = state_fn(observation) and the kind of every termination.

    ``"success"`` (bool ``(*batch, 1)``) is ``success_fn(observation, reward)`` on terminating
    steps (False elsewhere, and everywhere without ``success_fn``); ``"failure"`` is
    ``terminated & ~success``. ``"distance"`` is ‖state − goal‖ (``goal`` default the origin).

    Args:
        state_fn: observations ``(..., d)`` -> states ``(..., n)`` (torch, any float dtype).
        state_dim: n. success_fn: ``(observation, reward) -> bool (..., 1)`` or None.
        goal: the goal state for ``"distance"`` (length n; default the origin).
    """

    def __init__(self, state_fn: StateFn, state_dim: int, success_fn: Optional[SuccessFn] = None,
                 goal=None):
        super().__init__(in_keys=["observation"],
                         out_keys=["state", "success", "failure", "distance"])
        if not callable(state_fn):
            raise TypeError("state_fn must be a callable observation -> state")
        if success_fn is not None and not callable(success_fn):
            raise TypeError("success_fn must be a callable (observation, reward) -> bool or None")
        self.state_fn, self.success_fn, self.state_dim = state_fn, success_fn, int(state_dim)
        self.goal = torch.zeros(self.state_dim) if goal is None else torch.as_tensor(
            goal, dtype=torch.float32)

    def _state(self, obs: Tensor) -> Tensor:
        state = torch.as_tensor(self.state_fn(obs)).to(torch.float32)
        if state.shape != (*obs.shape[:-1], self.state_dim):
            raise ValueError(f"state_fn must map observations {tuple(obs.shape)} to states "
                             f"{(*obs.shape[:-1], self.state_dim)}, got {tuple(state.shape)}")
        return state

    def _write(self, td: TensorDictBase, terminated: Optional[Tensor], reward) -> TensorDictBase:
        obs = td.get("observation")
        state = self._state(obs)
        shape = (*obs.shape[:-1], 1)
        success = torch.zeros(shape, dtype=torch.bool, device=obs.device)
        term = (torch.zeros_like(success) if terminated is None
                else terminated.reshape(shape).bool())
        if self.success_fn is not None and reward is not None and bool(term.any()):
            success = torch.as_tensor(self.success_fn(obs, reward)).reshape(shape).bool() & term
        td.set("state", state)
        td.set("success", success)
        td.set("failure", term & ~success)
        td.set("distance", torch.linalg.vector_norm(state - self.goal.to(state.device), dim=-1,
                                                    keepdim=True))
        return td

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        return self._write(next_tensordict, next_tensordict.get("terminated", None),
                           next_tensordict.get("reward", None))

    def _reset(self, tensordict: TensorDictBase,
               tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._write(tensordict_reset, None, None)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Apply to stored data holding ``"observation"`` (no termination kinds)."""
        return self._write(tensordict, None, None)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        return add_state_specs(observation_spec, self.state_dim)


def add_state_specs(observation_spec: Composite, state_dim: int) -> Composite:
    """``observation_spec`` with the keys a state transform writes beside the observation:
    ``"state"`` (float32, ``state_dim`` wide), ``"success"`` / ``"failure"`` (bool flags) and
    ``"distance"`` (float32), each of the spec's batch shape and device."""
    shape, device = observation_spec.shape, observation_spec.device
    observation_spec["state"] = Unbounded(shape=(*shape, state_dim), dtype=torch.float32,
                                          device=device)
    for key in ("success", "failure"):
        observation_spec[key] = Categorical(2, shape=(*shape, 1), dtype=torch.bool, device=device)
    observation_spec["distance"] = Unbounded(shape=(*shape, 1), dtype=torch.float32,
                                             device=device)
    return observation_spec


def _real(name: str, value, lo: float, hi: float = math.inf, *, lo_open=False,
          allow_none=False) -> Optional[float]:
    """``value`` as a float if it is a finite real number in the range, else ValueError naming
    ``name`` (a bool, a string such as ``"10"``, NaN and ±inf are refused)."""
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a finite number, got {value!r} "
                         f"({type(value).__name__})")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    if (v <= lo if lo_open else v < lo) or v > hi:
        raise ValueError(f"{name} must be in {'(' if lo_open else '['}{lo}, {hi}"
                         f"{']' if math.isfinite(hi) else ')'}, got {value!r}")
    return v


def check_arguments(*, W, state_fn, beta, mode, library, gamma, clip, success_fn=None,
                    scale_actions=False) -> tuple[float, float, Optional[float]]:
    """The arguments of :func:`make_shaped_env` checked before any env is built; returns
    ``(beta, gamma, clip)`` as floats (clip None or a float).

    Raises:
        ValueError: ``library`` or ``mode`` not one of the allowed ones; ``beta`` not a finite
            number >= 0; ``gamma`` not a finite number in [0, 1]; ``clip`` not None or a
            finite number > 0 (each message names the argument and what is allowed).
        TypeError: ``W`` or ``state_fn`` not callable, ``success_fn`` neither None nor
            callable, ``scale_actions`` not a bool.
    """
    from ndclf.rl.settings import SHAPING_MODES

    if library not in LIBRARIES:
        raise ValueError(f"library must be one of {', '.join(map(repr, LIBRARIES))}; got "
                         f"{library!r}")
    if mode not in SHAPING_MODES:
        raise ValueError(f"mode must be one of {', '.join(map(repr, SHAPING_MODES))}; got "
                         f"{mode!r}")
    if not callable(W):
        raise TypeError("W must be a callable states (B, n) -> (B,)")
    if not callable(state_fn):
        raise TypeError("state_fn must be a callable observation -> state")
    if success_fn is not None and not callable(success_fn):
        raise TypeError("success_fn must be a callable (observation, reward) -> bool or None")
    if not isinstance(scale_actions, bool):
        raise TypeError(f"scale_actions must be true or false, got {scale_actions!r}")
    return (_real("beta", beta, 0.0), _real("gamma", gamma, 0.0, 1.0),
            _real("clip", clip, 0.0, lo_open=True, allow_none=True))


def _never_success(obs, reward, info) -> bool:
    """Without ``success_fn`` every termination is a failure."""
    return False


_SHAPED_GYM_ENV = None


def shaped_gym_env_class():
    """``ShapedGymEnv``: :class:`~ndclf.rl.shaping.DCLFShapingWrapper` that records its
    constructor arguments, as Gymnasium's own wrappers do, so ``env.spec`` lists it and
    ``env.spec.make()`` rebuilds the shaped env (``gymnasium.utils.env_checker.check_env``
    needs both); what :func:`make_shaped_env` returns with ``library="gymnasium"``. Built once,
    on first use (the shaping module and Gymnasium load lazily); also importable as
    ``ndclf.rl.gym_shaping.ShapedGymEnv``."""
    global _SHAPED_GYM_ENV
    if _SHAPED_GYM_ENV is None:
        import gymnasium as gym

        from ndclf.rl.shaping import DCLFShapingWrapper

        class ShapedGymEnv(DCLFShapingWrapper, gym.utils.RecordConstructorArgs):
            __doc__ = shaped_gym_env_class.__doc__

            def __init__(self, env, W, **kwargs):
                gym.utils.RecordConstructorArgs.__init__(self, W=W, **kwargs)
                DCLFShapingWrapper.__init__(self, env, W, **kwargs)

        ShapedGymEnv.__qualname__ = "ShapedGymEnv"  # found by name (module __getattr__)
        _SHAPED_GYM_ENV = ShapedGymEnv
    return _SHAPED_GYM_ENV


def __getattr__(name: str):
    if name == "ShapedGymEnv":
        return shaped_gym_env_class()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _gym_make(env_id: str, env_kwargs: dict):
    """``gymnasium.make(env_id, **env_kwargs)``; an ``ndclf/…`` id registers ndclf's envs first
    (:mod:`ndclf.rl.gym_envs`), and an id Gymnasium does not know is a ValueError saying how
    ids are registered (Gymnasium's NamespaceNotFound names no fix)."""
    import gymnasium as gym
    if isinstance(env_id, str) and env_id.startswith("ndclf/"):
        import ndclf.rl.gym_envs  # noqa: F401 - registers ndclf/Dubins-v0, ndclf/Drone-v0
    try:
        return gym.make(env_id, **env_kwargs)
    except (gym.error.NamespaceNotFound, gym.error.NameNotFound) as exc:
        raise ValueError(f"Gymnasium does not know the env id {env_id!r} ({exc}); ndclf's own "
                         f"ids ({', '.join(_ndclf_ids())}) are registered by `import "
                         f"ndclf.rl.gym_envs` (or use 'ndclf.rl.gym_envs:ndclf/Dubins-v0'), "
                         f"another package's by importing that package") from None


def _ndclf_ids() -> list:
    from ndclf.rl.gym_envs import DRONE_ID, DUBINS_ID
    return [DUBINS_ID, DRONE_ID]


def _probe_state(env_id: str, state_fn: StateFn, env_kwargs: dict) -> Tensor:
    """``state_fn`` of the env's first observation (seed 0): the state ``(1, n)``.

    Raises:
        ValueError: ``state_fn`` does not map a batch of one observation to ``(1, n)``.
    """
    probe = _gym_make(env_id, env_kwargs)
    try:
        obs, _ = probe.reset(seed=0)
    finally:
        probe.close()
    state = torch.as_tensor(state_fn(torch.as_tensor(obs, dtype=torch.float32).unsqueeze(0)))
    if state.ndim != 2 or state.shape[0] != 1:
        raise ValueError(f"state_fn must map observations (batch, d) to states (batch, n), got "
                         f"{tuple(state.shape)} for one observation")
    return state


def _state_dim(env_id: str, state_fn: StateFn, env_kwargs: dict) -> int:
    return int(_probe_state(env_id, state_fn, env_kwargs).shape[-1])


def _check_W_takes(W, state: Tensor) -> None:
    """W evaluated once on the probe state ``(1, n)`` of ``state_fn``: it must give ``(1,)``.

    Raises:
        ValueError: W fails on states of that dimension or gives another shape (both named).
    """
    n = int(state.shape[-1])
    try:
        with torch.no_grad():
            value = torch.as_tensor(W(state.to(torch.float32)))
    except (ValueError, RuntimeError, IndexError, TypeError) as exc:
        raise ValueError(f"state_fn gives states of dimension {n}, and W fails on them "
                         f"({type(exc).__name__}: {exc}); state_fn must return the states W "
                         f"takes") from None
    if tuple(value.shape) != (1,):
        raise ValueError(f"W must map states (B, n) to (B,); got {tuple(value.shape)} for one "
                         f"state of dimension {n} from state_fn")


def make_shaped_env(env_id: str, *, W: Callable[[Tensor], Tensor], state_fn: StateFn,
                    beta: float = 1.0, mode: str = "difference", library: str = "torchrl",
                    gamma: float = 0.99, clip: Optional[float] = None, terminal_W=None,
                    success_fn: Optional[SuccessFn] = None, scale_actions: bool = False,
                    device="cpu", seed: Optional[int] = None, **env_kwargs):
    """A Gymnasium env ``env_id`` with ΔW reward shaping (module docstring).

    Args:
        env_id: a registered Gymnasium id (``"Pendulum-v1"``).
        W: callable model states ``(B, n)`` -> ``(B,)``.
        state_fn: observations ``(..., d)`` -> model states ``(..., n)`` (torch tensors).
        beta, mode, gamma, clip, terminal_W: as :class:`~ndclf.rl.shaping.DCLFShaping` (``gamma``
            is used by the potential mode only).
        library: ``"torchrl"`` (a ``TransformedEnv``) or ``"gymnasium"`` (a ``gymnasium.Env``).
        success_fn: ``(observation, reward) -> bool`` on terminating steps (torch tensors; for
            ``"gymnasium"`` one observation and a float reward); None: every termination is a
            failure.
        scale_actions: expose actions in ``[-1, 1]^m`` mapped affinely onto the env's box.
        device: device of the TorchRL env's tensors. seed: ``env.set_seed`` (torchrl) or the
            first ``reset(seed=...)`` (gymnasium).
        **env_kwargs: passed to ``GymEnv`` / ``gymnasium.make``.
    Raises:
        ValueError: unknown ``library`` or mode; beta, gamma or clip not a finite number in its
            range (:func:`check_arguments`, naming the argument); a ``state_fn`` of the wrong
            shape, or whose states W cannot take (W is called once on the first observation's
            state, here). TypeError: W, state_fn or success_fn not callable.
    """
    from ndclf.rl.shaping import DCLFShaping, check_shaping_args

    beta, gamma, clip = check_arguments(W=W, state_fn=state_fn, beta=beta, mode=mode,
                                        library=library, gamma=gamma, clip=clip,
                                        success_fn=success_fn, scale_actions=scale_actions)
    check_shaping_args(mode, beta, clip)
    probe = _probe_state(env_id, state_fn, env_kwargs)
    _check_W_takes(W, probe)  # at construction, not at the first step
    state_dim = int(probe.shape[-1])
    if library == "gymnasium":
        import gymnasium as gym
        env = _gym_make(env_id, env_kwargs)
        if scale_actions:
            env = gym.wrappers.RescaleAction(env, -1.0, 1.0)

        def gym_state(obs, info):
            return state_fn(torch.as_tensor(obs, dtype=torch.float32).unsqueeze(0))[0]

        gym_success = None if success_fn is None else (
            lambda obs, reward, info: bool(success_fn(
                torch.as_tensor(obs, dtype=torch.float32).unsqueeze(0),
                torch.tensor([[float(reward)]]))))
        wrapped = shaped_gym_env_class()(env, W, beta=beta, mode=mode, gamma=gamma, clip=clip,
                               state_fn=gym_state, terminal_W=terminal_W,
                               success_fn=gym_success if gym_success else _never_success)
        if seed is not None:
            wrapped.reset(seed=seed)
        return wrapped

    env = make_state_env(env_id, state_fn=state_fn, success_fn=success_fn,
                         scale_actions=scale_actions, device=device, state_dim=state_dim,
                         **env_kwargs)
    env.append_transform(DCLFShaping(W, beta=beta, mode=mode, gamma=gamma, clip=clip,
                                     terminal_W=terminal_W))
    if seed is not None:
        env.set_seed(seed)
    return env


def make_state_env(env_id: str, *, state_fn: StateFn, success_fn: Optional[SuccessFn] = None,
                   scale_actions: bool = False, device="cpu", seed: Optional[int] = None,
                   state_dim: Optional[int] = None, **env_kwargs):
    """The unshaped part of :func:`make_shaped_env` (``library="torchrl"``): ``GymEnv(env_id)``
    with :class:`ObservationState` (and ``ActionScaling`` with ``scale_actions``). Appending
    ``DCLFShaping(W, ...)`` to it gives exactly the env :func:`make_shaped_env` returns; the
    unshaped baseline of a comparison uses it as is."""
    from torchrl.envs import ActionScaling, GymEnv, TransformedEnv

    if state_dim is None:
        state_dim = _state_dim(env_id, state_fn, env_kwargs)
    env = TransformedEnv(GymEnv(env_id, device=device, **env_kwargs),
                         ObservationState(state_fn, state_dim, success_fn))
    if scale_actions:
        env.append_transform(ActionScaling())
    if seed is not None:
        env.set_seed(seed)
    return env
