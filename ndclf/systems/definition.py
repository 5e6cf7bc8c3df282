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
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Optional

from ndclf.systems.base import ControlAffineSystem, FiniteControlSystem
from ndclf.systems.task import ControlTask, GoalTask, GoalTaskSettings, settings_from


@dataclass(frozen=True)
class SystemDefinition:
    """A model with its RL task.

    Attributes:
        system: the model (a ControlAffineSystem; a FiniteControlSystem for solve/check only).
        task: ``settings -> ControlTask`` (None: no RL env for this system).
        env_settings: the settings dataclass ``task`` takes (the config's ``rl.env`` section is
            validated against its fields); required when ``task`` is given.
    """

    system: Any
    task: Optional[Callable[[Any], ControlTask]] = None
    env_settings: Optional[type] = None

    def __post_init__(self):
        if not isinstance(self.system, (ControlAffineSystem, FiniteControlSystem)):
            raise TypeError(f"SystemDefinition.system must be a ControlAffineSystem, got "
                            f"{type(self.system).__name__}")
        if self.task is not None and not callable(self.task):
            raise TypeError("SystemDefinition.task must be a callable settings -> ControlTask")
        if self.task is not None and self.env_settings is None:
            raise TypeError("SystemDefinition.env_settings is required with a task (the settings "
                            "dataclass the task takes)")

    @property
    def name(self) -> str:
        """The system's name (folder names such as ``checkpoints/<name>``)."""
        return self.system.name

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
