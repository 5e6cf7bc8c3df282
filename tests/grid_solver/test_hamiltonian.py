"""GridDynamics: the kind tag is one of DYNAMICS_KINDS, and grid_dynamics picks it by system."""

import pytest
import torch

from ndclf.grid_solver import Grid
from ndclf.grid_solver.hamiltonian import DYNAMICS_KINDS, GridDynamics, grid_dynamics
from ndclf.systems import FiniteControlSystem, dubins_car


def test_kind_is_checked():
    assert DYNAMICS_KINDS == ("affine", "finite")
    with pytest.raises(ValueError, match="kind must be one of"):
        GridDynamics("afine")


def test_grid_dynamics_tags_affine_and_finite_systems():
    car = dubins_car()
    grid = Grid([-1.0, -1.0, -3.14159], [1.0, 1.0, 3.14159], [5, 5, 8], [False, False, True])
    assert grid_dynamics(car, grid).kind == "affine"
    finite = FiniteControlSystem(1, 1, lambda x, u: u.to(x.dtype).expand_as(x),
                                 [[-1.0], [1.0]])
    assert grid_dynamics(finite, Grid([-1.0], [1.0], [5])).kind == "finite"
