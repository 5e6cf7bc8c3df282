"""Pinning V = g near the target's minimum: only where the system can hold it."""

import torch

from ndclf.grid_solver import Grid, solve_clvf
from ndclf.grid_solver.pinning import pin_mask
from ndclf.grid_solver.targets import weighted_norm, weighted_norm_on_grid
from ndclf.systems import get_system


def _pins(system, grid):
    w = [1.0] * grid.ndim
    return pin_mask(system, grid, weighted_norm_on_grid(grid, [0.0] * grid.ndim, w),
                    weighted_norm(grid, [0.0] * grid.ndim, w), 1.5)


def test_hover_equilibrium_with_an_interior_control_is_pinned():
    # ż = vz, v̇z = k_T u − g: holding the origin needs u = g / k_T, neither a bound nor the centre
    z_vz = get_system("drone").subsystem("z_vz")
    grid = Grid(z_vz.state_lo.tolist(), z_vz.state_hi.tolist(), [41, 41])
    mask, info = _pins(z_vz, grid)
    assert info["point_minimum"] and info["pinned"] == info["band"] > 0
    goal_node = tuple(round(-lo / dx) for lo, dx in zip(grid.lo, grid.spacing))
    assert bool(mask[goal_node])  # the goal node itself
    clvf = solve_clvf(z_vz, grid, gamma=0.2, scheme="first", rk_order=2, progress=False,
                      compile=False, dissipation="local")
    assert clvf.converged and float(clvf(torch.zeros(1, 2, dtype=torch.float64))) < 1e-9


def test_a_point_the_system_cannot_hold_is_not_pinned():
    # ẋ = 1 + u, u ∈ [0, 1]: always moving right, so the origin is no equilibrium
    from ndclf.systems import ControlAffineSystem
    drift = lambda x: torch.ones_like(x)  # noqa: E731
    G = lambda x: torch.ones(*x.shape, 1, dtype=x.dtype)  # noqa: E731
    system = ControlAffineSystem(1, 1, drift, G, [0.0], [1.0])
    grid = Grid([-1.0], [1.0], [21])
    mask, info = _pins(system, grid)
    assert info["pinned"] == 0 and not bool(mask.any())
