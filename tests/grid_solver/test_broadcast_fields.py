import math

import pytest
import torch

from ndclf.grid_solver import Grid
from ndclf.grid_solver.broadcast_fields import broadcast_field, probe_dependencies


def _dubins_field(x):
    return torch.stack([torch.cos(x[..., 2]), torch.sin(x[..., 2]), torch.zeros_like(x[..., 0]),
                        x[..., 0] * x[..., 1]], dim=-1)


def test_dependencies_are_detected():
    grid = Grid([-1, -1, -math.pi], [1, 1, math.pi], [5, 6, 8], [False, False, True])
    deps, zero = probe_dependencies(_dubins_field, grid)
    assert deps == [(2,), (2,), (), (0, 1)]
    assert zero == [False, False, True, False]


def test_broadcast_evaluation_equals_direct_evaluation_on_every_node():
    grid = Grid([-1, -1, -math.pi], [1, 1, math.pi], [5, 6, 8], [False, False, True])
    comps, info = broadcast_field(_dubins_field, grid)
    direct = _dubins_field(grid.states())
    assert comps[2] is None and not info["fallback_full_grid"]
    assert tuple(comps[0].shape) == (1, 1, 8) and tuple(comps[3].shape) == (5, 6, 1)
    for c in (0, 1, 3):
        assert torch.allclose(comps[c].expand(grid.shape), direct[..., c], atol=1e-14)
    assert info["stored_values"] < info["full_values"] / 10


def test_missed_dependence_falls_back_to_full_evaluation():
    # depends on x0 only at the top node, which random probes never hit; the node check does
    grid = Grid([0.0, 0.0], [1.0, 1.0], [5, 5])

    def sneaky(x):
        return torch.stack([torch.where(x[..., 0] >= 1.0, 1.0, 0.0) * (1 + x[..., 1])], dim=-1)

    with pytest.warns(RuntimeWarning, match="full grid"):
        comps, info = broadcast_field(sneaky, grid)
    assert info["fallback_full_grid"]
    assert torch.allclose(comps[0], sneaky(grid.states())[..., 0])
