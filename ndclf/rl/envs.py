"""The batched TorchRL env over any system's task (:class:`SystemEnv`), and :func:`make_env`.

One environment object holds ``num_envs`` independent copies of a system in one tensor of shape
``(num_envs, n)`` on any device, and integrates the very ``ControlAffineSystem`` that the grid
solver and the networks use (``ndclf.systems``). The task of each system (start distribution,
goal, costs, termination) is a :class:`~ndclf.systems.task.ControlTask` of pure tensor functions,
defined in the system's own file (``ndclf/systems/dubins.py``, ``drone.py``, or a user's file named
by a spec such as ``"my_robot.py:make_system"``) and shared with the single Gymnasium versions in
:mod:`ndclf.rl.gym_envs`. :func:`make_env` builds the env of any system from its definition
(:class:`~ndclf.systems.definition.SystemDefinition`): a ``SystemEnv`` over its task, or what its
``env_factory`` returns (Lunar Lander: :mod:`ndclf.rl.lunar_lander_env`).

Conventions (the contract of docs/architecture.md):

* actions ``a`` are in ``[-1, 1]^m`` (a ``Bounded`` spec); the env clips them to that box and maps
  them affinely onto the control box, ``u = c + r·a`` with centre ``c`` and half-range ``r``;
* integration: one classical RK4 step of ``ẋ = f(x) + G(x)u`` with ``u`` held over the step,
  ``dt = 0.01`` s by default; periodic axes (the Dubins heading) are wrapped after the step;
* every step writes, under ``"next"``: ``"observation"`` (float32), ``"state"`` (float32,
  ``(N, n)``, physical units, paper state order), ``"success"`` (bool ``(N, 1)``: the goal
  criterion holds at the new state), ``"failure"`` (bool ``(N, 1)``: the new state left the box;
  every termination is exactly one of success or failure), ``"distance"`` (float32 ``(N, 1)``,
  metres to the goal position), ``"episode_step"`` (int64 ``(N, 1)``, steps taken since the reset),
  ``"reward"`` (float32 ``(N, 1)``) and bool ``(N, 1)`` ``"done"``, ``"terminated"``,
  ``"truncated"``;
* reward ``r_k = −cost_scale·ℓ(x_k)`` with ℓ the cost at the pre-step state, plus
  ``success_bonus`` when the new state meets the goal, minus ``exit_penalty`` when it leaves the
  system's state box;
* success and leaving the box terminate (``terminated = True``); reaching ``max_steps`` truncates
  (``truncated = True, terminated = False``, the value should be bootstrapped);
* ``reset`` honours TorchRL's ``"_reset"`` mask (only the flagged copies restart), so collectors
  and ``env.rollout(..., break_when_any_done=False)`` auto-reset finished copies;
* seeding: a ``torch.Generator`` on the env's device draws every start; same seed, same rollout.

The exit penalty defaults to ``cost_scale · ℓ_max · max_steps`` where ℓ_max is the largest cost in
the state box. That bounds the cost the agent avoids by leaving, both undiscounted over the rest of
the episode and discounted over an infinite (bootstrapped) horizon for any RL discount
``γ ≤ 1 − 1/max_steps``, so ending an episode early by leaving never pays.
"""

from __future__ import annotations

from typing import Optional

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Categorical, Composite, Unbounded, Bounded
from torchrl.envs import EnvBase

import importlib

from ndclf.systems.base import ControlAffineSystem
from ndclf.systems.registry import SYSTEM_NAMES, get_definition
from ndclf.systems.task import ControlTask

Tensor = torch.Tensor

__all__ = ["SystemEnv", "make_env", "make_env_settings", "env_definition"]


# ---------------------------------------------------------------------------- the TorchRL env
class SystemEnv(EnvBase):
    """A batch of ``num_envs`` independent copies of a :class:`ControlTask` (see module docstring).

    The whole MDP state travels in the tensordict (``"state"``, ``"episode_step"``), so the env
    holds no per-copy state besides its random generator.

    Args:
        task: the task (system, settings).
        num_envs: N, the batch size (the env's ``batch_size`` is ``(N,)``).
        device: where states live and are integrated.
        seed: seed of the start-state generator (None: drawn from torch's global generator).
        compile: run the transition through ``torch.compile`` (fuses the RK4 step into a few
            kernels: ~3x faster at batch 4096 on CPU, after a one-off compile of 15-60 s; results
            agree with eager to float32 rounding).
    """

    _batch_locked = True

    def __init__(self, task: ControlTask, num_envs: int = 1, device="cpu",
                 seed: Optional[int] = None, compile: bool = False):
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        super().__init__(device=device, batch_size=torch.Size([num_envs]))
        if not isinstance(compile, bool):
            raise ValueError(f"compile must be True or False, got {compile!r}")
        self.task = task
        self.num_envs = num_envs
        self._transition = torch.compile(task.step, dynamic=False) if compile else task.step
        self._make_specs()
        self.rng: Optional[torch.Generator] = None
        if seed is None:
            seed = int(torch.empty((), dtype=torch.int64).random_().item())
        self.set_seed(seed)

    @property
    def settings(self):
        """The task's settings dataclass."""
        return self.task.settings

    @property
    def system(self) -> ControlAffineSystem:
        """The integrated model (the same object the solver and networks use)."""
        return self.task.system

    def _make_specs(self) -> None:
        N, n, m, dev = self.num_envs, self.task.state_dim, self.task.control_dim, self.device
        flag = lambda: Categorical(2, shape=(N, 1), dtype=torch.bool, device=dev)  # noqa: E731
        self.observation_spec = Composite(
            observation=Unbounded(shape=(N, self.task.observation_dim), dtype=torch.float32,
                                  device=dev),
            state=Unbounded(shape=(N, n), dtype=torch.float32, device=dev),
            success=flag(),
            failure=flag(),
            distance=Unbounded(shape=(N, 1), dtype=torch.float32, device=dev),
            episode_step=Unbounded(shape=(N, 1), dtype=torch.int64, device=dev),
            shape=(N,), device=dev)
        self.action_spec = Bounded(low=-1.0, high=1.0, shape=(N, m), dtype=torch.float32,
                                   device=dev)
        self.reward_spec = Unbounded(shape=(N, 1), dtype=torch.float32, device=dev)
        self.done_spec = Composite(done=flag(), terminated=flag(), truncated=flag(), shape=(N,),
                                   device=dev)

    def _set_seed(self, seed: Optional[int]) -> None:
        rng = torch.Generator(device=self.device)
        rng.manual_seed(int(seed) if seed is not None else 0)
        self.rng = rng

    def distance_to_goal(self, state: Tensor) -> Tensor:
        """Distance of the position to the goal position, m: states ``(..., n)`` -> ``(...,)``."""
        return self.task.distance_to_goal(state)

    def _out(self, state, success, failure, steps, terminated, truncated,
             reward=None) -> TensorDict:
        out = {
            "observation": self.task.observation(state),
            "state": state,
            "success": success,
            "failure": failure,
            "distance": self.task.distance_to_goal(state).unsqueeze(-1),
            "episode_step": steps,
            "terminated": terminated,
            "truncated": truncated,
            "done": terminated | truncated,
        }
        if reward is not None:
            out["reward"] = reward
        return TensorDict(out, batch_size=self.batch_size, device=self.device)

    def _reset(self, tensordict: Optional[TensorDictBase] = None, **kwargs) -> TensorDictBase:
        # Fresh starts are drawn for every copy, whatever the "_reset" mask: EnvBase.reset keeps
        # the copies that were not flagged, and a fixed draw per reset keeps seeding simple.
        N = self.num_envs
        state = self.task.sample_initial_states(N, self.rng, device=self.device)
        false = torch.zeros(N, 1, dtype=torch.bool, device=self.device)
        steps = torch.zeros(N, 1, dtype=torch.int64, device=self.device)
        return self._out(state, self.task.success(state), false.clone(), steps, false,
                         false.clone())

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        r = self._transition(tensordict.get("state"), tensordict.get("action"),
                             tensordict.get("episode_step"))
        return self._out(r["state"], r["success"], r["failure"], r["steps"], r["terminated"],
                         r["truncated"], r["reward"])


def env_definition(name: str):
    """The :class:`~ndclf.systems.definition.SystemDefinition` of env ``name`` (a built-in
    system name or a system spec), checked to have an RL env.

    Raises:
        ValueError: the name names no system, or a system without an RL env.
    """
    try:
        definition = get_definition(name)
    except KeyError as exc:
        raise ValueError(f"unknown env name {name!r}; allowed: "
                         f"{', '.join(map(repr, SYSTEM_NAMES))} or a system spec with a task "
                         f"({exc})") from None
    if not definition.has_env:
        raise ValueError(f"system {name!r} defines no RL task: its make_system must return a "
                         f"SystemDefinition with task= and env_settings= (see "
                         f"docs/own-system.md)")
    return definition


def make_env_settings(name: str, settings=None, where: str = "rl.env"):
    """Validated settings of env ``name`` from None, its dataclass or a mapping of its fields
    (:meth:`~ndclf.systems.definition.SystemDefinition.settings`; a config has them already, as
    ``cfg.env_settings``)."""
    return env_definition(name).settings(settings, where)


def _factory(spec):
    """The env factory a definition names: a callable, or a ``"package.module:function"``."""
    if callable(spec):
        return spec
    module, func = spec.rsplit(":", 1)
    return getattr(importlib.import_module(module), func)


def make_env(name: str, num_envs: int = 1, settings=None, device="cpu",
             seed: Optional[int] = None, compile: bool = False) -> EnvBase:
    """The environment ``name`` with ``num_envs`` copies.

    Args:
        name: a built-in system name (``"dubins"`` | ``"drone"`` | ``"lunar_lander"``) or a
            system spec (``"pkg.module:function"``, ``"/abs/path/file.py:function"``) whose
            definition has an RL env: a :class:`SystemEnv` over its task, or what its
            ``env_factory`` builds (Lunar Lander: Gymnasium's Box2D env,
            :func:`ndclf.rl.lunar_lander_env.make_lunar_lander_env`).
        num_envs: batch size N (Lunar Lander: N > 1 is Gymnasium's vector env in one process).
        settings: the env's settings dataclass, a mapping of its fields, or None (defaults);
            checked here (a config's ``cfg.env_settings`` is already).
        device: torch device of the states (Lunar Lander: of the returned tensors; Box2D runs on
            the CPU).
        seed: start-state seed (None: drawn from torch's global generator).
        compile: ``torch.compile`` the transition of the batched envs (see :class:`SystemEnv`);
            ignored by an env factory whose physics is not torch (Lunar Lander).
    Raises:
        ValueError: unknown name (lists the allowed ones), bad settings or num_envs.
    """
    definition = env_definition(name)
    if definition.env_factory is not None:
        return _factory(definition.env_factory)(num_envs=num_envs,
                                                settings=definition.settings(settings),
                                                device=device, seed=seed, compile=compile)
    return SystemEnv(definition.make_task(settings), num_envs, device, seed, compile)
