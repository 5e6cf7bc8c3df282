"""The sampled-data minimum time T_Δ against closed forms and an independent exact reference.

* ẋ = u: T_Δ = Δ·⌈(|x| − r)/Δ⌉ in closed form, and the continuous T = |x| − r;
* the double integrator: the exact discrete-time minimum number of steps from a node is the
  first k for which a linear program over the k held controls is feasible (the zero-order hold
  of this system is linear and RK4 integrates it exactly), solved with scipy's linprog;
* decoupled products: maxᵢ T_Δ,ᵢ against the full grid's T_Δ;
* the lookahead controller of T_Δ reaches the target from the nodes within the horizon.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from ndclf.control.lookahead import lookahead_control
from ndclf.grid_solver.grid import Grid
from ndclf.grid_solver.sampled import (box_membership, control_samples, solve_sampled_time)
from ndclf.systems.base import ControlAffineSystem
from ndclf.systems.integration import held_step


def double_integrator(bound: float = 2.0) -> ControlAffineSystem:
    """ẋ = v, v̇ = u, |u| ≤ 1, on the box [−bound, bound]²."""
    return ControlAffineSystem(
        2, 1, drift=lambda s: torch.stack([s[..., 1], torch.zeros_like(s[..., 1])], -1),
        control_matrix=lambda s: torch.stack([torch.zeros_like(s[..., :1]),
                                              torch.ones_like(s[..., :1])], -2),
        control_lo=[-1.0], control_hi=[1.0], state_lo=[-bound, -bound],
        state_hi=[bound, bound], constant_control_matrix=True, name="double_integrator")


def box_target(half_widths):
    h = torch.tensor(half_widths, dtype=torch.float64)
    return lambda x: ((x.abs() - h.to(x)) / h.to(x)).amax(-1)


# ---------------------------------------------------------------------------- closed forms
def test_single_integrator_matches_the_closed_form_and_tends_to_the_continuous_time():
    r = 0.05
    grid = Grid([-1.0], [1.0], [401])
    x = grid.axis(0)
    errors = []
    for dt in (0.2, 0.1, 0.05):
        vg = solve_sampled_time(lambda s, u, dt=dt: s + u * dt, grid,
                                target=lambda s: s[:, 0].abs() - r, dt=dt,
                                controls=control_samples([-1.0], [1.0], 11), horizon=3.0,
                                dtype=torch.float64)
        assert vg.converged
        steps = torch.ceil((x.abs() - r).clamp_min(0) / dt - 1e-9)
        exact = dt * steps
        # a node whose distance is a multiple of Δ sits on the step boundary: off by one step
        # at most there, exact elsewhere
        assert float((vg.values - exact).abs().max()) <= dt + 1e-9
        assert float(((vg.values - exact).abs() < 1e-9).double().mean()) >= 0.95
        errors.append(float((vg.values - (x.abs() - r).clamp_min(0)).abs().max()))
        assert errors[-1] <= dt + 1e-9  # T ≤ T_Δ ≤ T + Δ
        assert bool((vg.values >= (x.abs() - r).clamp_min(0) - 1e-9).all())
    assert errors[0] > errors[1] > errors[2]


def test_a_target_smaller_than_a_cell_is_checked_on_the_landing_state():
    """ẋ = u on cells of 0.1 with a target |x| ≤ 0.03 that holds one node: landing points are
    tested against the target itself, so the nodes one step away get T_Δ = Δ exactly (an
    interpolated test would smear the target over its neighbouring cells), and every node is
    within one step of the closed form Δ·⌈(|x| − r)/Δ⌉ (further away, landing points fall
    between nodes and linear interpolation of the staircase lowers T by up to a step)."""
    dt, r = 0.13, 0.03
    grid = Grid([-1.0], [1.0], [21])
    vg = solve_sampled_time(lambda s, u: s + u * dt, grid, target=lambda s: s[:, 0].abs() - r,
                            dt=dt, controls=control_samples([-1.0], [1.0], 21), horizon=3.0,
                            dtype=torch.float64)
    x = grid.axis(0)
    exact = dt * torch.ceil((x.abs() - r).clamp_min(0) / dt - 1e-9)
    one_step = (x.abs() - 0.1).abs() < 1e-9
    assert torch.allclose(vg.values[one_step], torch.full((2,), dt, dtype=torch.float64),
                          atol=1e-12)
    assert float((vg.values - exact).abs().max()) <= dt + 1e-9


def _min_steps_lp(x0: float, v0: float, dt: float, target, bound: float, k_max: int):
    """The exact discrete-time minimum number of steps of the double integrator from (x0, v0) to
    the box |x| ≤ target[0], |v| ≤ target[1], every state on the way inside the box |x|, |v| ≤
    bound, controls held over each period in [−1, 1] (None if not within k_max)."""
    from scipy.optimize import linprog

    rx, rv = target
    if abs(x0) <= rx and abs(v0) <= rv:
        return 0
    for k in range(1, k_max + 1):
        # x_j = x0 + j·v0·Δ + Σ_{i<j} u_i·Δ²·(j − i − 1/2),  v_j = v0 + Δ·Σ_{i<j} u_i
        A, b = [], []
        for j in range(1, k + 1):
            ax = np.zeros(k)
            av = np.zeros(k)
            ax[:j] = [dt * dt * (j - i - 0.5) for i in range(j)]
            av[:j] = dt
            cx, cv = x0 + j * v0 * dt, v0
            lim_x, lim_v = (rx, rv) if j == k else (bound, bound)
            A += [ax, -ax, av, -av]
            b += [lim_x - cx, lim_x + cx, lim_v - cv, lim_v + cv]
        res = linprog(np.zeros(k), A_ub=np.array(A), b_ub=np.array(b), bounds=[(-1, 1)] * k,
                      method="highs")
        if res.status == 0:
            return k
    return None


def test_double_integrator_matches_the_exact_discrete_time_minimum_steps():
    system = double_integrator(2.0)
    dt, target_hw, H = 0.2, (0.1, 0.1), 8.0
    grid = Grid([-2.0, -2.0], [2.0, 2.0], [81, 81])
    vg = solve_sampled_time(lambda x, u: held_step(system, x, u, dt), grid,
                            target=box_target(target_hw), dt=dt,
                            controls=control_samples([-1.0], [1.0], 21), horizon=H,
                            in_box=box_membership(system), dtype=torch.float64)
    assert vg.converged
    gen = torch.Generator().manual_seed(0)
    nodes = grid.states().reshape(-1, 2)
    pick = torch.randperm(nodes.shape[0], generator=gen)[:150]
    within, compared = 0, 0
    for i in pick.tolist():
        x0, v0 = nodes[i].tolist()
        k = _min_steps_lp(x0, v0, dt, target_hw, 2.0, int(H / dt))
        t_grid = float(vg.values.reshape(-1)[i])
        if k is None:  # not reachable within H: the grid must say so (capped at H)
            within += t_grid >= H - dt - 1e-9
        else:
            within += abs(t_grid / dt - k) <= 1.0 + 1e-6
        compared += 1
    assert within / compared >= 0.95, f"{within}/{compared} nodes within one step"


def _min_steps_product(dt, r1, r2, x1, x2):
    return max(math.ceil(max(abs(x1) - r1, 0) / dt - 1e-9), math.ceil(max(abs(x2) - r2, 0) / dt
                                                                      - 1e-9))


def test_max_of_decoupled_subsystems_equals_the_full_grid():
    """ẋ₁ = u₁ and the double integrator (x₂, v₂) with u₂: no shared states or controls, each
    target holdable (u = 0 at rest). The full 3D grid's T_Δ equals max(T₁, T₂)."""
    dt, H = 0.2, 6.0
    di = double_integrator(1.5)
    g1 = Grid([-1.5], [1.5], [31])
    g2 = Grid([-1.5, -1.5], [1.5, 1.5], [31, 31])
    g3 = Grid([-1.5, -1.5, -1.5], [1.5, 1.5, 1.5], [31, 31, 31])
    c1 = control_samples([-1.0], [1.0], 11)
    t1 = solve_sampled_time(lambda x, u: x + u * dt, g1, target=box_target((0.1,)), dt=dt,
                            controls=c1, horizon=H, dtype=torch.float64)
    in2 = box_membership(di)
    t2 = solve_sampled_time(lambda x, u: held_step(di, x, u, dt), g2,
                            target=box_target((0.15, 0.15)), dt=dt, controls=c1, horizon=H,
                            in_box=in2, dtype=torch.float64)
    full_target = box_target((0.1, 0.15, 0.15))

    def full_step(x, u):
        return torch.cat([x[:, :1] + u[:, :1] * dt, held_step(di, x[:, 1:], u[:, 1:], dt)], -1)

    t3 = solve_sampled_time(full_step, g3, target=full_target, dt=dt,
                            controls=control_samples([-1.0, -1.0], [1.0, 1.0], 11), horizon=H,
                            in_box=lambda x: in2(x[:, 1:]), dtype=torch.float64)
    combined = torch.maximum(t1.values[:, None, None], t2.values[None, :, :])
    diff = (t3.values - combined).abs()
    # the 3D grid interpolates the max, the 1D/2D grids the parts: exactly equal on most nodes
    # (measured 93%), within one step on 99% (measured 99.8%; the rest within 1.5 steps)
    assert float((diff < 1e-6).double().mean()) >= 0.9
    assert float((diff <= dt + 1e-6).double().mean()) >= 0.99
    assert float(diff.max()) <= 1.5 * dt
    assert float(diff.mean()) <= 0.03 * dt  # measured 0.015·Δ


def test_product_of_integrators_is_exact_on_nodes():
    """ẋᵢ = uᵢ with Δ·u landing on nodes: the full T_Δ is max(T₁, T₂) exactly (closed form)."""
    dt, r = 0.1, 0.05
    g = Grid([-1.0, -1.0], [1.0, 1.0], [21, 21])       # spacing 0.1 = Δ·|u|max
    vg = solve_sampled_time(lambda x, u: x + u * dt, g, target=box_target((r, r)), dt=dt,
                            controls=control_samples([-1.0, -1.0], [1.0, 1.0], 3), horizon=3.0,
                            dtype=torch.float64)
    x = g.states().reshape(-1, 2).tolist()
    exact = torch.tensor([dt * _min_steps_product(dt, r, r, a, b) for a, b in x],
                         dtype=torch.float64)
    assert torch.allclose(vg.values.reshape(-1), exact, atol=1e-9)


# ---------------------------------------------------------------------------- the controller
def test_lookahead_of_the_sampled_time_reaches_the_target_in_its_steps():
    """From the nodes with T_Δ below the horizon, the lookahead controller of T_Δ on the model
    reaches the target within ⌈T_Δ/Δ⌉ + 1 steps.

    Measured at 81² (5406 start nodes): 99.2% within that budget. The misses are of two kinds,
    both grid effects: 40 nodes with T_Δ > 4.3 s leave the box (the edge of the set that can
    avoid leaving it is smeared over a cell by interpolation; 0.74% at 81², 0.38% at 161²), and
    2 nodes whose one-step landing point lies on the target's boundary to rounding take a step
    more. Below H/2 no node leaves the box and 99.95% are within budget.
    """
    system = double_integrator(2.0)
    dt, H = 0.2, 6.0
    grid = Grid([-2.0, -2.0], [2.0, 2.0], [81, 81])
    controls = control_samples([-1.0], [1.0], 21)
    target = box_target((0.15, 0.15))
    in_box = box_membership(system)
    vg = solve_sampled_time(lambda x, u: held_step(system, x, u, dt), grid, target=target,
                            dt=dt, controls=controls, horizon=H, in_box=in_box,
                            dtype=torch.float64)
    x = grid.states().reshape(-1, 2)
    T = vg.values.reshape(-1)
    start = (T < H - 1e-9) & (target(x) > 0)
    x, T0 = x[start].clone(), T[start]
    budget = torch.ceil(T0 / dt - 1e-9).long() + 1
    done = torch.zeros(x.shape[0], dtype=torch.bool)
    failed = torch.zeros_like(done)
    steps = torch.zeros(x.shape[0], dtype=torch.long)
    step = lambda s, u: held_step(system, s, u, dt)  # noqa: E731
    for k in range(int(budget.max())):
        u = lookahead_control(vg, step, x, controls, success=lambda y: target(y) <= 0,
                              failure=lambda y: ~in_box(y))
        x = torch.where((done | failed)[:, None], x, step(x, u))
        failed |= ~done & ~in_box(x)
        newly = ~done & ~failed & (target(x) <= 0)
        steps[newly] = k + 1
        done |= newly
    ok = done & (steps <= budget)
    low = T0 <= H / 2
    assert float(ok.double().mean()) >= 0.99
    assert not bool((failed & low).any())
    assert float(ok[low].double().mean()) >= 0.999


def test_control_samples_hold_the_vertices_and_more_samples_do_not_lower_t_beyond_grid_error():
    c = control_samples([-1.0, 0.0], [1.0, 2.0], 3)
    assert c.shape == (9, 2)
    for vertex in ([-1.0, 0.0], [-1.0, 2.0], [1.0, 0.0], [1.0, 2.0]):
        assert any(torch.equal(row, torch.tensor(vertex, dtype=torch.float64)) for row in c)
    with pytest.raises(ValueError, match="per_axis"):
        control_samples([-1.0], [1.0], 1)
    system = double_integrator(2.0)
    dt = 0.2
    grid = Grid([-2.0, -2.0], [2.0, 2.0], [61, 61])
    vals = []
    for k in (5, 11, 41):
        vals.append(solve_sampled_time(lambda x, u: held_step(system, x, u, dt), grid,
                                       target=box_target((0.15, 0.15)), dt=dt,
                                       controls=control_samples([-1.0], [1.0], k), horizon=6.0,
                                       in_box=box_membership(system),
                                       dtype=torch.float64).values)
    # more samples can only lower T (a superset of controls) ...
    assert bool((vals[1] <= vals[0] + 1e-9).all()) or float((vals[1] - vals[0]).max()) < dt
    # ... and past 11 per axis by no more than the grid error (one step) anywhere, 1% mean
    assert float((vals[1] - vals[2]).max()) <= dt + 1e-9
    assert float((vals[1] - vals[2]).mean()) <= 0.01 * 6.0


def test_bad_inputs_name_the_field():
    grid = Grid([-1.0], [1.0], [11])
    ok = dict(target=lambda s: s[:, 0].abs() - 0.1, controls=control_samples([-1.0], [1.0], 3),
              horizon=1.0)
    with pytest.raises(ValueError, match="dt"):
        solve_sampled_time(lambda s, u: s + u, grid, dt=0.0, **ok)
    with pytest.raises(ValueError, match="horizon"):
        solve_sampled_time(lambda s, u: s + u, grid, dt=0.1, **{**ok, "horizon": math.inf})
    with pytest.raises(ValueError, match="not finite from state"):
        solve_sampled_time(lambda s, u: s / 0.0, grid, dt=0.1, **ok)
