"""What a system file provides: the model, and optionally its RL task and the task's settings.

A system — built in or a user's own — is one Python file whose factory function (``make_system``
by convention) returns either a :class:`~ndclf.systems.ControlAffineSystem` (enough for ``ndclf
solve``, ``fit`` and ``check``) or a :class:`SystemDefinition` that adds the RL task (needed by
``ndclf train`` and ``ndclf.rl.envs.make_env``)::

    def make_system() -> SystemDefinition:
        model = ControlAffineSystem(..., name="my_robot", state_lo=..., state_hi=...,
                                    decomposition=[SubsystemSpec(...), ...])
        return SystemDefinition(model, task=lambda settings: MyTask(model, settings),
                                env_settings=MyTaskSettings)

``task`` maps a validated settings object (an instance of ``env_settings``) to a
:class:`~ndclf.systems.task.ControlTask`. With ``task=None`` the system has no RL env.

``state_slice`` names the system's natural 2D view (a :class:`StateSlice`: two state axes,
e.g. the Dubins car's x–y plane or the drone's x–z plane), on which pictures such as the
TensorBoard evaluation images draw trajectories over W's level sets. Without one the first two
state axes are used.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Optional

from ndclf.systems.base import ControlAffineSystem, FiniteControlSystem
from ndclf.systems.task import ControlTask, GoalTask, GoalTaskSettings, settings_from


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
    """A model with its RL task.

    Attributes:
        system: the model (a ControlAffineSystem; a FiniteControlSystem for solve/check only).
        task: ``settings -> ControlTask`` (None: no RL env for this system).
        env_settings: the settings dataclass ``task`` takes (the config's ``rl.env`` section is
            validated against its fields); required when ``task`` is given.
        state_slice: the system's natural 2D view for pictures (None: the first two state
            axes, :attr:`plot_slice`).
    """

    system: Any
    task: Optional[Callable[[Any], ControlTask]] = None
    env_settings: Optional[type] = None
    state_slice: Optional[StateSlice] = None

    def __post_init__(self):
        if not isinstance(self.system, (ControlAffineSystem, FiniteControlSystem)):
            raise TypeError(f"SystemDefinition.system must be a ControlAffineSystem, got "
                            f"{type(self.system).__name__}")
        if self.task is not None and not callable(self.task):
            raise TypeError("SystemDefinition.task must be a callable settings -> ControlTask")
        if self.task is not None and self.env_settings is None:
            raise TypeError("SystemDefinition.env_settings is required with a task (the settings "
                            "dataclass the task takes)")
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
    def plot_slice(self) -> StateSlice:
        """``state_slice``, or the first two state axes when it is None (a 1D system: ValueError)."""
        if self.state_slice is not None:
            return self.state_slice
        if self.system.state_dim < 2:
            raise ValueError(f"system {self.name!r} has one state: no 2D slice to draw")
        return StateSlice((0, 1))

    def settings(self, settings=None, where: str = "rl.env"):
        """Validated task settings from None, an instance or a mapping of fields (ValueError
        naming ``where.field`` otherwise)."""
        if self.env_settings is None:
            raise ValueError(f"system {self.name!r} defines no RL task (its make_system returns "
                             f"no SystemDefinition with task=...)")
        return settings_from(self.env_settings, settings, where)

    def make_task(self, settings=None) -> ControlTask:
        """The task with validated settings."""
        s = self.settings(settings)
        task = self.task(s)
        if not isinstance(task, ControlTask):
            raise TypeError(f"system {self.name!r}: task(settings) must return a ControlTask, got "
                            f"{type(task).__name__}")
        return task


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
