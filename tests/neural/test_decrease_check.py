"""The full-system decrease check against closed-form cases (decoupled and shared controls)."""

import torch

from ndclf.grid_solver import Grid, ValueGrid
from ndclf.neural.decrease_check import decrease_check, sample_full_states
from ndclf.neural.dclf import GridDCLF

from neural_helpers import integrator


def _abs_grid(box=1.0, n=201, gamma=0.5):
    grid = Grid([-box], [box], [n])
    return ValueGrid(grid.axis(0).abs(), grid, gamma=gamma)


def _setup(shared):
    # two integrators ẋᵢ = u (shared) or ẋᵢ = uᵢ, |u| <= 1, γ = 0.5, box [-1, 1]: Vᵢ = |xᵢ|
    full = integrator(1.0, box=1.0, dims=2, shared=shared)
    subs = [integrator(1.0, box=1.0), integrator(1.0, box=1.0)]
    W = GridDCLF([_abs_grid(), _abs_grid()], [(0,), (1,)], 2)
    x = sample_full_states(full, [], 4000, torch.Generator().manual_seed(0))
    return full, subs, W, x


def test_decoupled_sum_and_max_decrease_wherever_the_subsystems_do():
    full, subs, W, x = _setup(shared=False)
    for combine in ("sum", "max"):
        r = decrease_check(W.with_combine(combine), full, x, 0.5, 1e-3, subs, [0.5, 0.5],
                           [1e-3, 1e-3])
        assert r["fraction_where_subsystems_hold"] == 1.0
        # |x| decays at rate 1 >= γ|x| in the box, except within a grid cell of the kink
        assert r["subsystems_hold"] > 0.97 and r["fraction"] > 0.97


def test_shared_control_sum_fails_where_the_subsystems_pull_apart():
    full, subs, W, x = _setup(shared=True)
    r = decrease_check(W, full, x, 0.5, 1e-3, subs, [0.5, 0.5], [1e-3, 1e-3])
    # ∇W·f = (sign x₁ + sign x₂)u: with opposite signs no control helps and ρ = γW > 0
    same = (torch.sign(x[:, 0]) == torch.sign(x[:, 1]))
    away = (x.abs() > 0.02).all(-1)  # off the grid cells at the kinks
    w, g = W.value_and_grad(x)
    rho = full.hamiltonian(x, g) + 0.5 * w
    assert bool((rho[away & ~same] > 0).all()) and bool((rho[away & same] <= 1e-3).all())
    expected = float(same[away].float().mean())
    assert abs(r["fraction"] - expected) < 0.02
    assert 0.4 < r["fraction"] < 0.6
    assert r["subsystems_hold"] > 0.97          # each subsystem alone is fine


def test_sample_full_states_uses_the_subsystem_boxes():
    full = integrator(1.0, box=5.0, dims=3)
    x = sample_full_states(full, [((0, 2), [-1.0, 2.0], [1.0, 3.0])], 2000,
                           torch.Generator().manual_seed(1))
    assert x.shape == (2000, 3)
    assert float(x[:, 0].abs().max()) <= 1.0 and float(x[:, 2].min()) >= 2.0
    assert float(x[:, 1].abs().max()) > 4.0      # a state no box names: the system's box
