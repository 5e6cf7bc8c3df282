"""Minimum time to reach: ẋ = u closed form, the decomposed lower bound, bad inputs."""


import pytest
import torch

from ndclf.grid_solver import Grid, solve_reach_time
from ndclf.systems import ControlAffineSystem


def _integrator(n):
    return ControlAffineSystem(
        state_dim=n, control_dim=n, drift=lambda x: torch.zeros_like(x),
        control_matrix=lambda x: torch.eye(n, dtype=x.dtype).expand(*x.shape[:-1], n, n),
        control_lo=[-1.0] * n, control_hi=[1.0] * n, name=f"integrator{n}")


@pytest.mark.parametrize("scheme,shape,tol", [("weno5", 121, 1e-3), ("first", 241, 0.04)])
def test_integrator_closed_form(fast, scheme, shape, tol):
    r = 0.25
    vg = solve_reach_time(_integrator(1), Grid(lo=[-3.0], hi=[3.0], shape=[shape]),
                          target=lambda x: x[:, 0].abs() - r, scheme=scheme, dtype="float64", **fast)
    x = vg.grid.states()
    exact = (x[:, 0].abs() - r).clamp_min(0)
    assert vg.converged and vg.extras["unreached_fraction"] == 0.0
    assert (vg.values.reshape(-1) - exact).abs().max() < tol
    assert vg.extras["kind"] == "reach_time"


def test_first_order_converges(fast):
    errs = []
    for n in (61, 121, 241):
        vg = solve_reach_time(_integrator(1), Grid(lo=[-3.0], hi=[3.0], shape=[n]),
                              target=lambda x: x[:, 0].abs() - 0.25, scheme="first",
                              dtype="float64", **fast)
        exact = (vg.grid.states()[:, 0].abs() - 0.25).clamp_min(0)
        errs.append(float((vg.values.reshape(-1) - exact).abs().max()))
    assert errs[2] < errs[1] < errs[0]
    assert errs[0] / errs[2] > 3  # about first order


def test_2d_box_norm_and_decomposed_lower_bound(fast):
    # ẋ = u, u ∈ [−1, 1]²: time to reach the disc ‖x‖ ≤ r is ‖x‖∞-type: max(|x₁|, |x₂|) to the
    # square, and each 1D projection's time max(|xᵢ| − r, 0) is a lower bound of the 2D time
    r = 0.3
    grid = Grid(lo=[-2.0, -2.0], hi=[2.0, 2.0], shape=[81, 81])
    vg = solve_reach_time(_integrator(2), grid, target=lambda x: x.abs().amax(-1) - r,
                          scheme="weno5", dtype="float64", **fast)
    x = grid.states().reshape(-1, 2)
    exact = (x.abs().amax(-1) - r).clamp_min(0)
    assert (vg.values.reshape(-1) - exact).abs().max() < 0.05  # one cell: the diagonal kinks
    vd = solve_reach_time(_integrator(2), grid, target=lambda x: x.norm(dim=-1) - r,
                          scheme="weno5", dtype="float64", **fast)
    lower = (x.abs().amax(-1) - r).clamp_min(0)  # = max of the 1D projections' times
    assert (vd.values.reshape(-1) >= lower - 0.02).all()


def test_unreachable_nodes_get_the_horizon(fast):
    # ẋ = 1 with no usable control: nodes left of the target reach it at −0.15 − x, nodes right
    # of it never do
    sys = ControlAffineSystem(state_dim=1, control_dim=1, drift=lambda x: torch.ones_like(x),
                              control_matrix=lambda x: torch.zeros(*x.shape[:-1], 1, 1),
                              control_lo=[-1.0], control_hi=[1.0])
    vg = solve_reach_time(sys, Grid(lo=[-1.0], hi=[1.0], shape=[21]), scheme="weno5",
                          target=lambda x: x[:, 0].abs() - 0.15, horizon=3.0, **fast)
    x = vg.grid.states().reshape(-1)
    left = x < -0.15
    assert (vg.values[left] - (-0.15 - x[left])).abs().max() < 0.01
    assert vg.extras["unreached_fraction"] == pytest.approx(9 / 21)
    assert (vg.values[x > 0.15] == vg.extras["marched_time"]).all()
    assert vg.converged  # V stopped moving before the horizon


def test_bad_inputs(fast):
    grid = Grid(lo=[-1.0], hi=[1.0], shape=[11])
    with pytest.raises(TypeError, match="target"):
        solve_reach_time(_integrator(1), grid, target=0.5, **fast)
    with pytest.raises(ValueError, match="horizon"):
        solve_reach_time(_integrator(1), grid, target=lambda x: x[:, 0], horizon=-1.0, **fast)
    with pytest.raises(ValueError, match="state_dim"):
        solve_reach_time(_integrator(2), grid, target=lambda x: x[:, 0], **fast)
    with pytest.raises(ValueError, match="target"):
        solve_reach_time(_integrator(1), grid, target=lambda x: x, **fast)
