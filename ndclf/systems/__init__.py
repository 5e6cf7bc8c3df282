"""Floor 1: dynamics models and their RL tasks (pure torch). One file per system: model + task."""

from ndclf.systems.base import ControlAffineSystem, FiniteControlSystem, SubsystemSpec, project
from ndclf.systems.decomposition import (DecompositionReport, check_decomposition,
                                        find_decomposition)
from ndclf.systems.definition import StateSlice, SystemDefinition, goal_definition
from ndclf.systems.drone import drone
from ndclf.systems.dubins import dubins_car
from ndclf.systems.lunar_lander import lunar_lander
from ndclf.systems.registry import (SYSTEM_NAMES, SystemSpecError, get_definition, get_system,
                                    resolve_spec)
from ndclf.systems.task import ControlTask, GoalTask, GoalTaskSettings

__all__ = ["ControlAffineSystem", "FiniteControlSystem", "SubsystemSpec", "project",
           "dubins_car", "drone", "lunar_lander", "get_system", "SYSTEM_NAMES",
           "find_decomposition", "check_decomposition", "DecompositionReport",
           "SystemDefinition", "StateSlice", "goal_definition", "get_definition", "SystemSpecError",
           "resolve_spec", "ControlTask", "GoalTask", "GoalTaskSettings"]
