"""Floor 1: dynamics models (pure torch). One model per system, shared by solver, networks and envs."""

from ndclf.systems.base import ControlAffineSystem, FiniteControlSystem, SubsystemSpec, project

__all__ = ["ControlAffineSystem", "FiniteControlSystem", "SubsystemSpec", "project"]
