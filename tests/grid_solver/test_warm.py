"""Warm starts: coarse grids that keep the goal on a node, and multilinear prolongation."""

import math

import pytest
import torch

from ndclf.grid_solver import Grid
from ndclf.grid_solver.warm import coarse_cells, coarse_grids, prolong


def test_coarse_grids_halve_the_cells_and_keep_the_goal_on_a_node():
    # 31 nodes on a symmetric box: 30 cells, the goal at the middle; 15 cells would put it
    # between two nodes, so 16 (17 nodes)
    (c,) = coarse_grids(Grid([-3.0, -2.5], [3.0, 2.5], [31, 31]), 1, [0.0, 0.0])
    assert c.shape == (17, 17) and c.lo == (-3.0, -2.5) and c.hi == (3.0, 2.5)
    for i in range(2):
        assert float(c.axis(i).abs().min()) < 1e-12  # the goal is a node
    # the Lunar Lander y box [-1.2, 10.8] has its goal y = 0 at 1/10 of the box: 10 or 20 cells
    (y,) = coarse_grids(Grid([-1.2], [10.8], [31]), 1, [0.0])
    assert y.shape == (21,) and float(y.axis(0).abs().min()) < 1e-12
    # two levels, coarsest first; a periodic axis (48 nodes on [-pi, pi), goal 0 at 1/2)
    levels = coarse_grids(Grid([-5.0, -math.pi], [5.0, math.pi], [101, 48], [False, True]), 2,
                          [0.0, 0.0])
    assert [lv.shape for lv in levels] == [(27, 12), (51, 24)]
    assert all(lv.periodic == (False, True) for lv in levels)


def test_coarse_cells_rules():
    assert coarse_cells(30, 0.5, 6) == 16
    assert coarse_cells(30, None, 6) == 15
    assert coarse_cells(7, 1 / 7, 6) == 7  # no count in [6, 7) keeps the goal: unchanged
    # an axis too small to halve keeps its nodes; a grid that would not shrink gives no level
    assert coarse_grids(Grid([-1.0], [1.0], [9]), 1, [0.0]) == []


def test_prolong_is_exact_for_multilinear_functions():
    coarse = Grid([-1.0, 0.0, 2.0], [1.0, 3.0, 5.0], [5, 4, 7])
    fine = Grid([-1.0, 0.0, 2.0], [1.0, 3.0, 5.0], [9, 11, 7])

    def f(X):  # multilinear: exact under multilinear interpolation
        x, y, z = X.unbind(-1)
        return 1.0 + 2.0 * x - y + 0.5 * z + 3.0 * x * y - x * y * z

    fine_values = prolong(f(coarse.states()), coarse, fine)
    assert fine_values.shape == (9, 11, 7)
    assert torch.allclose(fine_values, f(fine.states()), atol=1e-12)


def test_prolong_wraps_a_periodic_axis():
    coarse = Grid([0.0], [2 * math.pi], [4], [True])   # nodes 0, π/2, π, 3π/2
    fine = Grid([0.0], [2 * math.pi], [8], [True])     # and the midpoints
    values = torch.tensor([0.0, 1.0, 2.0, 3.0], dtype=torch.float64)
    out = prolong(values, coarse, fine)
    # coarse nodes keep their values; the midpoint after 3π/2 averages 3 and the wrapped 0
    assert torch.allclose(out, torch.tensor([0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 1.5],
                                            dtype=torch.float64))


def test_prolong_refuses_other_boxes():
    with pytest.raises(ValueError, match="share the box"):
        prolong(torch.zeros(5), Grid([0.0], [1.0], [5]), Grid([0.0], [2.0], [9]))
    with pytest.raises(ValueError, match="coarse grid's shape"):
        prolong(torch.zeros(4), Grid([0.0], [1.0], [5]), Grid([0.0], [1.0], [9]))
