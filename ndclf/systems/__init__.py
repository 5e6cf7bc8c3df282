"""Floor 1: dynamics models (pure torch). One model per system, shared by solver, networks and envs."""

from ndclf.systems.base import ControlAffineSystem, FiniteControlSystem, SubsystemSpec, project
from ndclf.systems.decomposition import (DecompositionReport, check_decomposition,
                                        find_decomposition)
from ndclf.systems.drone import drone
from ndclf.systems.dubins import dubins_car
from ndclf.systems.lunar_lander import lunar_lander
from ndclf.systems.registry import SYSTEM_NAMES, get_system

__all__ = ["ControlAffineSystem", "FiniteControlSystem", "SubsystemSpec", "project",
           "dubins_car", "drone", "lunar_lander", "get_system", "SYSTEM_NAMES",
           "find_decomposition", "check_decomposition", "DecompositionReport"]
