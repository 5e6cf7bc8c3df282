"""What a system file provides: the model, and optionally its RL env, settings and hooks.

A system — built in or a user's own — is one Python file whose factory function (``make_system``
by convention) returns either a :class:`~ndclf.systems.ControlAffineSystem` (enough for ``ndclf
solve``, ``fit`` and ``check``) or a :class:`SystemDefinition` that adds the RL env (needed by
``ndclf train`` and ``ndclf.rl.envs.make_env``)::

    def make_system() -> SystemDefinition:
        model = ControlAffineSystem(..., name="my_robot", state_lo=..., state_hi=...,
                                    decomposition=[SubsystemSpec(...), ...])
        return SystemDefinition(model, task=lambda settings: MyTask(model, settings),
                                env_settings=MyTaskSettings)

``env_settings`` is the dataclass of the config's ``rl.env`` section: the config loader parses
the section into it once (:func:`ndclf.validation.from_dict`), and ``task`` maps that validated
object to a :class:`~ndclf.systems.task.ControlTask`, run by the batched TorchRL env
(:class:`ndclf.rl.envs.SystemEnv`). A system whose env is not a ``ControlTask`` (Lunar Lander:
Gymnasium's Box2D env) names an ``env_factory`` instead. With neither the system has no RL env.

The other fields are hooks the commands call instead of naming a system: ``control_to_action``
(the env action of a control, for controllers and guided exploration), ``env_dt`` (seconds per
env step where the env's settings have no ``dt``), ``reach_targets`` / ``full_reach_target``
(the goal sets of the reach-time grids, ``ndclf solve``).

``state_slice`` names the system's natural 2D view (a :class:`StateSlice`: two state axes,
e.g. the Dubins car's x–y plane or the drone's x–z plane), on which pictures such as the
TensorBoard evaluation images draw trajectories over W's level sets. Without one the first two
state axes are used.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Optional, Union

import torch

from ndclf.systems.base import ControlAffineSystem, FiniteControlSystem
from ndclf.systems.integration import control_to_action
from ndclf.systems.task import ControlTask, GoalTask, GoalTaskSettings
from ndclf.validation import parse_settings


@dataclass(frozen=True)
class StateSlice:
    """A 2D view of a system's state for pictures.

    Attributes:
        axes: the two state indices drawn as the picture's x and y axes (distinct).
        minimize: state indices over which a function of the state (W) is minimized for the
            picture's level sets, sampled at ``samples`` evenly spaced values over the state
            box (e.g. the Dubins heading θ: the level sets then show min over θ of W); every
            other state is held at the goal.
        samples: values per minimized axis.
    """

    axes: tuple[int, int] = (0, 1)
    minimize: tuple[int, ...] = ()
    samples: int = 16

    def __post_init__(self):
        axes, minimize = tuple(self.axes), tuple(self.minimize)
        if len(axes) != 2 or len(set(axes)) != 2 or not all(_is_index(i) for i in axes):
            raise ValueError(f"StateSlice.axes must be two distinct state indices, got "
                             f"{self.axes!r}")
        if not all(_is_index(i) for i in minimize) or set(minimize) & set(axes):
            raise ValueError(f"StateSlice.minimize must be state indices other than the axes "
                             f"{axes}, got {self.minimize!r}")
        if not _is_index(self.samples) or self.samples < 1:
            raise ValueError(f"StateSlice.samples must be a positive integer, got "
                             f"{self.samples!r}")
        object.__setattr__(self, "axes", axes)
        object.__setattr__(self, "minimize", minimize)

    def check(self, state_dim: int) -> "StateSlice":
        """``self`` if every index is below ``state_dim``, else ValueError."""
        if max(self.axes + self.minimize) >= state_dim:
            raise ValueError(f"StateSlice {self.axes}/{self.minimize} names a state index "
                             f">= state_dim = {state_dim}")
        return self


def _is_index(i) -> bool:
    return isinstance(i, int) and not isinstance(i, bool) and i >= 0


@dataclass(frozen=True)
class SystemDefinition:
    """A model with its RL env and the hooks the commands use (module docstring).

    Attributes:
        system: the model (a ControlAffineSystem; a FiniteControlSystem for solve/check only).
        task: ``settings -> ControlTask`` (None: no batched env of this system's own).
        env_settings: the settings dataclass of the env (the config's ``rl.env`` section is
            parsed into it); required with ``task`` or ``env_factory``.
        state_slice: the system's natural 2D view for pictures (None: the first two state
            axes, :attr:`plot_slice`).
        env_factory: for a system whose env is not a ``ControlTask``: a function called with
            the keyword arguments ``num_envs, settings, device, seed, compile`` (settings
            validated) that returns a TorchRL ``EnvBase`` writing the keys of the env contract
            (docs/architecture.md), or its ``"package.module:function"`` path (imported when
            the env is built, so that a system file stays free of torchrl).
        control_to_action: ``u (..., m) -> a (..., m)``, the env action that applies the
            control u (None: the inverse of the affine map of ``[-1, 1]^m`` onto the control
            box, what ``SystemEnv`` applies).
        env_dt: seconds of simulated time per env step, for a system whose env settings have no
            ``dt`` (None: the env's ``settings.dt``).
        reach_targets: ``settings -> {subsystem: target}``, the built-in goal sets of the
            reach-time grids (``ndclf solve``), in each subsystem's state order: a target is a
            mapping ``{"half_widths", "centre", "control"}`` (a set the subsystem can hold,
            built by ``ndclf.grid_solver.reach.holdable_ellipsoid``) or a function ``z (B, k) ->
            (B,)``, ≤ 0 on a fixed set (a config's ``reach.targets`` cannot change that one).
            None: the config gives ``reach.targets``.
        full_reach_target: ``settings -> (x (B, n) -> (B,))``, the full system's reach target
            (None: the product of the subsystems' targets).
        applied_control: ``u (..., m) -> u' (..., m)``, the control the env actually applies
            when asked for u through ``control_to_action`` (an engine mapping with dead zones:
            Lunar Lander's u₁ ∈ {0} ∪ [0.5, 1]); None: u itself. The sampled-data solve and the
            lookahead controller map their control samples through it
            (:meth:`realisable_samples`), so that they only use controls the env can apply.
    """

    system: Any
    task: Optional[Callable[[Any], ControlTask]] = None
    env_settings: Optional[type] = None
    state_slice: Optional[StateSlice] = None
    env_factory: Optional[Union[str, Callable]] = None
    control_to_action: Optional[Callable] = None
    env_dt: Optional[float] = None
    reach_targets: Optional[Callable[[Any], dict]] = None
    full_reach_target: Optional[Callable[[Any], Callable]] = None
    applied_control: Optional[Callable] = None

    def __post_init__(self):
        if not isinstance(self.system, (ControlAffineSystem, FiniteControlSystem)):
            raise TypeError(f"SystemDefinition.system must be a ControlAffineSystem, got "
                            f"{type(self.system).__name__}")
        for name in ("task", "control_to_action", "reach_targets", "full_reach_target",
                     "applied_control"):
            if getattr(self, name) is not None and not callable(getattr(self, name)):
                raise TypeError(f"SystemDefinition.{name} must be callable, got "
                                f"{type(getattr(self, name)).__name__}")
        if self.env_factory is not None and not (
                callable(self.env_factory) or (isinstance(self.env_factory, str)
                                               and ":" in self.env_factory)):
            raise TypeError(f"SystemDefinition.env_factory must be callable or a "
                            f"'package.module:function' path, got {self.env_factory!r}")
        if self.task is not None and self.env_factory is not None:
            raise TypeError("SystemDefinition: give task or env_factory, not both")
        if self.has_env and self.env_settings is None:
            raise TypeError("SystemDefinition.env_settings is required with a task or an "
                            "env_factory (the settings dataclass of the config's rl.env)")
        if self.env_dt is not None and not (isinstance(self.env_dt, (int, float))
                                            and self.env_dt > 0):
            raise TypeError(f"SystemDefinition.env_dt must be a number of seconds > 0, got "
                            f"{self.env_dt!r}")
        if self.state_slice is not None:
            if not isinstance(self.state_slice, StateSlice):
                raise TypeError(f"SystemDefinition.state_slice must be a StateSlice, got "
                                f"{type(self.state_slice).__name__}")
            self.state_slice.check(self.system.state_dim)

    @property
    def name(self) -> str:
        """The system's name (folder names such as ``checkpoints/<name>``)."""
        return self.system.name

    @property
    def has_env(self) -> bool:
        """Whether the system has an RL env (a task or an env factory)."""
        return self.task is not None or self.env_factory is not None

    @property
    def plot_slice(self) -> StateSlice:
        """``state_slice``, or the first two state axes when it is None (a 1D system:
        ValueError)."""
        if self.state_slice is not None:
            return self.state_slice
        if self.system.state_dim < 2:
            raise ValueError(f"system {self.name!r} has one state: no 2D slice to draw")
        return StateSlice((0, 1))

    def settings(self, settings=None, where: str = "rl.env"):
        """Validated env settings from None (the defaults), an instance or a mapping of fields
        (:func:`ndclf.validation.parse_settings`; a ConfigError, a ValueError, naming
        ``where.field`` otherwise)."""
        if self.env_settings is None:
            raise ValueError(f"system {self.name!r} defines no RL env (its make_system returns "
                             f"no SystemDefinition with task=... and env_settings=...)")
        return parse_settings(self.env_settings, settings, where)

    def make_task(self, settings=None) -> ControlTask:
        """The task with validated settings."""
        if self.task is None:
            raise ValueError(f"system {self.name!r} has no ControlTask (its env comes from "
                             f"env_factory)" if self.env_factory is not None else
                             f"system {self.name!r} defines no RL task")
        s = self.settings(settings)
        task = self.task(s)
        if not isinstance(task, ControlTask):
            raise TypeError(f"system {self.name!r}: task(settings) must return a ControlTask, got "
                            f"{type(task).__name__}")
        return task

    def realisable_samples(self, samples: torch.Tensor) -> torch.Tensor:
        """Control samples ``(K, m)`` mapped through :attr:`applied_control` (the controls the
        env applies for them), duplicates dropped, first occurrences kept in order: ``(K', m)``,
        K' <= K, dtype of ``samples``. Without the hook, ``samples`` unchanged."""
        return realisable(samples, self.applied_control)

    def action_of_control(self) -> Callable[[torch.Tensor], torch.Tensor]:
        """``u (B, m) -> a (B, m)``: the env action that applies the control ``u`` (the
        ``control_to_action`` hook, else ``a = (u − c)/h`` in float32 with c, h the centre and
        half-width of the control box)."""
        if self.control_to_action is not None:
            return self.control_to_action
        lo, hi = self.system.control_lo.float(), self.system.control_hi.float()
        return lambda u: control_to_action(u.float(), lo, hi)


def realisable(samples: torch.Tensor, applied: Optional[Callable]) -> torch.Tensor:
    """``samples`` ``(K, m)`` mapped through ``applied`` (``u -> the control the env applies``;
    None: identity) with duplicate rows dropped, first occurrences kept in order."""
    if applied is None:
        return samples
    mapped = torch.as_tensor(applied(samples), dtype=samples.dtype).reshape(samples.shape)
    keep, seen = [], set()
    for k, row in enumerate(mapped.tolist()):
        key = tuple(round(v, 12) for v in row)
        if key not in seen:
            seen.add(key)
            keep.append(k)
    return mapped[keep]


def goal_definition(system: ControlAffineSystem) -> SystemDefinition:
    """``system`` with the generic :class:`~ndclf.systems.task.GoalTask` as its RL task."""
    return SystemDefinition(system, task=lambda s: GoalTask(system, s),
                            env_settings=GoalTaskSettings)


def as_definition(obj, where: str = "make_system()") -> SystemDefinition:
    """A :class:`SystemDefinition` from what a factory returned (a bare model: no task)."""
    if isinstance(obj, SystemDefinition):
        return obj
    if isinstance(obj, (ControlAffineSystem, FiniteControlSystem)):
        return SystemDefinition(obj)
    raise TypeError(f"{where} must return a ControlAffineSystem or a SystemDefinition, got "
                    f"{type(obj).__name__}")
