"""Gymnasium's ``LunarLanderContinuous-v3`` (Box2D) as a TorchRL env that also writes the state.

:func:`make_lunar_lander_env` returns ``TransformedEnv(GymEnv("LunarLanderContinuous-v3"),
LunarLanderState(settings))``. The env keeps its own dynamics, reward, termination (crash or
leaving the screen: −100; coming to rest, Box2D's "asleep": +100) and its 1000-step time limit
(``truncated``). The transform adds, beside ``"observation"`` (float32 ``(*batch, 8)``):

* ``"state"``: float32 ``(*batch, 6)``, (x, y, vx, vy, θ, ω) in the Box2D world's physical units
  (:func:`ndclf.systems.lunar_lander.observation_to_state`), the goal at the origin;
* ``"success"``: bool ``(*batch, 1)``, true only on the step that ends the episode with the
  env's own +100 landing (the lander came to rest, Box2D's "asleep") with both legs on the ground
  and on the pad between the flags, |x| ≤ ``pad_half_width`` m;
* ``"failure"``: bool ``(*batch, 1)``, true on every other termination: a crash or leaving the
  screen (the env's −100), or coming to rest off the pad. Every termination is exactly one of
  success or failure; truncation (the time limit) is neither, and so is a lander that touches down
  without the episode ending (it may still tip over and crash);
* ``"distance"``: float32 ``(*batch, 1)``, ‖(x, y)‖ in m.

Actions are the env's own, in ``[-1, 1]²`` (a ``Bounded`` spec): unlike the Dubins car and drone
envs the map onto the controls is not affine (the engines have dead zones; see
:func:`ndclf.systems.lunar_lander.action_to_control` for the exact control each action applies).
"""

from __future__ import annotations

from functools import partial
from typing import Optional

import torch
from tensordict import TensorDictBase
from torchrl.data import Composite
from torchrl.envs import GymEnv, GymWrapper, Transform, TransformedEnv, VecGymEnvTransform

from ndclf.rl.gym_shaping import add_state_specs
from ndclf.systems.lunar_lander import ENV_ID, LunarLanderEnvSettings, observation_to_state

#: reward Gymnasium gives on the step where the lander comes to rest (it replaces the step's
#: shaping reward, so it is exact); a crash or leaving the screen gives −LANDING_REWARD
LANDING_REWARD = 100.0


def landed(observation: torch.Tensor, state: torch.Tensor,
           settings: LunarLanderEnvSettings) -> torch.Tensor:
    """Touched down: both legs in contact, speed ≤ ``success_speed``, |ω| ≤
    ``success_angular_speed``, on the pad; observations ``(..., 8)``, states ``(..., 6)`` -> bool
    ``(..., 1)``. A diagnostic of one state, not the success criterion: it may hold on steps
    before a crash (see :func:`termination_kind`)."""
    legs = (observation[..., 6] > 0.5) & (observation[..., 7] > 0.5)
    slow = torch.linalg.vector_norm(state[..., 2:4], dim=-1) <= settings.success_speed
    still = state[..., 5].abs() <= settings.success_angular_speed
    on_pad = state[..., 0].abs() <= settings.pad_half_width
    return (legs & slow & still & on_pad).unsqueeze(-1)


def termination_kind(observation: torch.Tensor, state: torch.Tensor, reward: torch.Tensor,
                     terminated: torch.Tensor, settings: LunarLanderEnvSettings
                     ) -> tuple[torch.Tensor, torch.Tensor]:
    """``(success, failure)``, bool ``(..., 1)`` each, of a step (module docstring).

    Args:
        observation: ``(..., 8)`` after the step; state: ``(..., 6)`` after the step.
        reward: the env's own reward of the step, ``(..., 1)``: exactly +100 when the lander came
            to rest.
        terminated: ``(..., 1)``, the env's termination flag.
    """
    term = terminated.bool().reshape(*state.shape[:-1], 1)
    at_rest = (reward.reshape(term.shape) - LANDING_REWARD).abs() < 1e-3
    legs = (observation[..., 6] > 0.5) & (observation[..., 7] > 0.5)
    on_pad = state[..., 0].abs() <= settings.pad_half_width
    success = term & at_rest & (legs & on_pad).unsqueeze(-1)
    return success, term & ~success


def distance_to_goal(state: torch.Tensor) -> torch.Tensor:
    """‖(x, y)‖ in m from model states ``(..., 6)``: ``(...,)``."""
    return torch.linalg.vector_norm(state[..., 0:2], dim=-1)


class LunarLanderState(Transform):
    """Writes ``"state"``, ``"success"``, ``"failure"`` and ``"distance"`` from ``"observation"``,
    the env's ``"reward"`` and ``"terminated"`` (module docstring). Must come before any reward
    transform (it reads the env's own reward)."""

    def __init__(self, settings: Optional[LunarLanderEnvSettings] = None):
        super().__init__(in_keys=["observation", "reward", "terminated"],
                         out_keys=["state", "success", "failure", "distance"])
        self.settings = settings if settings is not None else LunarLanderEnvSettings()

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        obs = next_tensordict.get("observation")
        state = observation_to_state(obs).to(torch.float32)
        next_tensordict.set("state", state)
        reward = next_tensordict.get("reward", None)
        terminated = next_tensordict.get("terminated", None)
        # a reset (no step), or a step where no copy terminated: both flags false, which is
        # what termination_kind gives then (each flag is `term & ...`), without its dozen ops
        if reward is None or terminated is None or not bool(terminated.any()):
            success = torch.zeros(*state.shape[:-1], 1, dtype=torch.bool, device=state.device)
            failure = success.clone()
        else:
            success, failure = termination_kind(obs, state, reward, terminated, self.settings)
        next_tensordict.set("success", success)
        next_tensordict.set("failure", failure)
        next_tensordict.set("distance", distance_to_goal(state).unsqueeze(-1))
        return next_tensordict

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Apply to stored data (e.g. a replay batch) holding ``"observation"`` (and, for the
        flags, the env's ``"reward"`` and ``"terminated"``: in ``"next"`` for transitions)."""
        if "next" in tensordict.keys():
            self._call(tensordict.get("next"))
            return tensordict
        return self._call(tensordict)

    def _reset(self, tensordict: TensorDictBase,
               tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict_reset)  # not terminated at reset: both flags false

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        return add_state_specs(observation_spec, 6)


class _VecGymFullReset(VecGymEnvTransform):
    """TorchRL's ``VecGymEnvTransform`` (the auto-reset bookkeeping of a Gymnasium vector env),
    except that a reset without a ``"_reset"`` mask is a full reset.

    TorchRL's transform reads the previous step's done mask as the copies to reset when the reset
    names none: after a step that ended only some copies, ``env.set_seed(seed); env.reset()``
    resets every Gymnasium copy at the seeded starts (the wrapper does a full reset when no mask
    is given) but hands back the *previous step's* observations of every copy. That is what an
    evaluation on a reused env does (:func:`ndclf.rl.evaluation.evaluate` ends when each copy has
    ended once, usually not all on one step): its first action was computed from a stale
    observation, and ``ndclf control``'s second rollout and certified-start count read stale
    states. Here a reset without a mask returns what the Gymnasium reset returned and clears the
    memo; partial resets (the collectors' ``step_and_maybe_reset``, which always passes the mask)
    are TorchRL's, unchanged.
    """

    def _reset(self, tensordict, tensordict_reset):
        if (not self.native_autoreset and self._memo.get("done") is not None
                and (tensordict is None or "_reset" not in tensordict.keys())):
            self._memo["done"] = None
            self._memo["saved_next"] = None
            tensordict_reset.pop(self.final_name, None)
            return tensordict_reset
        return super()._reset(tensordict, tensordict_reset)


def _vector_env(num_envs: int, kwargs: dict):
    """Gymnasium's ``SyncVectorEnv`` of ``num_envs`` copies in SAME_STEP auto-reset mode.

    TorchRL's ``GymEnv(..., num_envs=N)`` builds an ``AsyncVectorEnv`` in Gymnasium's default
    NEXT_STEP auto-reset mode, which TorchRL does not support: its terminal-observation reader finds
    no ``final_obs`` in the info and writes zeros in place of the true last observation (state 0,
    ``distance`` 0), and a partial reset hands back the old terminal observation as the new root
    (the true reset only happens, action ignored and reward 0, on the next step). In SAME_STEP mode
    Gymnasium resets a finished copy within the step and puts its last observation in
    ``info["final_obs"]``; TorchRL's ``VecGymEnvTransform`` swaps it into ``"next"`` and hands the
    reset observation out at the next (partial) reset. DISABLED would refuse to step a finished
    copy, which :func:`ndclf.rl.evaluation.evaluate` does (it ignores those steps).
    """
    import gymnasium
    from gymnasium.vector import AutoresetMode, SyncVectorEnv

    return SyncVectorEnv([partial(gymnasium.make, ENV_ID, **kwargs)] * num_envs,
                         autoreset_mode=AutoresetMode.SAME_STEP)


def make_lunar_lander_env(num_envs: int = 1, settings: Optional[LunarLanderEnvSettings] = None,
                          device="cpu", seed: Optional[int] = None,
                          compile: bool = False) -> TransformedEnv:
    """``LunarLanderContinuous-v3`` with the :class:`LunarLanderState` transform: the
    ``env_factory`` of the Lunar Lander's system definition (``ndclf.rl.envs.make_env`` calls it
    with keyword arguments and validated settings).

    Args:
        num_envs: 1 for one env (batch ``()``) or N > 1 for Gymnasium's ``SyncVectorEnv`` (batch
            ``(N,)``, stepped in the same process, SAME_STEP auto-reset: see :func:`_vector_env`).
        settings: validated :class:`~ndclf.systems.lunar_lander.LunarLanderEnvSettings` (None:
            the defaults).
        device: device of the returned tensors (the simulation runs in Box2D on the CPU); the
            CPU gives a device-less env (its tensors on the CPU).
        seed: passed to ``env.set_seed`` (None: Gymnasium's own seeding).
        compile: ignored (the physics is Box2D's).
    """
    if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
        raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
    s = settings if settings is not None else LunarLanderEnvSettings()
    kwargs = dict(continuous=True, enable_wind=s.enable_wind, max_episode_steps=s.max_steps)
    # on the CPU the env is device-less (TensorDicts without a device, their tensors on the
    # CPU, as Gymnasium's numpy arrays convert): TorchRL then skips casting every step's output
    # to the device, about 20 us of a step (the same numbers)
    device = None if torch.device(device).type == "cpu" else device
    if num_envs > 1:
        base = GymWrapper(_vector_env(num_envs, kwargs), device=device)
    else:
        base = GymEnv(ENV_ID, device=device, **kwargs)
    if isinstance(base, TransformedEnv):  # the vector env comes wrapped in VecGymEnvTransform
        env = TransformedEnv(base.base_env, _VecGymFullReset())
        env.append_transform(LunarLanderState(s))
    else:
        env = TransformedEnv(base, LunarLanderState(s))
    if seed is not None:
        env.set_seed(seed)
    return env

