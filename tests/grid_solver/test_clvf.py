"""The CLVF solve against closed forms and an independent semi-Lagrangian reference."""

import math

import numpy as np
import pytest
import torch

from solver_helpers import closed_form, integrator
from ndclf.grid_solver import Grid, SolverSettings, solve_clvf
from ndclf.grid_solver.clf_check import clf_check_fraction
from ndclf.grid_solver.clvf import make_step
from ndclf.systems import ControlAffineSystem, FiniteControlSystem
from reference_dp import semi_lagrangian_clvf


def _error(c, grid, a=1.0, gamma=1.0, inner=2.5):
    x = grid.axis(0)
    keep = x.abs() <= inner  # the last cells feel the linear-extrapolation ghost cells
    return float((c.values - closed_form(x, a, gamma))[keep].abs().max())


def test_public_api_example(fast):
    sys_ = ControlAffineSystem(state_dim=1, control_dim=1, drift=lambda x: torch.zeros_like(x),
                               control_matrix=lambda x: torch.ones(*x.shape[:-1], 1, 1, dtype=x.dtype),
                               control_lo=[-1.0], control_hi=[1.0])
    grid = Grid(lo=[-3.0], hi=[3.0], shape=[201], periodic=[False])
    clvf = solve_clvf(sys_, grid, gamma=1.0, **fast)
    assert clvf.converged and clvf.residual < clvf.settings["tol"]
    assert tuple(clvf.values.shape) == (201,)
    l1 = solve_clvf(sys_, grid, gamma=1.0, target=lambda x: x.abs().sum(dim=-1), **fast)
    assert torch.allclose(l1.values, clvf.values, atol=1e-9)  # |x| is both norms in 1D
    x = torch.tensor([[0.5], [-2.0]], dtype=torch.float64)
    assert clvf(x).shape == (2,) and clvf.grad(x).shape == (2, 1)
    assert float(clvf.grad(x)[0, 0]) == pytest.approx(1.0, abs=1e-6)


def test_first_order_converges_at_first_order(fast):
    errors = [_error(solve_clvf(integrator(), Grid([-3.0], [3.0], [n]), gamma=1.0, scheme="first",
                                rk_order=1, **fast), Grid([-3.0], [3.0], [n])) for n in (101, 201, 401)]
    orders = [math.log2(errors[i] / errors[i + 1]) for i in range(2)]
    assert all(o > 0.85 for o in orders), (errors, orders)


def test_weno5_meets_the_1e3_target_and_refines(fast):
    errors = []
    for n in (101, 201, 401):
        grid = Grid([-3.0], [3.0], [n])
        c = solve_clvf(integrator(), grid, gamma=1.0, scheme="weno5", rk_order=3, **fast)
        assert c.converged
        errors.append(_error(c, grid))
    assert errors[1] <= 1e-3 and errors[2] < errors[1] < errors[0], errors
    # V is only C¹ at |x| = a/γ (V'' jumps): the observed order is about 2, not 5
    assert math.log2(errors[0] / errors[2]) / 2 > 1.2, errors


@pytest.mark.parametrize("a,gamma", [(2.0, 1.0), (1.0, 0.5)])
def test_closed_form_other_parameters(a, gamma, fast):
    grid = Grid([-3.0], [3.0], [201])
    c = solve_clvf(integrator(a), grid, gamma=gamma, scheme="eno2", rk_order=2, **fast)
    assert c.converged and _error(c, grid, a, gamma) < 2e-2


def test_float32_matches_float64(fast):
    grid = Grid([-3.0], [3.0], [201])
    c64 = solve_clvf(integrator(), grid, gamma=1.0, **fast)
    c32 = solve_clvf(integrator(), grid, gamma=1.0, dtype="float32", **fast)
    assert c32.values.dtype == torch.float32
    assert float((c32.values.double() - c64.values).abs().max()) < 1e-4


def test_same_seedless_result_twice(fast):
    grid = Grid([-3.0], [3.0], [101])
    assert torch.equal(solve_clvf(integrator(), grid, gamma=1.0, **fast).values,
                       solve_clvf(integrator(), grid, gamma=1.0, **fast).values)


def test_finite_control_fallback_matches_the_affine_solve(fast):
    fc = FiniteControlSystem(1, 1, lambda x, u: u.expand_as(x).clone(), [[-1.0], [0.0], [1.0]])
    grid = Grid([-3.0], [3.0], [201])
    v_fc = solve_clvf(fc, grid, gamma=1.0, **fast).values
    v_aff = solve_clvf(integrator(), grid, gamma=1.0, **fast).values
    assert torch.allclose(v_fc, v_aff, atol=1e-12)


def test_periodic_axis_closed_form(fast):
    # θ̇ = u on a circle, g = angular distance to 0: the 1D closed form in the wrapped distance
    sys_ = integrator(1.0, periodic=[True])
    grid = Grid([-math.pi], [math.pi], [256], [True])
    c = solve_clvf(sys_, grid, gamma=1.0, target_weights=[1.0], scheme="weno5", **fast)
    theta = grid.axis(0)
    exact = closed_form(theta, 1.0, 1.0)  # |θ| <= π is already the wrapped distance
    assert c.converged and float((c.values - exact).abs().max()) < 5e-3
    # the seam θ = ±π is an interior point: the value there is the largest and symmetric
    assert float(c.values.argmax()) == 0
    assert torch.allclose(c.values[1:], c.values[1:].flip(0), atol=1e-9)


def test_scis_level_of_a_system_that_cannot_stop(fast):
    # θ̇ = 1 + u, |u| <= 1/2 on a circle: every trajectory sweeps the whole circle, so V₀ = π
    sys_ = ControlAffineSystem(1, 1, drift=lambda x: torch.ones_like(x),
                               control_matrix=lambda x: torch.ones(*x.shape, 1, dtype=x.dtype),
                               control_lo=[-0.5], control_hi=[0.5], periodic=[True])
    grid = Grid([-math.pi], [math.pi], [128], [True])
    c = solve_clvf(sys_, grid, gamma=0.0, target_weights=[1.0], scheme="first", rk_order=1, **fast)
    assert c.extras["pinning"]["pinned"] == 0  # the minimum is not an equilibrium: no pin
    assert c.scis_level == pytest.approx(math.pi, abs=2e-2)
    assert float((c.values - math.pi).abs().max()) < 2e-2


def test_scis_pass_of_an_integrator_is_zero(fast):
    c = solve_clvf(integrator(), Grid([-3.0], [3.0], [101]), gamma=1.0, scis=True, **fast)
    assert c.scis_level == pytest.approx(0.0, abs=1e-12)
    v0 = solve_clvf(integrator(), Grid([-3.0], [3.0], [101]), gamma=0.0, **fast)
    assert torch.allclose(v0.values, Grid([-3.0], [3.0], [101]).axis(0).abs(), atol=1e-12)


def test_divergence_freezing_outside_the_stabilizable_region(fast):
    # ẋ = x + u, |u| <= 1: stabilizable only on |x| < 1. Closed form there (γ = 1):
    # V = |x| for |x| <= 1/2, V = 1 / (4 (1 − |x|)) for 1/2 < |x| < 1.
    sys_ = ControlAffineSystem(1, 1, drift=lambda x: x.clone(),
                               control_matrix=lambda x: torch.ones(*x.shape, 1, dtype=x.dtype),
                               control_lo=[-1.0], control_hi=[1.0])
    grid = Grid([-2.0], [2.0], [201])
    c = solve_clvf(sys_, grid, gamma=1.0, scheme="weno5", rk_order=3, **fast)
    x = grid.axis(0)
    r = x.abs()
    assert c.converged and math.isfinite(c.residual)
    assert bool((c.values[r >= 1.05] == c.divergence_threshold).all())  # frozen, bounded
    inside = r <= 0.8
    exact = torch.where(r <= 0.5, r, 1.0 / (4.0 * (1.0 - r).clamp(min=1e-9)))
    assert float((c.values - exact)[inside].abs().max()) < 5e-3
    assert 0.4 < c.extras["diverged_fraction"] < 0.5


def test_iteration_limit_reports_not_converged(fast):
    c = solve_clvf(integrator(), Grid([-3.0], [3.0], [201]), gamma=1.0, max_iterations=5, **fast)
    assert not c.converged and c.iterations == 5 and c.residual > c.settings["tol"]


def test_residual_is_the_one_step_change(fast):
    grid = Grid([-3.0], [3.0], [101])
    c = solve_clvf(integrator(), grid, gamma=1.0, scheme="first", rk_order=1, **fast)
    # an independent step from the returned values moves them by at most about tol·dt
    from ndclf.grid_solver.hamiltonian import grid_dynamics
    dyn = grid_dynamics(integrator(), grid)
    g = grid.axis(0).abs()
    pinned = g <= 1.5 * grid.spacing[0]
    dt = c.extras["dt"]
    step = make_step(dyn, grid, g, pinned, 1.0, dt, c.divergence_threshold,
                     SolverSettings(scheme="first", rk_order=1, boundary="linear"))
    V1, rate = step(c.values, with_rate=True)
    assert float((V1 - c.values).abs().max()) / dt < 2 * c.settings["tol"]
    # the rate the step reports is that change per second, and its maximum is the residual
    assert torch.allclose(rate * dt, V1 - c.values, atol=1e-12)
    assert float(rate.abs().max()) < 2 * c.settings["tol"]


def test_separable_2d_and_3d_closed_forms(fast):
    # decoupled integrators with g = max_i |x_i|: the CLVF is max_i of the 1D closed forms
    for dim, n, a in ((2, 61, [1.0, 0.8]), (3, 25, [1.0, 0.8, 1.25])):
        grid = Grid([-1.5] * dim, [1.5] * dim, [n] * dim)
        c = solve_clvf(integrator(a, dim), grid, gamma=1.0, target=lambda x: x.abs().amax(-1),
                       scheme="eno2", rk_order=2, **fast)
        X = grid.states()
        exact = torch.stack([closed_form(X[..., i], a[i], 1.0) for i in range(dim)]).amax(0)
        inner = (X.abs() <= 1.2).all(-1)
        err = float((c.values - exact)[inner].abs().max())
        assert c.converged and err < 0.1 * float(exact[inner].max()) and err < 0.12, (dim, err)


def _dubins_subsystem_reference(n1, n2, gamma=0.2):
    a = math.pi / 4
    grid = Grid([-5.0, -math.pi], [5.0, math.pi], [n1, n2], [False, True])
    axes = [grid.axis(i).numpy() for i in range(2)]
    g = np.abs(np.meshgrid(*axes, indexing="ij")[0])
    vel = lambda X, u: np.stack([np.cos(X[:, 1]), np.full(len(X), u)], 1)  # noqa: E731
    ref = semi_lagrangian_clvf(axes, [False, True], vel, [-a, 0.0, a], g, gamma,
                               step=0.5 * grid.spacing[0])
    return grid, ref


def test_dubins_subsystem_against_semi_lagrangian_reference(fast):
    from ndclf.systems.dubins import dubins_car
    sub = dubins_car().subsystem("x1_theta")
    diffs = []
    for n1, n2 in ((51, 36), (101, 72)):
        grid, ref = _dubins_subsystem_reference(n1, n2)
        c = solve_clvf(sub, grid, gamma=0.2, scheme="weno5", rk_order=3, tol=1e-3, **fast)
        assert c.converged
        inner = np.abs(grid.axis(0).numpy()) <= 3.0
        diffs.append(float(np.abs(c.values.numpy() - ref)[inner].max()))
    # the reference is first order: the gap halves with the grid spacing
    assert diffs[1] < 0.65 * diffs[0] and diffs[1] < 0.3, diffs
    # facts.md §2 pitfall: no jump between the line x₁ = 0 and its neighbours at θ = 0
    v = c(torch.tensor([[0.0, 0.0], [0.2, 0.0], [0.0, math.pi / 2]], dtype=torch.float64))
    assert float(v[0]) > 1.5 and abs(float(v[1] - v[0])) < 0.5 and float(v[2]) < 1e-6


def test_clf_check_against_a_closed_form_fraction(fast):
    grid = Grid([-3.0], [3.0], [601])
    from ndclf.grid_solver import ValueGrid
    # V = |x| for ẋ = u, |u| <= 1, γ = 1: min_u V'u + γV = |x| − 1 (0 at x = 0 by central
    # differences) so the condition holds exactly on |x| <= 1 + tol
    vg = ValueGrid(grid.axis(0).abs(), grid, gamma=1.0)
    out = clf_check_fraction(vg, integrator(), tol=1e-3, margin=2)
    x = grid.axis(0)[2:-2]
    assert out["checked"] == 597
    assert out["passed"] == int((x.abs() <= 1.0 + 1e-3).sum())
    c = solve_clvf(integrator(), grid, gamma=1.0, **fast)
    assert c.clf_check(integrator(), tol=1e-2) > 0.98


def test_bad_inputs_raise_clear_errors(fast):
    grid = Grid([-1.0], [1.0], [11])
    with pytest.raises(ValueError, match="state_dim = 2.*1 dimensions"):
        solve_clvf(integrator(dim=2), grid, **fast)
    with pytest.raises(ValueError, match="gamma"):
        solve_clvf(integrator(), grid, gamma=-1.0, **fast)
    with pytest.raises(ValueError, match="lo\\[0\\] = 1.0 must be < hi\\[0\\]"):
        Grid([1.0], [1.0], [11])
    with pytest.raises(ValueError, match="shape\\[0\\] must be a positive integer"):
        Grid([0.0], [1.0], [0])
    bad = ControlAffineSystem(1, 1, drift=lambda x: torch.zeros(*x.shape[:-1], 2, dtype=x.dtype),
                              control_matrix=lambda x: torch.ones(*x.shape, 1, dtype=x.dtype),
                              control_lo=[-1.0], control_hi=[1.0])
    with pytest.raises(ValueError, match="drift must return shape"):
        solve_clvf(bad, grid, **fast)
    with pytest.raises(ValueError, match="target must map"):
        solve_clvf(integrator(), grid, target=lambda x: x, **fast)
    with pytest.raises(ValueError, match="target_weights has 2 entries"):
        solve_clvf(integrator(), grid, target_weights=[1.0, 1.0], **fast)
    with pytest.raises(ValueError, match="unknown solver setting"):
        solve_clvf(integrator(), grid, schem="first", **fast)
    with pytest.raises(TypeError, match="SolverSettings"):
        solve_clvf(integrator(), grid, settings={"gamma": 1.0})
    assert isinstance(SolverSettings(), SolverSettings)


def test_everything_diverging_is_not_converged(fast):
    # ẋ = 1: nothing can hold x = 0, so with γ > 0 every node diverges (like the 3D Dubins car)
    sys_ = ControlAffineSystem(1, 1, drift=lambda x: torch.ones_like(x),
                               control_matrix=lambda x: torch.zeros(*x.shape, 1, dtype=x.dtype),
                               control_lo=[-1.0], control_hi=[1.0], periodic=[True])
    with pytest.warns(RuntimeWarning, match="every node"):
        c = solve_clvf(sys_, Grid([-math.pi], [math.pi], [32], [True]), gamma=1.0,
                       target_weights=[1.0], scheme="first", rk_order=1, **fast)
    assert not c.converged and c.extras["diverged_fraction"] == 1.0


def test_target_offset_shifts_the_closed_form(fast):
    """g = max(|x| − m, 0): V is 0 on |x| <= m and the closed form of |x| − m beyond."""
    m, a, gamma = 0.5, 1.0, 1.0
    grid = Grid([-3.0], [3.0], [241])
    c = solve_clvf(integrator(a), grid, gamma=gamma, scheme="weno5", rk_order=3,
                   target_offset=m, **fast)
    assert c.converged
    x = grid.axis(0)
    expected = torch.where(x.abs() <= m, torch.zeros_like(x),
                           closed_form(x.abs() - m, a, gamma))
    keep = x.abs() <= 2.5
    assert float((c.values - expected)[keep].abs().max()) < 5e-3
    with pytest.raises(ValueError, match="target_offset"):
        solve_clvf(integrator(a), grid, gamma=gamma, target_offset=-1.0, **fast)
