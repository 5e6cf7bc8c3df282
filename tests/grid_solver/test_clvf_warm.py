"""Issue 26: warm starts, local time steps, the stall fallback, the float32 residual and the edge
rules of 4D+ grids, on the product of two double integrators (exact CLVF: the max of the 2D
ones) and the 2D double integrator whose WENO5 march used to stall."""

import math

import pytest
import torch

from solver_helpers import DI_HI, DI_LO, double_integrators, integrator, pair_max
from ndclf.grid_solver import Grid, SolverSettings, solve_clvf
from ndclf.grid_solver.clvf import edge_band, make_step, stage_plan, time_steps
from ndclf.grid_solver.derivatives import pad_axis
from ndclf.grid_solver.hamiltonian import grid_dynamics, lax_friedrichs, lax_friedrichs_by_axis


def _product(n: int) -> Grid:
    return Grid(DI_LO * 2, DI_HI * 2, [n] * 4)


def test_product_case_warm_and_cold_agree_and_each_warm_start_saves_steps(fast):
    # WENO3 (converges from any start here, with the 4D defaults: float32, local steps,
    # nondecreasing ghost cells, first order on the edge band)
    grid = _product(15)
    runs = {mode: solve_clvf(double_integrators(2), grid, gamma=0.2, target=pair_max,
                             scheme="weno3", warm_start=mode, **fast)
            for mode in ("none", "order", "grid")}
    for mode, vg in runs.items():
        assert vg.converged and vg.values.dtype == torch.float32, mode
        assert vg.extras["stages"][-1]["shape"] == [15] * 4
        assert vg.extras["stages"][-1]["scheme"] == "weno3"
    assert [s["shape"][0] for s in runs["grid"].extras["stages"]] == [9, 15]
    assert [s["scheme"] for s in runs["order"].extras["stages"]] == ["first", "weno3"]
    cold = runs["none"].values.double()
    scale = float(cold.max())
    for mode in ("order", "grid"):
        gap = float((runs[mode].values.double() - cold).abs().max())
        assert gap < 2e-3 * scale, (mode, gap)
        # steps of the final grid's WENO3 march: fewer from a warm start than from V = g
        warm_steps = runs[mode].extras["stages"][-1]["iterations"]
        assert warm_steps < 0.9 * runs["none"].iterations, (mode, warm_steps, runs["none"].iterations)
    # against the exact product: the max of the 2D CLVFs (solved on the 2D grid of the same nodes)
    v2 = solve_clvf(double_integrators(1), Grid(DI_LO, DI_HI, [15, 15]), gamma=0.2,
                    scheme="weno3", **fast).values
    exact = torch.maximum(v2[:, :, None, None], v2[None, None, :, :])
    err = (cold - exact).abs()
    # (15 nodes per axis: the kink of the max and the box edges cost 6.6% RMS here)
    assert float(err.pow(2).mean().sqrt()) < 0.08 * float(exact.max()), float(err.pow(2).mean().sqrt())


def test_default_stage_plans():
    s4 = SolverSettings().resolved(4)
    assert (s4.dtype, s4.warm_start, s4.time_step, s4.boundary, s4.edge_order) == (
        "float32", "order", "local", "nondecreasing", "first")
    s2 = SolverSettings().resolved(2)
    assert (s2.dtype, s2.warm_start, s2.time_step, s2.boundary, s2.edge_order) == (
        "float64", "none", "global", "linear", "scheme")
    assert SolverSettings().resolved().dtype == "float64"  # a solve that does not know its grid
    assert SolverSettings(dtype="float64").resolved(4).dtype == "float64"  # kept when asked
    grid = _product(31)
    plan = stage_plan(s4, grid, [0.0] * 4)
    assert [(g.shape[0], s, r) for g, s, r in plan] == [(31, "first", 1), (31, "weno5", 3)]
    plan = stage_plan(s4.replace(warm_start="both", warm_levels=2), grid, [0.0] * 4)
    assert [(g.shape[0], s) for g, s, _ in plan] == [(9, "first"), (17, "first"), (31, "first"),
                                                     (31, "weno5")]
    plan = stage_plan(s4.replace(warm_start="grid"), grid, [0.0] * 4)
    assert [(g.shape[0], s) for g, s, _ in plan] == [(17, "weno5"), (31, "weno5")]
    assert [s for _, s, _ in stage_plan(s4.replace(scheme="first"), grid, [0.0] * 4)] == ["first"]


def test_the_stalled_double_integrator_converges_with_the_fallback(fast):
    # issue 26's case at half its resolution: WENO5 + RK3 stalls near the origin
    grid = Grid(DI_LO, DI_HI, [61, 51])
    stuck = solve_clvf(double_integrators(1), grid, gamma=0.2, stall_fallback=False,
                       max_iterations=800, **fast)
    assert not stuck.converged and stuck.residual > 10 * stuck.settings["tol"]
    worst = stuck.extras["unconverged"]["worst_state"]
    assert math.hypot(*worst) < 1.0  # the oscillation sits by the goal, not at the box edges
    vg = solve_clvf(double_integrators(1), grid, gamma=0.2, **fast)
    assert vg.converged and vg.residual < vg.settings["tol"]
    (event,) = vg.extras["fallback"]
    lo, hi = event["box"]
    assert all(abs(a) < 1.0 and abs(b) < 1.0 for a, b in zip(lo, hi))  # oscillating nodes by the goal
    assert 0 < vg.extras["lower_order_nodes"] < 0.1 * grid.num_points
    # and its values are WENO5's elsewhere: within the WENO5-WENO3 gap of the WENO3 solve
    w3 = solve_clvf(double_integrators(1), grid, gamma=0.2, scheme="weno3", **fast)
    assert float((vg.values - w3.values).abs().max()) < 0.05


def test_the_rate_is_resolved_below_float32_rounding_of_v():
    # V ~ 1000: float32 spacing 6e-5 there; with dt = 1e-3 the difference V_new - V can only
    # resolve rates in steps of 0.06, 60 times the default tol. The rate the step reports
    # comes from the Runge-Kutta increments: it agrees with float64 to the rounding of the
    # derivatives (6e-5 / h = 6e-4), below tol.
    grid = Grid([-3.0], [3.0], [61])
    x = grid.axis(0)
    out = {}
    for dtype in (torch.float32, torch.float64):
        dyn = grid_dynamics(integrator(), grid, dtype=dtype)
        g = x.abs().to(dtype)
        V = (1000.0 + 0.3 * torch.sin(x)).to(dtype)
        step = make_step(dyn, grid, g, torch.zeros(61, dtype=torch.bool), 0.0, 1e-3, 1e6,
                         SolverSettings(scheme="first", rk_order=3, boundary="linear"))
        out[dtype] = (V, *step(V, with_rate=True))
    V32, V1_32, rate32 = out[torch.float32]
    _, _, rate64 = out[torch.float64]
    assert float((rate32.double() - rate64).abs().max()) < 1e-3
    quantized = (V1_32 - V32).double() / 1e-3
    assert float((quantized - rate64).abs().max()) > 1e-2  # what the old residual measured


def test_local_time_steps_are_the_per_node_cfl_bound_and_keep_the_steady_state(fast):
    grid = Grid(DI_LO, DI_HI, [31, 26])
    dyn = grid_dynamics(double_integrators(1), grid)
    hx, hv = grid.spacing
    dt, dt_min = time_steps(dyn, grid, 0.2, 0.75, "local", 100.0)
    v = grid.axis(1).reshape(1, -1)
    assert torch.allclose(dt.expand(grid.shape), (0.75 / (v.abs() / hx + 1.0 / hv + 0.2)).expand(grid.shape))
    assert dt_min == pytest.approx(0.75 / (2.5 / hx + 1.0 / hv + 0.2))
    assert time_steps(dyn, grid, 0.2, 0.75, "global", 100.0) == (dt_min, dt_min)
    kw = dict(gamma=0.2, scheme="first", rk_order=1, tol=1e-5, **fast)
    local = solve_clvf(double_integrators(1), grid, time_step="local", **kw)
    glob = solve_clvf(double_integrators(1), grid, time_step="global", **kw)
    assert local.converged and glob.converged and local.iterations < glob.iterations
    assert float((local.values - glob.values).abs().max()) < 1e-3


def test_lean_hamiltonian_matches_the_collected_one():
    from ndclf.systems import FiniteControlSystem
    from ndclf.systems.drone import drone
    from ndclf.systems.dubins import dubins_car

    gen = torch.Generator().manual_seed(0)
    coupled = dubins_car()  # the turn rate enters one axis, cos/sin the others
    sub = drone().subsystem("x_vx_thx_wx")
    fc = FiniteControlSystem(2, 1, lambda x, u: torch.cat([x[..., 1:] * 0 + u, -x[..., :1]], -1),
                             [[-1.0], [0.0], [1.0]])
    two = integrator([1.0, 2.0], 2)
    cases = [(coupled, Grid([-2, -2, -math.pi], [2, 2, math.pi], [7, 6, 8], [False, False, True])),
             (sub, Grid(sub.state_lo.tolist(), sub.state_hi.tolist(), [5, 4, 6, 3])),
             (fc, Grid([-1, -1], [1, 1], [5, 6])), (two, Grid([-1, -1], [1, 1], [5, 6]))]
    for system, grid in cases:
        dyn = grid_dynamics(system, grid)
        pm = [torch.randn(grid.shape, generator=gen, dtype=torch.float64) for _ in grid.shape]
        pp = [torch.randn(grid.shape, generator=gen, dtype=torch.float64) for _ in grid.shape]
        expected = lax_friedrichs(dyn, pm, pp)
        assert torch.allclose(lax_friedrichs_by_axis(dyn, zip(pm, pp)), expected, atol=1e-12)


def test_nondecreasing_ghost_cells_and_the_edge_collapse_of_a_max_target(fast):
    V = torch.tensor([5.0, 3.0, 2.0, 4.0, 4.5], dtype=torch.float64)
    lin = pad_axis(V, 0, 2, False, "linear")
    nd = pad_axis(V, 0, 2, False, "nondecreasing")
    assert lin.tolist() == [9.0, 7.0, 5.0, 3.0, 2.0, 4.0, 4.5, 5.0, 5.5]
    assert nd.tolist() == lin.tolist()  # both ends already rise outward: unchanged
    W = torch.tensor([1.0, 3.0, 2.0, 4.0, 3.5], dtype=torch.float64)
    assert pad_axis(W, 0, 2, False, "nondecreasing").tolist() == [1.0, 1.0, 1.0, 3.0, 2.0, 4.0,
                                                                  3.5, 3.5, 3.5]
    with pytest.raises(ValueError, match="boundary"):
        pad_axis(W, 0, 2, False, "quadratic")
    # the 4D product at first order against the max of the 2D solves on the same nodes: with
    # linear ghost cells, edge nodes where the other pair's value is the larger one fall
    # towards g (far below the exact value); nondecreasing ghost cells keep them
    n = 13
    v2 = solve_clvf(double_integrators(1), Grid(DI_LO, DI_HI, [n, n]), gamma=0.2, scheme="first",
                    rk_order=1, **fast).values
    exact = torch.maximum(v2[:, :, None, None], v2[None, None, :, :])
    errors = {}
    for boundary in ("linear", "nondecreasing"):
        vg = solve_clvf(double_integrators(2), _product(n), gamma=0.2, target=pair_max,
                        scheme="first", rk_order=1, boundary=boundary, **fast)
        assert vg.converged
        errors[boundary] = vg.values.double() - exact
    rms = {k: float(e.pow(2).mean().sqrt()) for k, e in errors.items()}
    assert rms["nondecreasing"] < rms["linear"] / 3, rms
    assert float(errors["nondecreasing"].min()) > 0.5 * float(errors["linear"].min())


def test_edge_band_is_the_ghost_reading_nodes():
    grid = Grid([0.0] * 3 + [-math.pi], [1.0] * 3 + [math.pi], [11, 9, 8, 12], [False] * 3 + [True])
    band = edge_band(grid, 3)
    assert int(band.sum()) == 11 * 9 * 8 * 12 - 5 * 3 * 2 * 12  # interior: n - 6 per non-periodic axis
    assert edge_band(Grid([-math.pi], [math.pi], [8], [True]), 3) is None


def test_unconverged_report_names_the_worst_node(fast):
    grid = Grid([-3.0], [3.0], [61])
    vg = solve_clvf(integrator(), grid, gamma=1.0, max_iterations=3, **fast)
    rep = vg.extras["unconverged"]
    assert not vg.converged and rep["nodes_above_tol"] > 0
    assert rep["worst_rate"] == pytest.approx(vg.residual) or abs(rep["worst_rate"]) == pytest.approx(vg.residual)
    assert -3.0 <= rep["worst_state"][0] <= 3.0


def test_compiled_steps_match_the_eager_step():
    # per-axis graphs (WENO5, with a fallback mask as a graph input) and the fused first-order step
    grid = Grid(DI_LO, DI_HI, [21, 17])
    dyn = grid_dynamics(double_integrators(1), grid, dtype=torch.float32)
    g = grid.states(torch.float32).norm(dim=-1)
    pinned = g <= 0.3
    dt, _ = time_steps(dyn, grid, 0.2, 0.75, "local", 100.0)
    V = 1.2 * g + 0.05
    low = torch.zeros(grid.shape, dtype=torch.bool)
    low[8:13, 6:11] = True
    cache: dict = {}
    for mask in (low, ~low):  # the second mask reuses the first one's graphs
        args = (dyn, grid, g, pinned, 0.2, dt, 100.0,
                SolverSettings(scheme="weno5", rk_order=3, boundary="nondecreasing"), [(mask, "weno3")])
        eager, fused = make_step(*args), make_step(*args, compile="axis", cache=cache)
        (a, ra), (b, rb) = eager(V, True), fused(V, True)
        assert torch.equal(a, b) and torch.equal(ra, rb)
    assert list(cache) == [("weno3",)]
    args = (dyn, grid, g, pinned, 0.2, dt, 100.0,
            SolverSettings(scheme="first", rk_order=1, boundary="linear"))
    (a, ra), (b, rb) = make_step(*args)(V, True), make_step(*args, compile="step")(V)
    assert torch.allclose(a, b, atol=1e-6) and torch.allclose(ra, rb, atol=1e-4)


def _coupled_system():
    """Two double integrators whose first control also pushes v₂ with a state-dependent gain (a
    control column coupling two axes) and a periodic third axis."""
    from ndclf.systems import ControlAffineSystem

    def drift(x):
        f = torch.zeros_like(x)
        f[..., 0], f[..., 2] = x[..., 1], torch.sin(x[..., 3])
        return f

    def gain(x):
        G = torch.zeros(*x.shape, 2, dtype=x.dtype)
        G[..., 1, 0], G[..., 3, 0], G[..., 3, 1] = 1.0, 0.5 + 0.1 * x[..., 0], 1.0
        return G

    return ControlAffineSystem(4, 2, drift=drift, control_matrix=gain, control_lo=[-1.0, -1.0],
                               control_hi=[1.0, 1.0], name="coupled_pair")


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_slabbed_hamiltonian_steps_are_bit_identical_to_whole_grid_steps(dtype):
    from ndclf.grid_solver.clvf import slab_plan
    grid = Grid([-3.0, -2.5, -math.pi, -2.5], [3.0, 2.5, math.pi, 2.5], [11, 9, 8, 10],
                [False, False, True, False])
    g = grid.states(dtype).norm(dim=-1)
    V = g + 0.4 * torch.rand(grid.shape, dtype=dtype, generator=torch.Generator().manual_seed(3))
    pinned, band = g <= 0.6, edge_band(grid, 3)
    for system in (double_integrators(2), _coupled_system()):
        dyn = grid_dynamics(system, grid, dtype=dtype)
        dt, _ = time_steps(dyn, grid, 0.2, 0.75, "local", 100.0)
        for scheme, rk, fallback in [("first", 2, None), ("weno5", 3, [(band, "weno3"), (g > 2, "first")])]:
            args = (dyn, grid, g, pinned, 0.2, dt, 50.0,
                    SolverSettings(scheme=scheme, rk_order=rk, boundary="nondecreasing"), fallback)
            a, ra = make_step(*args, slabs=1)(V, True)
            for slabs in (2, 3, 11):
                b, rb = make_step(*args, slabs=slabs)(V, True)
                assert torch.equal(a, b) and torch.equal(ra, rb), (system.name, scheme, slabs)
    plan = slab_plan(grid, 3)  # every axis's share covers the grid once, cut along another axis
    for i, (j, cuts) in enumerate(plan):
        assert j != i and sum(n for _, n in cuts) == grid.shape[j]
        assert [a for a, _ in cuts] == [0] + list(torch.tensor([n for _, n in cuts]).cumsum(0)[:-1])
    assert all(len(c) == 1 for _, c in slab_plan(Grid([0, 0], [1, 1], [400, 400])))  # 2D: whole
    with pytest.raises(ValueError, match="slabs"):
        slab_plan(grid, 0)


def test_compiled_slabbed_shares_match_the_eager_whole_grid_step():
    grid = Grid([-3.0, -2.5, -3.0], [3.0, 2.5, 3.0], [13, 11, 10])
    dyn = grid_dynamics(double_integrators(1, 1), grid, dtype=torch.float32)
    g = grid.states(torch.float32).norm(dim=-1)
    dt, _ = time_steps(dyn, grid, 0.2, 0.75, "local", 100.0)
    V = 1.1 * g + 0.05
    args = (dyn, grid, g, g <= 0.5, 0.2, dt, 100.0,
            SolverSettings(scheme="weno5", rk_order=3, boundary="nondecreasing"),
            [(edge_band(grid, 3), "first")])
    (a, ra), (b, rb) = make_step(*args, slabs=1)(V, True), make_step(*args, compile="axis", slabs=3)(V, True)
    assert torch.equal(a, b) and torch.equal(ra, rb)
