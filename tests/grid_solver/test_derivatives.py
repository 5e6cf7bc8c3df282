import math

import pytest
import torch

from ndclf.grid_solver import Grid
from ndclf.grid_solver.derivatives import upwind_derivatives

SCHEMES = ["first", "eno2", "weno3", "weno5"]


@pytest.mark.parametrize("scheme", SCHEMES)
@pytest.mark.parametrize("periodic", [False, True])
def test_linear_functions_are_differentiated_exactly(scheme, periodic):
    # non-periodic: linear extrapolation ghost cells keep the slope exact up to the boundary
    grid = Grid([0.0], [1.0], [17], [periodic])
    x = grid.axis(0)
    V = (3.0 * x - 1.0) if not periodic else torch.full_like(x, 2.0)
    slope = 3.0 if not periodic else 0.0
    pm, pp = upwind_derivatives(V, 0, grid.spacing[0], periodic, scheme)
    assert torch.allclose(pm, torch.full_like(x, slope), atol=1e-12)
    assert torch.allclose(pp, torch.full_like(x, slope), atol=1e-12)


@pytest.mark.parametrize("scheme,order", [("first", 1.0), ("eno2", 2.0), ("weno3", 2.0), ("weno5", 4.5)])
def test_order_of_accuracy_on_a_smooth_periodic_function(scheme, order):
    errors = []
    for n in (32, 64, 128):
        grid = Grid([0.0], [2 * math.pi], [n], [True])
        x = grid.axis(0)
        V = torch.sin(x) + 0.3 * torch.cos(2 * x)
        exact = torch.cos(x) - 0.6 * torch.sin(2 * x)
        pm, pp = upwind_derivatives(V, 0, grid.spacing[0], True, scheme)
        errors.append(max(float((pm - exact).abs().max()), float((pp - exact).abs().max())))
    observed = math.log2(errors[1] / errors[2])
    # WENO3 is formally 3rd order but drops towards 2nd near extrema (its weights degrade there)
    assert observed > order - 0.3, (scheme, errors)


def test_one_sided_differences_straddle_a_kink():
    grid = Grid([-1.0], [1.0], [21])
    x = grid.axis(0)
    pm, pp = upwind_derivatives(x.abs(), 0, grid.spacing[0], False, "first")
    i = 10  # the node at x = 0
    assert float(pm[i]) == pytest.approx(-1.0) and float(pp[i]) == pytest.approx(1.0)


def test_axis_is_respected_in_two_dimensions():
    grid = Grid([0.0, 0.0], [1.0, 2.0], [11, 21])
    X = grid.states()
    V = 2.0 * X[..., 0] - 5.0 * X[..., 1]
    for axis, slope in ((0, 2.0), (1, -5.0)):
        pm, pp = upwind_derivatives(V, axis, grid.spacing[axis], False, "weno5")
        assert torch.allclose(pm, torch.full_like(V, slope), atol=1e-10)
        assert torch.allclose(pp, torch.full_like(V, slope), atol=1e-10)


def test_unknown_scheme_is_rejected():
    with pytest.raises(ValueError, match="scheme must be one of"):
        upwind_derivatives(torch.zeros(5), 0, 0.1, False, "weno7")
