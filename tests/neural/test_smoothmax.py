"""The smooth maximum combination W = τ·log(mean exp(Vᵢ/τ)) (ndclf.neural.dclf.combine_values).

Mutations tried (each makes a test here fail): the mean replaced by the sum (W = 0 at the goal
lost); the softmax weights replaced by the one-hot argmax; τ ignored (fixed 1).
"""

import math

import pytest
import torch

from ndclf.neural.dclf import GridDCLF, combine_values


def test_closed_form_bounds_and_zero_at_the_goal():
    v = torch.tensor([[1.0, 3.0, 0.0], [2.0, 3.0, 0.0]], dtype=torch.float64)  # (S=2, B=3)
    tau = 0.1
    w, weight = combine_values(v, "smoothmax", tau)
    expected = [tau * math.log((math.exp(10) + math.exp(20)) / 2), 3.0, 0.0]
    assert w.tolist() == pytest.approx(expected, abs=1e-12)
    assert torch.all(w <= v.max(0).values + 1e-12)
    assert torch.all(w >= v.max(0).values - tau * math.log(2) - 1e-12)
    assert weight[:, 1].tolist() == pytest.approx([0.5, 0.5])
    assert weight[:, 0].tolist() == pytest.approx([1 / (1 + math.exp(10)), 1 / (1 + math.exp(-10))])
    # a larger τ smooths more: the gap below the max grows with τ
    w1, _ = combine_values(v, "smoothmax", 1.0)
    assert float(w1[0]) == pytest.approx(math.log((math.e + math.e ** 2) / 2), abs=1e-12)
    with pytest.raises(ValueError, match="temperature"):
        combine_values(v, "smoothmax", 0.0)


def test_grid_dclf_gradient_matches_finite_differences(tiny_grids):
    grids, groups = tiny_grids
    W = GridDCLF(grids, groups, 3, combine="smoothmax")
    W.temperature = 0.3
    x = torch.tensor([[0.31, -0.42, 0.2], [0.1, 0.12, -0.5]], dtype=torch.float64)
    w, g = W.value_and_grad(x)
    h = 1e-6
    for j in range(3):
        e = torch.zeros(3, dtype=torch.float64)
        e[j] = h
        fd = (W(x + e) - W(x - e)) / (2 * h)
        # the grids' gradients are central differences at the nodes, interpolated: O(dx) = 0.025
        assert torch.allclose(g[:, j].double(), fd.double(), atol=2e-2), j
    # both subsystems count: ∂W/∂x1 (x1 only in V1) is V1's share of the softmax, not 0
    assert float(g[0, 0]) > 0.2


@pytest.fixture
def tiny_grids():
    """Two smooth 2D 'subsystem values' on (x1, x3) and (x2, x3) as ValueGrids."""
    from ndclf.grid_solver import Grid
    from ndclf.grid_solver.value_grid import ValueGrid

    grid = Grid([-1.0, -1.0], [1.0, 1.0], [81, 81])
    a, b = torch.meshgrid(*[torch.linspace(-1, 1, 81, dtype=torch.float64)] * 2, indexing="ij")
    v1 = a ** 2 + 0.5 * b ** 2
    v2 = 0.8 * a ** 2 + b ** 2 + 0.1 * a * b
    return [ValueGrid(v1, grid), ValueGrid(v2, grid)], [(0, 2), (1, 2)]
